"""The handlers of `ego_pose <verb>` (the parser is ego_pose_ros/cli.py): each takes the parsed
arguments and returns the exit code, under one error rule (:func:`verb`).

Each handler imports what it needs when it runs, so that `ego_pose --help` is instant and a
verb's heavy dependencies (MuJoCo rendering, torch) load only for that verb.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
from pathlib import Path

from ego_pose_ros.cluster import RayError  # no Ray until a verb is given --ray
import tempfile


def _user_errors() -> tuple[type, ...]:
    """What a verb reports as ``error: ...`` with exit code 2: bad input (ValueError and the
    package's kinds of it: RecordingError, CheckpointError, GenerateError, BvhError, ...), a
    file that cannot be read or written, a graph (RunError) or a cluster (RayError) that
    cannot run. Imported when an exception comes, so that ``ego_pose --help`` stays instant."""
    from ego_pose_ros.launcher import RunError

    return ValueError, OSError, RunError, RayError


def verb(handler):
    """A verb's handler, with the command line's one error rule (:func:`_user_errors`); any
    other exception is a bug and keeps its traceback."""
    @functools.wraps(handler)
    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except Exception as exc:
            if not isinstance(exc, _user_errors()):
                raise
            print(f"error: {exc}", file=sys.stderr)
            return 2

    return run


@verb
def _inspect_motion(args: argparse.Namespace) -> int:
    from ego_pose_ros.humanoid.model import load_model
    from ego_pose_ros.motion.posture import by_subject
    from ego_pose_ros.motion.retarget import RetargetConfig, format_report, load_motion

    if args.render and len(args.files) != 1:
        print("error: --render takes exactly one FILE", file=sys.stderr)
        return 2
    config = RetargetConfig.from_yaml(args.config) if args.config else RetargetConfig()
    model = load_model()
    reports = []
    for path in args.files:
        result = load_motion(path, model, config)
        report = result.report()
        reports.append(report)
        if not args.json:
            print(format_report(report))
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
        for subject, p in by_subject(reports).items():
            clips = f"{p['clips']} clip" + "s" * (p["clips"] != 1)
            print(f"  subject {subject} ({clips}): pelvis pitched "
                  f"{p['pelvis_pitch_deg']:+.1f} deg forward, head turned "
                  f"{p['head_pelvis_yaw_deg']:+.1f} deg from the pelvis")
    return 0


@verb
def _generate(args: argparse.Namespace) -> int:
    from ego_pose_ros.dataset.generate import GenerateConfig, generate

    config = GenerateConfig(
        bvh_dir=args.bvh_dir, out=args.out, takes=args.takes, seed=args.seed,
        actions=tuple(a for a in args.actions.split(",") if a), workers=args.workers,
        ray=args.ray,
        width=args.size[0], height=args.size[1], compressed=not args.raw_images,
        vio_noise=not args.no_vio_noise,
        turns_dir=None if args.no_real_turns else (args.turns_dir or GenerateConfig.turns_dir))
    manifest = generate(config, progress=not args.quiet)
    takes = manifest["takes"]
    seconds = sum(t["seconds"] for t in takes)
    size = sum(t["bytes"] for t in takes)
    fps = [t["render_fps"] for t in takes]
    print(f"{len(takes)} takes in {args.out}: {size / 1e6:.1f} MB, "
          f"{seconds / len(takes):.1f} s per take of work, "
          f"render {sum(fps) / len(fps):.0f} frames/s")
    return 0


@verb
def _inspect_recording(args: argparse.Namespace) -> int:
    from ego_pose_ros.dataset.inspect import inspect_recording

    try:
        frames = [int(f) for f in args.frames.split(",") if f] if args.frames else []
    except ValueError:
        print(f"error: --frames expects comma-separated frame numbers, found {args.frames!r}",
              file=sys.stderr)
        return 2
    report = inspect_recording(args.recording, frames, args.png_dir)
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


@verb
def _train_kinematic(args: argparse.Namespace) -> int:
    from ego_pose_ros.kinematic.train import TrainConfig, train

    config = TrainConfig.from_yaml(args.config) if args.config else TrainConfig()
    summary = train(args.data, args.out, config, resume=args.resume,
                    progress=not args.quiet)
    print(json.dumps(summary))
    return 0


@verb
def _train_policy(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.ppo import PPOConfig
    from ego_pose_ros.dynamics.train import train_policy
    from ego_pose_ros.dynamics.reference import reference_paths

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
    print(json.dumps({k: v for k, v in summary.items() if k != "history"}))
    return 0


@verb
def _evaluate_policy(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.evaluate_policy import evaluate_policy, format_table, summary_json

    result = evaluate_policy(args.data, args.policy, args.split, args.kinematic,
                             progress=not args.json, takes=args.takes,
                             targets=args.targets, split_key=args.split_key,
                             floor_margin=args.floor_margin)
    print(json.dumps(summary_json(result), indent=1) if args.json else format_table(result))
    return 0


@verb
def _probe_policy(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.probe import format_probe, probe_policy

    result = probe_policy(args.data, args.policy, args.split, args.kinematic, args.starts,
                          args.steps, args.seed, args.zero_action, args.takes or None)
    print(json.dumps(result, indent=1) if args.json else format_probe(result))
    return 0


@verb
def _finetune_lambda(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.targets import format_lambda, lambda_distribution

    scales = tuple(float(k) for k in args.scales.split(","))
    result = lambda_distribution(args.data, args.split, args.kinematic, scales)
    print(json.dumps(result, indent=1) if args.json else format_lambda(result))
    return 0


@verb
def _object_catalog(args: argparse.Namespace) -> int:
    from ego_pose_ros.scene.catalog import catalog_from_recordings, write_catalog

    objects = catalog_from_recordings(args.bag)
    write_catalog(args.out, objects, "# The object catalog (ego_pose_ros/scene/catalog.py): "
                  "written by `ego_pose object-catalog`\n# from the /take/info of "
                  + ", ".join(str(b) for b in args.bag) + ".")
    print(f"wrote {len(objects)} objects to {args.out}: "
          + ", ".join(f"{o['name']} ({o['kind']}, marker {o['marker_id']})" for o in objects))
    return 0


@verb
def _bench(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.bench import bench, format_report

    result = bench(args.policy, with_graph=not args.no_graph,
                   with_training=not args.no_training)
    print(json.dumps(result, indent=1) if args.json else format_report(result))
    return 0


@verb
def _bench_scaling(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.scaling import format_scaling, scaling

    with tempfile.TemporaryDirectory() as tmp:
        result = scaling(Path(tmp), args.iterations, args.samples_per_iter,
                         log=(lambda *_: None) if args.json else print)
    print(json.dumps(result, indent=1) if args.json else format_scaling(result))
    return 0


@verb
def _soak(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.soak import format_soak, soak

    try:
        result = soak(args.minutes, args.rate, args.bag, args.out, args.policy,
                      log=(lambda *a, **k: None) if args.json else print,
                      best_effort=args.best_effort)
    except KeyboardInterrupt:
        print("interrupted: every node was stopped", file=sys.stderr)
        return 130
    print(json.dumps(result, indent=1) if args.json else format_soak(result))
    return 0


@verb
def _finetune(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.finetune import FinetuneConfig, finetune

    config = FinetuneConfig.from_yaml(args.config) if args.config else FinetuneConfig()
    if args.terms:
        config = dataclasses.replace(config, terms=tuple(args.terms.split(",")))
    if args.no_lambda:
        config = dataclasses.replace(config, adaptive_lambda=False)
    summary = finetune(args.bag, args.policy, args.out, config, args.kinematic,
                       log=(lambda *_: None) if args.quiet else print)
    print(json.dumps(summary))
    return 0


@verb
def _evaluate(args: argparse.Namespace) -> int:
    from ego_pose_ros.dynamics.finetune import FinetuneConfig
    from ego_pose_ros.evaluation.benchmark import BenchmarkConfig, evaluate_benchmark
    from ego_pose_ros.evaluation.tables import checks

    ft_config = (FinetuneConfig.from_yaml(args.finetune_config) if args.finetune_config
                 else FinetuneConfig())
    if args.finetune_minutes is not None:
        ft_config = dataclasses.replace(ft_config, ppo=dataclasses.replace(
            ft_config.ppo, max_minutes=args.finetune_minutes))
    if args.finetune_iterations is not None:
        ft_config = dataclasses.replace(ft_config, ppo=dataclasses.replace(
            ft_config.ppo, iterations=args.finetune_iterations))
    actions = tuple(a.strip() for a in args.actions.split(",")) if args.actions else None
    config = BenchmarkConfig(split=args.split, split_key=args.split_key, takes=args.takes,
                             actions=actions,
                             ablation_takes=args.ablation_takes, finetune=ft_config,
                             finetune_enabled=not args.no_finetune, media=not args.no_media)
    command = "ego_pose " + " ".join(args.argv)
    result = evaluate_benchmark(args.data, args.out, config, args.policy, args.egopose,
                                args.kinematic, command=command,
                                log=(lambda *_: None) if args.quiet else print,
                                cross_subject=args.cross_subject, rfc=args.rfc,
                                imitation=args.imitation, ray=args.ray,
                                ray_workers=args.ray_workers)
    print(Path(args.out) / "RESULTS.md")
    print("\n".join(checks(result)))
    return 0


@verb
def _evaluate_kinematic(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.evaluate_kinematic import evaluate_kinematic, format_table, summary_json

    result = evaluate_kinematic(args.data, args.ckpt, args.split, progress=not args.json,
                                split_key=args.split_key)
    print(json.dumps(summary_json(result), indent=1) if args.json else format_table(result))
    return 0


@verb
def _run(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.run import format_metrics, run
    from ego_pose_ros.evaluation.video import parse_size

    if args.live:
        return _run_live(args)
    if args.finetune == "online":
        return _run_online(args)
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
                     video_size=parse_size(args.size), foxglove=args.foxglove,
                     passes=args.passes or 1)
    except KeyboardInterrupt:
        print("interrupted: every node was stopped", file=sys.stderr)
        return 130
    print(format_metrics(result))
    print(f"wrote {args.out}/estimate.mcap, {args.out}/metrics.json"
          + ("" if args.no_video else f", {args.out}/estimate.mp4"))
    return 0 if result["frames_out"] > 0 else 1


@verb
def _run_online(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.adaptation import format_adaptation, run_online
    from ego_pose_ros.evaluation.video import parse_size

    try:
        summary = run_online(args.bag, Path(args.out), args.rate, args.passes or 10,
                             args.policy, not args.no_video, args.objects,
                             parse_size(args.size), args.namespace, args.domain,
                             args.foxglove, args.adapt_config)
    except KeyboardInterrupt:
        print("interrupted: every node was stopped", file=sys.stderr)
        return 130
    print(format_adaptation(summary, args.out))
    return 0 if summary["frames_out"] > 0 else 1


@verb
def _run_live(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.run import run_live

    if args.bag or args.finetune:
        print("error: --live takes no --bag or --finetune (it estimates from live input)",
              file=sys.stderr)
        return 2
    try:
        summary = run_live(Path(args.out), args.policy, args.objects, args.record,
                           args.namespace, args.domain, args.foxglove, args.seconds,
                           log=lambda *a, **k: print(*a, **k))
    except KeyboardInterrupt:
        print("interrupted while the graph came up: every node was stopped", file=sys.stderr)
        return 130
    print(f"live: {summary['frames_out_live']} frames estimated; wrote {args.out}/live.json"
          + (f", {summary['recording']}" if summary.get("recording") else ""))
    return 1 if summary["dead"] else 0
