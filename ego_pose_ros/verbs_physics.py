"""The handlers of the physics verbs (`ego_pose build-humanoid`, `sweep-failsafe`,
`sweep-balance`), under the one error rule of :func:`ego_pose_ros.verbs.verb`; each imports
what it needs when it runs."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ego_pose_ros.verbs import verb


@verb
def _build_humanoid(args: argparse.Namespace) -> int:
    from ego_pose_ros.atomic import write_text_atomic
    from ego_pose_ros.dynamics.standing import physics_check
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
        report = {"file": str(out), "up_to_date": True, **physics_check(load_model(out))}
        print(json.dumps(report, indent=2))
        return 0
    write_text_atomic(out, xml)
    model = load_model(out)
    print(f"wrote {out}: {model.nbody - 1} bodies, nq {model.nq}, nv {model.nv}, "
          f"{model.nu} actuators, mass {model.body_mass.sum():.1f} kg")
    return 0


@verb
def _sweep_failsafe(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.evaluate_policy import format_sweep, sweep_failsafe

    result = sweep_failsafe(args.data, args.policy, args.split, args.takes or None,
                            args.kinematic, progress=not args.json,
                            max_resets=args.max_resets)
    print(json.dumps(result, indent=1) if args.json else format_sweep(result))
    return 0


@verb
def _sweep_balance(args: argparse.Namespace) -> int:
    from ego_pose_ros.evaluation.balance_sweep import format_sweep, sweep_balance

    result = sweep_balance(args.data, args.split, args.every, progress=not args.json)
    print(json.dumps(result, indent=1) if args.json else format_sweep(result))
    return 0


def add_parsers(verbs) -> None:
    """The physics verbs' parsers, on the `ego_pose` subparsers ``verbs``."""
    p = verbs.add_parser(
        "build-humanoid", help="regenerate the humanoid MJCF from the CMU skeleton",
        description="Write the humanoid MJCF from the CMU rest skeleton and humanoid/spec.py.")
    p.add_argument("--out", help="where to write (default: the packaged model)")
    p.add_argument("--check", action="store_true",
                   help="only check that the file is up to date (exit 1 if not)")
    p.add_argument("--json", action="store_true",
                   help="with --check: also measure the physics and print one JSON object: "
                        "stands_s (how long a neutral pose stands under PD at its own pose, "
                        "capped at 10), gt_walk_falls (falls of PD tracking of the shipped "
                        "walks' own poses) and gt_walk_falls_balanced (the same with the "
                        "balance feedback, dynamics/balance.py)")
    p.set_defaults(func=_build_humanoid)

    p = verbs.add_parser(
        "sweep-balance", help="measure the balance feedback's gains on a split",
        description="PD tracking of the ground truth among the true objects (no fail-safe, "
                    "reset to the truth after a fall) on every Nth sit, push and avoid take "
                    "of a split: plain, with the shipped balance gains, and with each gain "
                    "varied alone; prints falls per take and E_mpjpe for each.")
    p.add_argument("--data", required=True, help="a dataset directory (ego_pose generate)")
    p.add_argument("--split", default="train", choices=("train", "test", "all"),
                   help="the takes to measure on (default train)")
    p.add_argument("--every", type=int, default=3,
                   help="every Nth sit, push and avoid take of the split (default 3)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_sweep_balance)
