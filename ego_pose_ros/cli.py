"""`ego_pose <verb>`: the package's command line.

Each verb imports what it needs when it runs, so that `ego_pose --help` is instant and a
verb's heavy dependencies (MuJoCo rendering, torch) load only for that verb.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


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
    from ego_pose_ros.humanoid.mjcf import build_mjcf
    from ego_pose_ros.humanoid.model import humanoid_xml_path, load_model, reference_skeleton

    xml = build_mjcf(reference_skeleton())
    out = Path(args.out) if args.out else humanoid_xml_path()
    if args.check:
        current = out.read_text() if out.exists() else ""
        if current != xml:
            print(f"{out} is out of date: run `ego_pose build-humanoid`", file=sys.stderr)
            return 1
        print(f"{out} is up to date")
        return 0
    tmp = out.with_suffix(".tmp")
    tmp.write_text(xml)
    os.replace(tmp, out)
    model = load_model(out)
    print(f"wrote {out}: {model.nbody - 1} bodies, nq {model.nq}, nv {model.nv}, "
          f"{model.nu} actuators, mass {model.body_mass.sum():.1f} kg")
    return 0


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
        "build-humanoid", help="regenerate the humanoid MJCF from the CMU skeleton",
        description="Write the humanoid MJCF from the CMU rest skeleton and humanoid/spec.py.")
    p.add_argument("--out", help="where to write (default: the packaged model)")
    p.add_argument("--check", action="store_true",
                   help="only check that the file is up to date (exit 1 if not)")
    p.set_defaults(func=_build_humanoid)
    return parser


def main(argv: list[str] | None = None) -> int:
    # Off-screen rendering needs EGL; it must be chosen before mujoco is first imported.
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
