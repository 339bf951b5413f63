"""`ego_pose sweep-balance`: the balance feedback's gains measured on the training split.

PD tracking of the ground truth among the true objects (the benchmark's ground_truth row, no
fail-safe, reset to the truth after a fall) on every ``every``-th sit, push and avoid take of a
split, once without the feedback, once with the shipped gains (:class:`BalanceGains`) and once
per variation of one gain: falls per take (per action and overall) and E_mpjpe. The shipped
gains are the setting of fewest falls of such a sweep (README, "The humanoid").
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ego_pose_ros.dataset.reader import load_manifest, take_paths
from ego_pose_ros.dynamics.balance import BalanceGains
from ego_pose_ros.dynamics.failsafe import OFF
from ego_pose_ros.dynamics.loop import run_take
from ego_pose_ros.dynamics.policy import OURS_CHECKPOINT, PolicyRunner
from ego_pose_ros.dynamics.reference import TakeReference, reference_paths
from ego_pose_ros.evaluation.metrics import evaluate_motion
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model

ACTIONS = ("sit", "push", "avoid")
# each gain's other values, tried one at a time around the shipped gains
VARIATIONS = {"torso_kp": (2000.0, 4000.0), "torso_kd": (100.0, 200.0),
              "yaw_share": (0.3, 1.0), "pelvis_kp": (0.0, 1000.0), "pelvis_kd": (0.0, 200.0),
              "step_cd": (0.3,), "step_cv": (0.0, 0.6)}


def settings(base: BalanceGains = BalanceGains(), variations: dict | None = None
             ) -> list[tuple[str, BalanceGains | None]]:
    """(name, gains) of every setting the sweep runs: plain PD, the base gains, and each
    variation of one gain (``variations``: gain -> other values; default VARIATIONS)."""
    out: list[tuple[str, BalanceGains | None]] = [("plain PD", None), ("shipped", base)]
    for key, values in (VARIATIONS if variations is None else variations).items():
        out += [(f"{key}={v:g}", dataclasses.replace(base, **{key: v})) for v in values
                if v != getattr(base, key)]
    return out


def sweep_balance(data_dir: str | Path, split: str = "train", every: int = 3,
                  progress: bool = False, variations: dict | None = None) -> dict:
    """Falls per take (per action, overall) and E_mpjpe of each of :func:`settings` on every
    ``every``-th sit, push and avoid take of ``split``; ``best``: the setting of fewest falls."""
    if every < 1:
        raise ValueError(f"every must be at least 1, found {every}")
    data_dir = Path(data_dir)
    model = load_model()
    layout = JointLayout.from_model(model)
    sel = None if split == "all" else split
    manifest = {t["path"]: t for t in load_manifest(data_dir)["takes"]}
    paths = take_paths(data_dir, sel)
    refs = reference_paths(data_dir, sel, None, progress=progress)
    chosen = [(p, r) for p, r in zip(paths, refs) if manifest[p.name]["action"] in ACTIONS]
    chosen = chosen[::every]
    if not chosen:
        raise ValueError(f"{data_dir}: no sit, push or avoid take in split {split!r}")
    loaded = [TakeReference.load(r) for _, r in chosen]
    physics = dataclasses.replace(PolicyRunner.from_checkpoint(OURS_CHECKPOINT, layout)
                                  .env_config, failsafe=OFF)  # the benchmark's tracking
    rows = []
    for name, gains in tqdm(settings(variations=variations), unit="setting", disable=not progress):
        runner = PolicyRunner(None, layout, physics, balance=gains)
        falls: dict[str, list[int]] = {a: [] for a in ACTIONS}
        mpjpe = []
        for ref in loaded:
            qpos, n, _ = run_take(runner, ref.with_true_targets(layout), ref.true_object_tracks())
            falls[ref.action].append(n)
            mpjpe.append(evaluate_motion(model, layout, qpos, ref.gt_qpos, 30.0)["E_mpjpe"])
        rows.append({"setting": name, "gains": None if gains is None else gains.to_dict(),
                     **{a: float(np.mean(v)) for a, v in falls.items() if v},
                     "overall": float(np.mean(sum(falls.values(), []))),
                     "E_mpjpe": float(np.mean(mpjpe))})
    best = min((r for r in rows if r["gains"] is not None), key=lambda r: r["overall"])
    return {"data": str(data_dir), "split": split, "every": every, "takes": len(loaded),
            "rows": rows, "best": best["setting"]}


def format_sweep(result: dict) -> str:
    lines = [f"{result['data']}, split {result['split']}: {result['takes']} sit, push and "
             f"avoid takes (every {result['every']}); falls per take of PD tracking of the "
             "truth", "", "| setting | sit | push | avoid | overall | E_mpjpe (mm) |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in result["rows"]:
        lines.append(f"| {r['setting']} | " + " | ".join(
            f"{r[k]:.2f}" if k in r else "-" for k in (*ACTIONS, "overall"))
            + f" | {r['E_mpjpe']:.1f} |")
    lines += ["", f"fewest falls: {result['best']}"]
    return "\n".join(lines)
