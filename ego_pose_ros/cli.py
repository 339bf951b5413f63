"""`ego_pose <verb>`: the package's command line.

Each verb imports what it needs when it runs, so that `ego_pose --help` is instant and a
verb's heavy dependencies (MuJoCo rendering, torch) load only for that verb.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

from ego_pose_ros.cluster import LOCAL, RayError  # no Ray until a verb is given --ray


def _inspect_motion(args: argparse.Namespace) -> int:
    from ego_pose_ros.humanoid.model import load_model
    from ego_pose_ros.motion.bvh import BvhError
    from ego_pose_ros.motion.retarget import RetargetConfig, load_motion

    if args.render and len(args.files) != 1:
        print("error: --render takes exactly one FILE", file=sys.stderr)
        return 2
    config = RetargetConfig.from_yaml(args.config) if args.config else RetargetConfig()
    model = load_model()
    reports = []
    for path in args.files:
        try:
            result = load_motion(path, model, config)
        except (BvhError, ValueError, FileNotFoundError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        report = result.report()
        reports.append(report)
        if not args.json:
            print(_format_report(report))
        if args.render:
            from ego_pose_ros.evaluation.video import render_motion

            frames = render_motion(args.render, model, result.motion.qpos, result.motion.fps)
            report["video"] = str(args.render)
            if not args.json:
                print(f"  video: {args.render} ({frames} frames)")
    if args.json:
        print(json.dumps(reports[0] if len(reports) == 1 else reports, indent=2))
    elif len(reports) > 1:
        errors = [r["fk_error_cm"] for r in reports]
        print(f"{len(reports)} clips, FK error mean {sum(errors) / len(errors):.4f} cm, "
              f"worst {max(errors):.4f} cm")
    return 0


def _format_report(r: dict) -> str:
    lines = [
        f"{r['file']}: {r['frames']} frames at {r['fps']:g} fps ({r['duration_s']:.2f} s), "
        f"source {r['source_fps']:g} fps, frames {r['source_frames_kept'][0]}.."
        f"{r['source_frames_kept'][1]} kept",
        f"  FK error vs the BVH joints: mean {r['fk_error_cm']:.4f} cm, "
        f"max {r['fk_error_max_cm']:.4f} cm; root raised {r['ground_offset_m']:+.3f} m "
        "to put the lowest sole on the floor",
        f"  defects: {len(r['defects'])}",
    ]
    for d in r["defects"]:
        frames = f" {d['frames']}" if d["frames"] else ""
        lines.append(f"    - {d['kind']}{frames}: {d['detail']} -> {d['action']}")
    return "\n".join(lines)


def _build_humanoid(args: argparse.Namespace) -> int:
    from ego_pose_ros.atomic import write_text_atomic
    from ego_pose_ros.humanoid.mjcf import build_mjcf
    from ego_pose_ros.humanoid.model import humanoid_xml_path, load_model, reference_skeleton

    xml = build_mjcf(reference_skeleton())
    out = Path(args.out) if args.out else humanoid_xml_path()
    if args.check:
        current = out.read_text() if out.exists() else ""
        if current != xml:
            print(f"{out} is out of date: run `ego_pose build-humanoid`", file=sys.stderr)
            return 1
        if not args.json:
            print(f"{out} is up to date")
            return 0
        report = {"file": str(out), "up_to_date": True, **_physics_check(load_model(out))}
        print(json.dumps(report, indent=2))
        return 0
    write_text_atomic(out, xml)
    model = load_model(out)
    print(f"wrote {out}: {model.nbody - 1} bodies, nq {model.nq}, nv {model.nv}, "
          f"{model.nu} actuators, mass {model.body_mass.sum():.1f} kg")
    return 0


def _physics_check(model) -> dict:
    """Whether the body stands and walks under plain PD (dynamics/standing.py): ``stands_s``
    for two neutral poses, the T-pose and the shipped walks' mean posture (straight legs), and
    ``gt_walk_falls``, falls of PD tracking of every shipped walk's own poses."""
    from ego_pose_ros.dataset.poses import stand_pose
    from ego_pose_ros.dynamics.standing import stand_seconds, walk_falls
    from ego_pose_ros.humanoid.layout import JointLayout
    from ego_pose_ros.humanoid.model import cmu_dir
    import numpy as np

    from ego_pose_ros.motion.retarget import load_motion

    layout = JointLayout.from_model(model)
    motions = []
    for path in sorted(cmu_dir().glob("*.bvh")):
        m = load_motion(path, model).motion
        motions.append((path.stem, m.qpos, m.qvel))
    walk_mean = np.concatenate([layout.joint_angles(q) for _, q, _ in motions])
    poses = {"t_pose": stand_pose(layout, np.zeros((1, layout.num_joints))),
             "walk_mean": stand_pose(layout, walk_mean)}
    stands = {k: stand_seconds(layout, a) for k, a in poses.items()}
    falls = walk_falls(layout, motions)
    return {"stands_s": min(stands.values()), "stands_s_per_pose": stands,
            "gt_walk_falls": falls.falls, "gt_walk_seconds": round(falls.seconds, 2),
            "gt_walk_falls_per_6s": round(falls.per_6s, 3),
            "gt_walk_falls_per_clip": falls.per_motion}


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 160x120, found "
                                         f"{text!r}") from None
    return w, h


def _generate(args: argparse.Namespace) -> int:
    from ego_pose_ros.dataset.generate import GenerateConfig, GenerateError, generate

    config = GenerateConfig(
        bvh_dir=args.bvh_dir, out=args.out, takes=args.takes, seed=args.seed,
        actions=tuple(a for a in args.actions.split(",") if a), workers=args.workers,
        ray=args.ray,
        width=args.size[0], height=args.size[1], compressed=not args.raw_images,
        vio_noise=not args.no_vio_noise,
        turns_dir=None if args.no_real_turns else (args.turns_dir or GenerateConfig.turns_dir))
    try:
        manifest = generate(config, progress=not args.quiet)
    except (GenerateError, RayError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    takes = manifest["takes"]
    seconds = sum(t["seconds"] for t in takes)
    size = sum(t["bytes"] for t in takes)
    fps = [t["render_fps"] for t in takes]
    print(f"{len(takes)} takes in {args.out}: {size / 1e6:.1f} MB, "
          f"{seconds / len(takes):.1f} s per take of work, "
          f"render {sum(fps) / len(fps):.0f} frames/s")
    return 0


def _inspect_recording(args: argparse.Namespace) -> int:
    from ego_pose_ros.dataset.inspect import inspect_recording
    from ego_pose_ros.ros.recording import RecordingError

    try:
        frames = [int(f) for f in args.frames.split(",") if f] if args.frames else []
    except ValueError:
        print(f"error: --frames expects comma-separated frame numbers, found {args.frames!r}",
              file=sys.stderr)
        return 2
    try:
        report = inspect_recording(args.recording, frames, args.png_dir)
    except RecordingError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"{report['path']}: {report['frames']} frames, action {report['action']}, "
          f"subject {report['subject']}, objects {', '.join(report['objects']) or 'none'}")
    for topic, t in report["topics"].items():
        print(f"  {topic:36s} {t['count']:6d}  {t['type']}")
    print(f"  markers seen in {report['frames_with_markers']} frames: "
          f"{report['marker_detections']}")
    for png in report["pngs"]:
        print(f"  wrote {png}")
    return 0


def _train_kinematic(args: argparse.Namespace) -> int:
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.kinematic.train import TrainConfig, train
    from ego_pose_ros.ros.recording import RecordingError

    try:
        config = TrainConfig.from_yaml(args.config) if args.config else TrainConfig()
        summary = train(args.data, args.out, config, resume=args.resume,
                        progress=not args.quiet)
    except (ValueError, RecordingError, CheckpointError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return 0


def _train_policy(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.ppo import PPOConfig, train_policy
    from ego_pose_ros.dynamics.reference import reference_paths
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.ros.recording import RecordingError

    try:
        config = PPOConfig.from_yaml(args.config) if args.config else PPOConfig()
        if args.variant:
            config = dataclasses.replace(config, variant=args.variant)
        refs = reference_paths(args.data, "train", args.kinematic, progress=not args.quiet,
                               split_key=config.split_key)
        command = "ego_pose " + " ".join(sys.argv[1:]) if sys.argv[1:] else "train-policy"
        if args.workers is not None:
            config = dataclasses.replace(config, workers=args.workers)
        summary = train_policy(refs, args.out, config, resume=args.resume, meta={
            "command": command, "data": str(args.data), "train_takes": len(refs),
            "kinematic_checkpoint": str(args.kinematic or "shipped")},
            init_from=args.init_from, ray=args.ray)
    except (ValueError, RecordingError, CheckpointError, FileNotFoundError, RayError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}))
    return 0


def _evaluate_policy(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.evaluate import evaluate_policy, format_table, summary_json
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.ros.recording import RecordingError

    try:
        result = evaluate_policy(args.data, args.policy, args.split, args.kinematic,
                                 progress=not args.json, takes=args.takes,
                                 targets=args.targets)
    except (ValueError, RecordingError, CheckpointError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary_json(result), indent=1) if args.json else format_table(result))
    return 0


def _sweep_failsafe(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.evaluate import format_sweep, sweep_failsafe
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.ros.recording import RecordingError

    try:
        result = sweep_failsafe(args.data, args.policy, args.split, args.takes or None,
                                args.kinematic, progress=not args.json,
                                max_resets=args.max_resets)
    except (ValueError, RecordingError, CheckpointError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=1) if args.json else format_sweep(result))
    return 0


def _finetune_lambda(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.finetune import format_lambda, lambda_distribution
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.ros.recording import RecordingError

    try:
        scales = tuple(float(k) for k in args.scales.split(","))
        result = lambda_distribution(args.data, args.split, args.kinematic, scales)
    except (ValueError, RecordingError, CheckpointError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=1) if args.json else format_lambda(result))
    return 0


def _object_catalog(args: argparse.Namespace) -> int:
    from ego_pose_ros.ros.recording import RecordingError
    from ego_pose_ros.scene.catalog import catalog_from_recordings, write_catalog

    try:
        objects = catalog_from_recordings(args.bag)
        write_catalog(args.out, objects, "# The object catalog (ego_pose_ros/scene/catalog.py): "
                      "written by `ego_pose object-catalog`\n# from the /take/info of "
                      + ", ".join(str(b) for b in args.bag) + ".")
    except (ValueError, RecordingError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(objects)} objects to {args.out}: "
          + ", ".join(f"{o['name']} ({o['kind']}, marker {o['marker_id']})" for o in objects))
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.bench import bench, format_report
    from ego_pose_ros.kinematic.checkpoint import CheckpointError

    try:
        result = bench(args.policy, with_graph=not args.no_graph,
                       with_training=not args.no_training)
    except CheckpointError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=1) if args.json else format_report(result))
    return 0


def _bench_scaling(args: argparse.Namespace) -> int:
    import tempfile

    from ego_pose_ros.evaluation.scaling import format_scaling, scaling

    try:
        with tempfile.TemporaryDirectory() as tmp:
            result = scaling(Path(tmp), args.iterations, args.samples_per_iter,
                             log=(lambda *_: None) if args.json else print)
    except (RayError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=1) if args.json else format_scaling(result))
    return 0


def _soak(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.run import RunError
    from ego_pose_ros.evaluation.soak import format_soak, soak
    from ego_pose_ros.ros.recording import RecordingError

    try:
        result = soak(args.minutes, args.rate, args.bag, args.out, args.policy,
                      log=(lambda *a, **k: None) if args.json else print,
                      best_effort=args.best_effort)
    except (RunError, RecordingError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: every node was stopped", file=sys.stderr)
        return 130
    print(json.dumps(result, indent=1) if args.json else format_soak(result))
    return 0


def _finetune(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.finetune import FinetuneConfig, finetune
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.ros.recording import RecordingError

    try:
        config = FinetuneConfig.from_yaml(args.config) if args.config else FinetuneConfig()
        if args.terms:
            config = dataclasses.replace(config, terms=tuple(args.terms.split(",")))
        if args.no_lambda:
            config = dataclasses.replace(config, adaptive_lambda=False)
        summary = finetune(args.bag, args.policy, args.out, config, args.kinematic,
                           log=(lambda *_: None) if args.quiet else print)
    except (ValueError, RecordingError, CheckpointError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.finetune import FinetuneConfig
    from ego_pose_ros.evaluation.benchmark import BenchmarkConfig, checks, evaluate_benchmark
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.ros.recording import RecordingError

    try:
        ft_config = (FinetuneConfig.from_yaml(args.finetune_config) if args.finetune_config
                     else FinetuneConfig())
        if args.finetune_minutes is not None:
            ft_config = dataclasses.replace(ft_config, max_minutes=args.finetune_minutes)
        if args.finetune_iterations is not None:
            ft_config = dataclasses.replace(ft_config, iterations=args.finetune_iterations)
        actions = tuple(a.strip() for a in args.actions.split(",")) if args.actions else None
        config = BenchmarkConfig(split=args.split, split_key=args.split_key, takes=args.takes,
                                 actions=actions,
                                 ablation_takes=args.ablation_takes, finetune=ft_config,
                                 finetune_enabled=not args.no_finetune)
        command = "ego_pose " + " ".join(args.argv)
        result = evaluate_benchmark(args.data, args.out, config, args.policy, args.egopose,
                                    args.kinematic, command=command,
                                    log=(lambda *_: None) if args.quiet else print,
                                    cross_subject=args.cross_subject, rfc=args.rfc,
                                    imitation=args.imitation, ray=args.ray,
                                    ray_workers=args.ray_workers)
    except (ValueError, RecordingError, CheckpointError, FileNotFoundError, RayError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(Path(args.out) / "RESULTS.md")
    print("\n".join(checks(result)))
    return 0


def _evaluate_kinematic(args: argparse.Namespace) -> int:
    from ego_pose_ros.kinematic.checkpoint import CheckpointError
    from ego_pose_ros.kinematic.evaluate import evaluate_kinematic, format_table, summary_json
    from ego_pose_ros.ros.recording import RecordingError

    try:
        result = evaluate_kinematic(args.data, args.ckpt, args.split, progress=not args.json,
                                    split_key=args.split_key)
    except (ValueError, RecordingError, CheckpointError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary_json(result), indent=1) if args.json else format_table(result))
    return 0


def _run(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.run import RunError, format_metrics, parse_size, run
    from ego_pose_ros.ros.recording import RecordingError

    if args.live:
        return _run_live(args)
    try:
        policy = args.policy
        if args.finetune:
            from ego_pose_ros.dynamics.finetune import finetune
            from ego_pose_ros.evaluation.run import default_bag

            policy = str(Path(args.out) / "finetuned.pt")
            print(json.dumps(finetune(args.bag or default_bag(), args.policy, policy,
                                      log=lambda *_: None)))
        result = run(args.bag, Path(args.out), args.rate, render=not args.no_video,
                     policy=policy, record_features=args.record_features,
                     namespace=args.namespace, domain=args.domain, objects=args.objects,
                     video_size=parse_size(args.size), foxglove=args.foxglove)
    except (RecordingError, RunError, ValueError) as exc:  # ValueError: CheckpointError
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: every node was stopped", file=sys.stderr)
        return 130
    print(format_metrics(result))
    print(f"wrote {args.out}/estimate.mcap, {args.out}/metrics.json"
          + ("" if args.no_video else f", {args.out}/estimate.mp4"))
    return 0 if result["frames_out"] > 0 else 1


def _run_live(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.run import RunError, run_live

    if args.bag or args.finetune:
        print("error: --live takes no --bag or --finetune (it estimates from live input)",
              file=sys.stderr)
        return 2
    try:
        summary = run_live(Path(args.out), args.policy, args.objects, args.record,
                           args.namespace, args.domain, args.foxglove, args.seconds,
                           log=lambda *a, **k: print(*a, **k))
    except (RunError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted while the graph came up: every node was stopped", file=sys.stderr)
        return 130
    print(f"live: {summary['frames_out_live']} frames estimated; wrote {args.out}/live.json"
          + (f", {summary['recording']}" if summary.get("recording") else ""))
    return 1 if summary["dead"] else 0


def _policy_on_split(p: argparse.ArgumentParser, default_policy: str, default_split: str):
    """The arguments of a verb that runs a policy over a data set's split."""
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--policy", help=f"policy checkpoint (default: {default_policy})")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--split", default=default_split, choices=("train", "test", "all"))


def _add_ray(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--ray", nargs="?", const=LOCAL, metavar="ADDRESS",
                   help=f"{what}: --ray alone starts Ray on this machine, --ray auto joins "
                        "the cluster this machine belongs to, --ray ray://HOST:10001 a "
                        "remote one (docs/SCALING.md)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ego_pose",
        description="Egocentric 3D body pose with a physics-simulated humanoid (ROS 2).")
    verbs = parser.add_subparsers(dest="verb", metavar="<verb>", required=True)

    p = verbs.add_parser(
        "inspect-motion", help="validate and retarget BVH mocap; report defects and FK error",
        description="Read BVH files, report defects found and how they were handled, "
                    "retarget onto the humanoid at 30 fps and measure the FK error.")
    p.add_argument("files", nargs="+", metavar="FILE", help="BVH file(s)")
    p.add_argument("--json", action="store_true", help="print JSON (one object per FILE)")
    p.add_argument("--render", metavar="OUT.mp4", help="write an off-screen video of the clip")
    p.add_argument("--config", metavar="YAML", help="retargeting parameters (see config/)")
    p.set_defaults(func=_inspect_motion)

    p = verbs.add_parser(
        "generate", help="synthesise egocentric takes (recordings + manifest) from BVH walks",
        description="Synthesise takes of walking, sitting, pushing and avoiding from real "
                    "BVH walks: head-camera video, VIO and ground truth, one rosbag2 (mcap) "
                    "recording per take, and manifest.json. Rerun with the same arguments to "
                    "resume.")
    p.add_argument("--bvh-dir", required=True, help="folder of BVH walks")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--takes", type=int, required=True, help="number of takes")
    p.add_argument("--seed", type=int, required=True, help="random seed")
    p.add_argument("--actions", default="sit,push,avoid,walk",
                   help="comma-separated actions, cycled over the takes (default: all four)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes (default 1); with --ray, Ray actors (0: one per "
                        "CPU of the cluster)")
    _add_ray(p, "make the takes on Ray actors")
    p.add_argument("--size", type=_size, default=(160, 120), metavar="WxH",
                   help="camera image size (default 160x120)")
    p.add_argument("--raw-images", action="store_true",
                   help="write sensor_msgs/Image (rgb8) instead of JPEG CompressedImage")
    p.add_argument("--no-vio-noise", action="store_true", help="VIO equals the true camera pose")
    p.add_argument("--turns-dir", help="real turning walks (MotionBuilder-skeleton BVH) whose "
                                       "turns the takes use (default: the shipped five)")
    p.add_argument("--no-real-turns", action="store_true",
                   help="synthesised turns only (pivoting on the planted foot, rate-capped)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_generate)

    p = verbs.add_parser(
        "inspect-recording", help="list a recording's topics; save camera frames as PNG",
        description="Read a recording (rosbag2 folder or .mcap file): topics and message "
                    "counts, the take's description, the ArUco markers OpenCV finds in its "
                    "camera frames; optionally write some frames as PNG.")
    p.add_argument("recording", help="rosbag2 folder or .mcap file")
    p.add_argument("--frames", help="comma-separated frame numbers to save, e.g. 0,60,120")
    p.add_argument("--png-dir", help="where to write the PNGs")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_inspect_recording)

    p = verbs.add_parser(
        "train-kinematic", help="train the kinematic pose regressor (PoseReg) on a data set",
        description="Train PoseReg (optical flow -> CNN -> causal LSTM -> kinematic state) "
                    "on the training split of a data set made by `ego_pose generate`.")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--out", required=True, help="checkpoint to write (.pt)")
    p.add_argument("--config", help="YAML of TrainConfig fields (see config/)")
    p.add_argument("--resume", action="store_true", help="continue from --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train_kinematic)

    p = verbs.add_parser(
        "train-policy", help="train the physics policy (ours or the EgoPose baseline) with PPO",
        description="PPO on the training split of a data set: the simulated humanoid imitates "
                    "the ground truth, driven by a residual on the kinematic pose from the "
                    "regressor (ours) or by absolute PD targets (egopose).")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--out", required=True, help="checkpoint to write (.pt)")
    p.add_argument("--variant", choices=("ours", "egopose", "ours_rfc"),
                   help="overrides the config's variant (default ours)")
    p.add_argument("--config", help="YAML of PPOConfig fields (see config/train_policy.yaml)")
    p.add_argument("--resume", action="store_true", help="continue from --out")
    p.add_argument("--init-from", help="start a new run from this checkpoint's networks (same "
                                       "variant; e.g. the imitation run's, "
                                       "config/train_policy_imitation.yaml)")
    p.add_argument("--workers", type=int,
                   help="rollout workers (overrides the config's workers)")
    _add_ray(p, "run the rollout workers as Ray actors (the same samples and checkpoint)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train_policy)

    p = verbs.add_parser(
        "evaluate-policy", help="physics policy metrics and fall resets beside zero-residual PD",
        description="Run the physics policy over a split as it runs online (kinematic targets "
                    "from the regressor placed on VIO, objects from the marker estimator, falls "
                    "and the fail-safe reset to the kinematic pose) and print E_root, E_joint, "
                    "E_vel, A_accel, E_mpjpe, falls, fail-safe resets and the mean root force "
                    "and torque per action, beside PD tracking of the same targets.")
    _policy_on_split(p, "the shipped one", "test")
    p.add_argument("--takes", type=int, help="only the first K takes of the split")
    p.add_argument("--targets", choices=("kinematic", "truth"), default="kinematic",
                   help="what the policy tracks: the regressor's VIO-placed poses among the "
                        "estimated objects (default, the method online), or the ground truth "
                        "among the true objects (an imitation policy's test)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_evaluate_policy)

    p = verbs.add_parser(
        "sweep-failsafe", help="measure the fail-safe's thresholds on a split",
        description="Run a policy (default: zero-residual PD) over the first takes of a split "
                    "with every pair of fail-safe thresholds (root tilt against the kinematic "
                    "pose, head camera against VIO) and print E_root, E_mpjpe, falls and "
                    "fail-safe resets per take for each.")
    _policy_on_split(p, "zero-residual PD", "train")
    p.add_argument("--takes", type=int, default=24,
                   help="the first K takes of the split (default 24; 0: all)")
    p.add_argument("--max-resets", type=float, default=12.0,
                   help="choose the lowest E_mpjpe among settings with at most this many "
                        "resets and falls per take (default 12: two a second)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_sweep_failsafe)

    p = verbs.add_parser(
        "object-catalog", help="write an object catalog from recordings' /take/info",
        description="The objects the recordings' /take/info describe (shapes, markers), "
                    "without their poses, as the catalog object_pose_node and "
                    "physics_policy_node read for live input (objects_file).")
    p.add_argument("--bag", action="append", required=True,
                   help="a recording (repeat for several)")
    p.add_argument("--out", required=True, help="the catalog YAML to write")
    p.set_defaults(func=_object_catalog)

    p = verbs.add_parser(
        "finetune-lambda", help="measure lambda_t's velocity gap on a split",
        description="The gap between the regressor's head velocity and VIO's, "
                    "|h_lv_hat - h_lv|^2, over every frame of a split, per action: its "
                    "quantiles, lambda_t = exp(-k gap) at each scale k, and the k at which the "
                    "median frame has lambda_t = 0.5 (dynamics/finetune.py).")
    p.add_argument("--data", required=True, help="data set directory (ego_pose generate)")
    p.add_argument("--split", default="train", choices=("train", "test", "all"))
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--scales", default="0.1",
                   help="comma-separated scales k to report lambda_t at (default 0.1, the "
                        "seed's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_finetune_lambda)

    p = verbs.add_parser(
        "evaluate", help="the benchmark tables: PoseReg, EgoPose, ours, ours fine-tuned",
        description="Run PoseReg, EgoPose, ours and ours fine-tuned on each take of a split "
                    "as they run online, and write OUT/results.json and OUT/RESULTS.md: the "
                    "single- and cross-subject tables, the ablation, and E_mpjpe, foot "
                    "skating, penetration, interaction success and fall resets. Fine-tuned "
                    "checkpoints and per-take numbers are kept in OUT: a rerun resumes.")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--split", default="test", choices=("train", "test", "all"))
    p.add_argument("--split-key", default="split", choices=("split", "cross_subject_split"),
                   help="the manifest's split: takes at random (default) or held-out "
                        "subjects (give models trained on that split's train set)")
    p.add_argument("--cross-subject", metavar="RESULTS_JSON",
                   help="a --split-key cross_subject_split run's results.json, shown as the "
                        "cross-subject table")
    p.add_argument("--out", required=True, help="folder for results.json and RESULTS.md")
    p.add_argument("--takes", type=int, help="only the first K takes of the split")
    p.add_argument("--actions", help="only these actions, comma-separated (e.g. sit,push,avoid)")
    p.add_argument("--policy", help="our policy (default: the shipped one)")
    p.add_argument("--egopose", help="the EgoPose policy (default: the shipped one)")
    p.add_argument("--rfc", help="an ours_rfc policy (residual root forces), run as one more "
                                 "method")
    p.add_argument("--imitation", help="a policy trained on true targets "
                                       "(config/train_policy_imitation.yaml), run on the truth: "
                                       "the ground_truth_policy row")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--finetune-config", help="YAML of FinetuneConfig fields")
    p.add_argument("--finetune-minutes", type=float,
                   help="wall-clock budget of each fine-tuning run (default: the config's)")
    p.add_argument("--finetune-iterations", type=int,
                   help="PPO iterations of each fine-tuning run, within the minutes (a budget "
                        "that other load on the machine does not change)")
    p.add_argument("--ablation-takes", type=int, default=1,
                   help="fine-tuning ablation on the first N takes of each action (default 1)")
    p.add_argument("--no-finetune", action="store_true",
                   help="skip fine-tuning (no ours_finetuned row, no ablation)")
    _add_ray(p, "fine-tune and score the takes on Ray actors")
    p.add_argument("--ray-workers", type=int,
                   help="with --ray: actors (default: one per CPU of the cluster)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_evaluate)

    p = verbs.add_parser(
        "soak", help="the graph on a looped recording for minutes: memory, latency, drops",
        description="Loop a recording through the whole graph (bag_player loop) and report, "
                    "per node, resident memory at the start and the end and its slope, CPU "
                    "and latency p50/p95/p99, and per minute frames in and out, drops, "
                    "latency and the physics node's resets (evaluation/soak.py).")
    p.add_argument("--minutes", type=float, required=True, help="how long to run")
    p.add_argument("--rate", type=float, default=1.0, help="playback rate (default 1.0)")
    p.add_argument("--bag", help="recording to loop (default: the shipped sample)")
    p.add_argument("--policy", help="physics policy checkpoint (default: the shipped one)")
    p.add_argument("--out", default="out/soak", help="folder for the nodes' logs")
    p.add_argument("--best-effort", action="store_true",
                   help="camera and VIO best effort, as from a live driver (an input faster "
                        "than the graph is dropped, not queued)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_soak)

    p = verbs.add_parser(
        "finetune", help="fine-tune the policy on one recording against its VIO trajectory",
        description="Test-time fine-tuning (no ground truth): PPO from the pretrained policy "
                    "with the VIO head rewards, the kinematic and action regularisers and the "
                    "adaptive lambda_t, within a few minutes (config/finetune.yaml).")
    p.add_argument("--bag", required=True, help="the recording")
    p.add_argument("--policy", help="pretrained policy (default: the shipped one)")
    p.add_argument("--out", required=True, help="fine-tuned checkpoint to write (.pt)")
    p.add_argument("--kinematic", help="regressor checkpoint (default: the shipped one)")
    p.add_argument("--config", help="YAML of FinetuneConfig fields")
    p.add_argument("--terms", help="comma-separated subset of r_hp,r_hq,r_hv,r_p_kin,r_a")
    p.add_argument("--no-lambda", action="store_true",
                   help="weight r_p_kin and r_a without lambda_t")
    p.add_argument("--quiet", action="store_true", help="no per-iteration log")
    p.set_defaults(func=_finetune)

    p = verbs.add_parser(
        "evaluate-kinematic", help="kinematic regressor metrics beside a mean-pose reference",
        description="E_root, E_joint, E_vel, A_accel, E_mpjpe per action of PoseReg on a "
                    "split, beside the mean training pose carried along the VIO trajectory, "
                    "and how far each subject's true states lie from the checkpoint's "
                    "training states.")
    p.add_argument("--data", required=True, help="data set folder (with manifest.json)")
    p.add_argument("--ckpt", help="checkpoint (default: the shipped one)")
    p.add_argument("--split", default="test", choices=("train", "test", "all"))
    p.add_argument("--split-key", default="split", choices=("split", "cross_subject_split"),
                   help="the manifest's split: takes at random (default) or held-out subjects")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_evaluate_kinematic)

    p = verbs.add_parser(
        "run", help="run the node graph on a recording; record, score and render the estimate",
        description="Start the nodes as separate processes on a private ROS domain, replay "
                    "a recording through them, record the estimates to OUT/estimate.mcap, "
                    "score them against the ground truth (OUT/metrics.json) and render "
                    "OUT/estimate.mp4. Without --bag: the shipped sample.")
    p.add_argument("--bag", help="recording (default: bags/samples/take_0000)")
    p.add_argument("--out", default="out/run", help="output folder (default out/run)")
    p.add_argument("--rate", type=float, default=1.0,
                   help="playback rate (default 1.0); 0: as fast as the graph keeps up")
    p.add_argument("--policy", help="physics policy checkpoint (default: the shipped one)")
    p.add_argument("--finetune", action="store_true",
                   help="first fine-tune the policy on the recording (OUT/finetuned.pt), then "
                        "run with it")
    p.add_argument("--no-video", action="store_true", help="skip estimate.mp4")
    p.add_argument("--live", action="store_true",
                   help="estimate from live input (a camera driver and a VIO node on camera/* "
                        "and vio/odometry) until Ctrl-C, instead of replaying a recording")
    p.add_argument("--record", action="store_true",
                   help="with --live: record the estimates to OUT/estimate.mcap")
    p.add_argument("--seconds", type=float,
                   help="with --live: stop after this long (default: at Ctrl-C or SIGTERM)")
    p.add_argument("--foxglove", type=int, nargs="?", const=8765, metavar="PORT",
                   help="serve the running estimate live to Foxglove on ws://127.0.0.1:PORT "
                        "(default port 8765; docs/foxglove_layout.json lays out the panels)")
    p.add_argument("--size", default="1280x480",
                   help="estimate.mp4's size, WIDTHxHEIGHT: two panels side by side "
                        "(default 1280x480)")
    p.add_argument("--objects", help="object catalog (YAML, e.g. config/objects.yaml) for a "
                                     "recording without /take/info, as a live system has")
    p.add_argument("--namespace",
                   help="run every node in this ROS namespace (e.g. /wearer1; default: none)")
    p.add_argument("--domain", type=int,
                   help="ROS_DOMAIN_ID of the graph (default: a private one per run); graphs "
                        "in different namespaces may share one")
    p.add_argument("--record-features", action="store_true",
                   help="also record the intermediate features /ego/flow and "
                        "/ego/kinematic/context (most of the recording's bytes)")
    p.set_defaults(func=_run)

    p = verbs.add_parser(
        "bench", help="measure physics, each stage, the whole graph and training speed",
        description="Physics steps/s beside gymnasium's Humanoid-v5, each stage per frame "
                    "(median, p95), the graph's real-time factor and latency, and training "
                    "samples/s, measured on this machine in one run (docs/PERFORMANCE.md).")
    p.add_argument("--policy", help="policy checkpoint (default: the shipped one)")
    p.add_argument("--no-graph", action="store_true", help="skip the two `ego_pose run`s")
    p.add_argument("--no-training", action="store_true", help="skip the training speeds")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_bench)

    p = verbs.add_parser(
        "bench-scaling", help="PPO samples/s on Ray against the process pool, and a projection",
        description="PPO on the sample takes with the shipped policy's settings: the process "
                    "pool and a local Ray with 1 and 2 workers, Ray's overhead, and the "
                    "samples/s a larger node would give (docs/SCALING.md).")
    p.add_argument("--iterations", type=int, default=5, help="per run (default 5)")
    p.add_argument("--samples-per-iter", type=int, default=8192, help="default 8192")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_bench_scaling)

    p = verbs.add_parser(
        "build-humanoid", help="regenerate the humanoid MJCF from the CMU skeleton",
        description="Write the humanoid MJCF from the CMU rest skeleton and humanoid/spec.py.")
    p.add_argument("--out", help="where to write (default: the packaged model)")
    p.add_argument("--check", action="store_true",
                   help="only check that the file is up to date (exit 1 if not)")
    p.add_argument("--json", action="store_true",
                   help="with --check: also measure the physics and print one JSON object: "
                        "stands_s (how long a neutral pose stands under PD at its own pose, "
                        "capped at 10) and gt_walk_falls (falls of PD tracking of the shipped "
                        "walks' own poses)")
    p.set_defaults(func=_build_humanoid)
    return parser


def main(argv: list[str] | None = None) -> int:
    # Off-screen rendering needs EGL; it must be chosen before mujoco is first imported.
    os.environ.setdefault("MUJOCO_GL", "egl")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
