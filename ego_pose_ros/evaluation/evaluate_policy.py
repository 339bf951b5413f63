"""`ego_pose evaluate-policy`: the physics policy on a split, beside zero-residual PD tracking;
`ego_pose sweep-failsafe`: the fail-safe's thresholds measured on a split.

Each take runs as it would online: the regressor's kinematic pose from the take's flow, each
frame placed on its VIO camera pose (kinematic/infer.py, take_targets), the objects placed
from the marker-based object-pose estimator's tracks (on the VIO camera pose; the rule of
dynamics/objects.py), the
humanoid started from the kinematic pose of frame 0, and a fall or the fail-safe
(dynamics/failsafe.py) resetting it to the kinematic pose of that frame. The zero-residual
row is the same loop with a zero action: plain PD tracking of the same kinematic targets.
``fall_resets`` is the mean number of physical falls per take, ``failsafe_resets`` the
fail-safe's resets.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ego_pose_ros.dataset.reader import take_paths
from ego_pose_ros.dataset.takes import REPORT_ORDER
from ego_pose_ros.dynamics.failsafe import FailSafe
from ego_pose_ros.dynamics.loop import run_take
from ego_pose_ros.dynamics.policy import PolicyRunner
from ego_pose_ros.dynamics.reference import (TARGETS, TakeReference, object_estimates,
                                             reference_paths)
from ego_pose_ros.evaluation.metrics import evaluate_motion
from ego_pose_ros.evaluation.rows import aggregate_rows, method_row
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.scene.objects import SceneObject

TABLE_KEYS = ("E_root", "E_joint", "E_vel", "A_accel", "E_mpjpe", "success", "foot_skate_mm",
              "penetration_mm", "float_mm", "fall_resets", "failsafe_resets", "force_N",
              "torque_Nm", "root_cm", "tilt_deg", "yaw_deg")


def evaluate_policy(data_dir: str | Path, policy: str | Path | None = None,
                    split: str = "test", kinematic: str | Path | None = None,
                    progress: bool = False, takes: int | None = None,
                    targets: str = "kinematic", split_key: str = "split",
                    floor_margin: float | None = None) -> dict:
    """The policy and PD tracking of the same targets over a split: as it runs online
    (``targets="kinematic"``: the regressor's VIO-placed poses, the marker estimator's
    objects), or tracking the ground truth among the objects where they truly are
    (``"truth"``: what an imitation policy is scored on). ``split_key``: the manifest's
    split, ``cross_subject_split`` for the held-out subjects. ``floor_margin`` (m): run both
    on a floor with this contact margin instead of the policy's own (EnvConfig.floor_margin):
    what a floor would do to a policy not trained on it."""

    if targets not in TARGETS:
        raise ValueError(f"targets must be one of {TARGETS}, found {targets!r}")

    data_dir = Path(data_dir)
    model = load_model()
    layout = JointLayout.from_model(model)
    trained = PolicyRunner.from_checkpoint(policy, layout)
    if floor_margin is not None:
        trained = PolicyRunner(trained.payload, layout, dataclasses.replace(
            trained.env_config, floor_margin=float(floor_margin)))
    runners = {"policy": trained,
               "zero_residual": PolicyRunner(None, layout, trained.env_config)}
    sel = None if split == "all" else split
    paths = take_paths(data_dir, sel, split_key)
    refs = reference_paths(data_dir, sel, kinematic, progress=progress, split_key=split_key)
    if takes:
        paths, refs = paths[:takes], refs[:takes]
    rows = {k: [] for k in runners}
    per_take = []
    for path, ref_path in tqdm(list(zip(paths, refs)), unit="take", disable=not progress):
        ref = TakeReference.load(ref_path)
        if targets == "truth":
            ref, estimates = ref.with_true_targets(layout), ref.true_object_tracks()
        else:
            estimates = object_estimates(path, layout, data_dir / "cache" / "objects")
        objects = [SceneObject.from_description(d) for d in ref.objects]
        entry = {"id": ref.take_id, "action": ref.action}
        for name, runner in runners.items():
            boxes: dict = {}
            qpos, falls, resets = run_take(runner, ref, estimates, object_positions=boxes)
            row = method_row(model, layout, qpos, ref, objects, boxes, falls, resets, runner)
            rows[name].append((ref.action, row))
            entry[name] = row
        per_take.append(entry)
    return {**{k: aggregate_rows(v) for k, v in rows.items()},
            "split": split, "split_key": split_key, "targets": targets, "takes": per_take,
            "policy_checkpoint": str(policy or "shipped"),
            "floor_margin": trained.env_config.floor_margin}


def summary_json(result: dict) -> dict:
    return {name: {action: {k: v for k, v in row.items() if k in TABLE_KEYS}
                   for action, row in result[name].items()}
            for name in ("policy", "zero_residual")}


def format_table(result: dict) -> str:
    key = "" if result.get("split_key", "split") == "split" else f" of {result['split_key']}"
    lines = [f"split {result['split']}{key}: {result['policy']['overall']['takes']} takes, "
             f"{result.get('targets', 'kinematic')} targets"
             + (f", floor margin {1000 * result['floor_margin']:g} mm"
                if result.get("floor_margin") else "")
             + " (resets: mean per take; success: share of the takes with an interaction)",
             f"{'action':8s} {'method':14s} " + " ".join(f"{k:>15s}" for k in TABLE_KEYS)]
    actions = [a for a in (*REPORT_ORDER, "overall") if a in result["policy"]]
    for action in actions:
        for name in ("policy", "zero_residual"):
            row = result[name][action]
            lines.append(f"{action:8s} {name:14s} " + " ".join(
                f"{'-':>15s}" if row[k] is None else f"{row[k]:15.3f}" for k in TABLE_KEYS))
    return "\n".join(lines)


SWEEP_TILTS_DEG = (0.0, 10.0, 15.0, 20.0, 30.0, 45.0)
SWEEP_HEADS_M = (0.0, 0.2, 0.3, 0.5, 1.0)


def sweep_failsafe(data_dir: str | Path, policy: str | Path | None = None,
                   split: str = "train", takes: int | None = 24,
                   kinematic: str | Path | None = None, tilts=SWEEP_TILTS_DEG,
                   heads=SWEEP_HEADS_M, progress: bool = False,
                   max_resets: float = 12.0) -> dict:
    """Every (tilt, head) pair of fail-safe thresholds (0: that test off) on the first
    ``takes`` takes of a split, the policy (None: zero-residual PD) otherwise unchanged:
    E_root, E_mpjpe, falls and fail-safe resets per take, each the mean over the takes.
    ``best``: the pair of lowest E_mpjpe (the world-frame error a user sees) among those
    with at most ``max_resets`` resets and falls per take (a fail-safe that fires every few
    frames lowers the error by replaying the kinematic pose, not by simulating)."""

    data_dir = Path(data_dir)
    model = load_model()
    layout = JointLayout.from_model(model)
    base = PolicyRunner.from_checkpoint(policy, layout) if policy else PolicyRunner(None, layout)
    sel = None if split == "all" else split
    paths = take_paths(data_dir, sel)
    refs = reference_paths(data_dir, sel, kinematic, progress=progress)
    if takes:
        paths, refs = paths[:takes], refs[:takes]
    loaded = [(TakeReference.load(r), object_estimates(p, layout,
                                                       data_dir / "cache" / "objects"))
              for p, r in zip(paths, refs)]
    rows = []
    pairs = [(t, h) for t in tilts for h in heads]
    for tilt, head in tqdm(pairs, unit="setting", disable=not progress):
        config = dataclasses.replace(base.env_config, failsafe=FailSafe(tilt, head))
        runner = PolicyRunner(base.payload, layout, config)
        acc = {k: [] for k in ("E_root", "E_mpjpe", "fall_resets", "failsafe_resets")}
        for ref, estimates in loaded:
            qpos, falls, resets = run_take(runner, ref, estimates)
            m = evaluate_motion(model, layout, qpos, ref.gt_qpos, 30.0)
            acc["E_root"].append(m["E_root"])
            acc["E_mpjpe"].append(m["E_mpjpe"])
            acc["fall_resets"].append(falls)
            acc["failsafe_resets"].append(resets)
        rows.append({"max_tilt_deg": tilt, "max_head_m": head,
                     **{k: float(np.mean(v)) for k, v in acc.items()}})
    allowed = [r for r in rows if r["fall_resets"] + r["failsafe_resets"] <= max_resets]
    best = min(allowed or rows, key=lambda r: r["E_mpjpe"])
    return {"split": split, "takes": len(loaded), "policy": str(policy or "zero_residual"),
            "max_resets": max_resets, "rows": rows, "best": best}


def format_sweep(result: dict) -> str:
    lines = [f"fail-safe sweep: {result['policy']} on {result['takes']} takes of split "
             f"{result['split']} (0: that test off; means per take; the mark: lowest E_mpjpe "
             f"with at most {result.get('max_resets', 12.0):g} resets and falls per take)",
             f"{'tilt deg':>9s} {'head m':>7s} {'E_root':>8s} {'E_mpjpe':>8s} {'falls':>7s} "
             f"{'resets':>7s}"]
    for r in result["rows"]:
        mark = "  <- chosen" if r == result["best"] else ""
        lines.append(f"{r['max_tilt_deg']:9.1f} {r['max_head_m']:7.2f} {r['E_root']:8.3f} "
                     f"{r['E_mpjpe']:8.1f} {r['fall_resets']:7.2f} {r['failsafe_resets']:7.2f}"
                     + mark)
    return "\n".join(lines)
