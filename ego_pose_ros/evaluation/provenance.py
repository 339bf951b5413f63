"""Where a benchmark run's numbers come from: the split each model was trained on, read from
its checkpoint, and the cross-subject run whose results a single-subject run carries."""

from __future__ import annotations

import json
from pathlib import Path

from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.kinematic import checkpoint as kin_ckpt
from ego_pose_ros.kinematic.infer import DEFAULT_CHECKPOINT as KINEMATIC


def trained_on(policy: Path, egopose: Path, kinematic: str | Path | None,
               rfc: str | Path | None = None, imitation: str | Path | None = None) -> dict:
    """The manifest split each model's training set came from, read from its checkpoint
    (checkpoints from before the split was recorded were trained on ``split``); the ours_rfc
    and imitation policies only where the run has them."""
    policies = {"ours": policy, "egopose": egopose, "ours_rfc": rfc,
                "ground_truth_policy": imitation}
    out = {name: pol.load(path).get("config", {}).get("split_key", "split")
           for name, path in policies.items() if path is not None}
    data = kin_ckpt.load(Path(kinematic or KINEMATIC)).get("data", {})
    return out | {"kinematic": data.get("split_key", "split")}


def cross_subject_run(path: str | Path) -> dict:
    """A cross-subject run's results.json, checked to be one."""
    path = Path(path)
    try:
        run = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: cannot read a results.json ({exc})") from exc
    key = run.get("meta", {}).get("split_key") if isinstance(run, dict) else None
    if key != "cross_subject_split" or "ours" not in run:
        raise ValueError(f"{path}: expected the results.json of an `ego_pose evaluate "
                         f"--split-key cross_subject_split` run, found split_key {key!r}")
    return run
