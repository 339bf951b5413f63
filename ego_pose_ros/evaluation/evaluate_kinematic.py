"""`ego_pose evaluate-kinematic`: PoseReg on a split, placed on VIO and not, beside a trivial
reference.

- ``model``: the seed's PoseReg, images only: the root integrated from the first frame's true
  root position and heading;
- ``model_vio``: the same poses, each placed on its frame's VIO camera pose (the kinematic
  targets the node publishes and the policy follows; kinematic/infer.py, take_targets);
- ``reference``: knows no video: it is the mean training pose (joint angles, root height and
  tilt) carried along the VIO head trajectory, its root placed so that the mean pose's head
  camera sits where VIO says the camera is, facing the camera's heading. Whatever PoseReg on
  VIO does better than that, it learned from the flow.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from ego_pose_ros.dataset.reader import load_manifest, read_take, take_paths
from ego_pose_ros.dataset.takes import REPORT_ORDER
from ego_pose_ros.evaluation.metrics import aggregate, evaluate_motion
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.kinematic.flow import cached_flow
from ego_pose_ros.kinematic.infer import KinematicEstimator, MeanPoseReference, take_targets
from ego_pose_ros.kinematic.state import StateLayout, qpos_to_state

TABLE_KEYS = ("E_root", "E_joint", "E_vel", "A_accel", "E_mpjpe")
METHOD_LABELS = {"model": "PoseReg", "model_vio": "PoseReg on VIO", "reference": "mean pose"}


def evaluate_kinematic(data_dir: str | Path, checkpoint: str | Path | None = None,
                       split: str = "test", progress: bool = False,
                       split_key: str = "split") -> dict:

    data_dir = Path(data_dir)
    model = load_model()
    layout = JointLayout.from_model(model)
    estimator = KinematicEstimator.from_checkpoint(checkpoint, layout)
    reference = MeanPoseReference(model, layout, estimator)
    paths = take_paths(data_dir, None if split == "all" else split, split_key)
    if not paths:
        raise ValueError(f"{data_dir}: no takes in split {split!r} ({split_key})")
    subject_of = {t["path"]: t.get("subject", "?") for t in load_manifest(data_dir)["takes"]}
    rows = {"model": [], "model_vio": [], "reference": []}
    per_take = []
    shift = StateShift(layout, estimator.z_mean, estimator.z_std)
    for path in tqdm(paths, unit="take", disable=not progress):
        take = read_take(path, layout, images=False)
        shift.add(subject_of.get(path.name, "?"), take.qpos)
        flows = cached_flow(path, data_dir / "cache" / "flow")
        estimates = {
            name: take_targets(estimator, flows, take.qpos[0], take.vio_position,
                               take.vio_quat_wxyz, anchor)[0]
            for name, anchor in (("model", "none"), ("model_vio", "vio"))}
        estimates["reference"] = reference.estimate(take.vio_position, take.vio_quat_wxyz)
        entry = {"id": take.take_id, "action": take.action}
        for name, qpos in estimates.items():
            m = evaluate_motion(model, layout, qpos, take.qpos, 30.0)
            rows[name].append((take.action, {k: m[k] for k in TABLE_KEYS}))
            entry[name] = rows[name][-1][1]
        per_take.append(entry)
    return {**{name: aggregate(r) for name, r in rows.items()},
            "split": split, "split_key": split_key, "takes": per_take,
            "state_shift": shift.summary()}


class StateShift:
    """How far a split's true kinematic states lie from the checkpoint's training states, per
    subject: the mean squared z-score (against the training mean and std kept in the
    checkpoint) of the root tilt and of the joint angles, which is about 1 on the training
    takes, and the joint angles whose mean is furthest off. A regressor cannot be expected to
    recover an offset that large from motion it never saw."""

    def __init__(self, layout: JointLayout, z_mean: np.ndarray, z_std: np.ndarray):
        self.layout, self.sl = layout, StateLayout(layout.num_joints)
        self.z_mean, self.z_std = np.asarray(z_mean), np.asarray(z_std)
        self.scores: dict[str, list[np.ndarray]] = {}

    def add(self, subject: str, qpos: np.ndarray) -> None:
        z = (qpos_to_state(self.layout, qpos, 30.0) - self.z_mean) / self.z_std
        self.scores.setdefault(subject, []).append(z)

    def summary(self, top: int = 4) -> dict:
        out = {}
        for subject, zs in sorted(self.scores.items()):
            z = np.concatenate(zs)
            offset = z[:, self.sl.angles].mean(axis=0)
            worst = np.argsort(-np.abs(offset))[:top]
            out[subject] = {
                "frames": int(len(z)),
                "tilt_msz": float(np.mean(z[:, self.sl.tilt] ** 2)),
                "angles_msz": float(np.mean(z[:, self.sl.angles] ** 2)),
                "largest_offsets": {self.layout.joint_names[i]: float(offset[i])
                                    for i in worst}}
        return out


def format_table(result: dict) -> str:
    lines = [f"split {result['split']} ({result.get('split_key', 'split')}): "
             f"{result['model']['overall']['takes']} takes",
             f"{'action':8s} {'method':14s} " + " ".join(f"{k:>9s}" for k in TABLE_KEYS)]
    actions = [a for a in (*REPORT_ORDER, "overall") if a in result["model"]]
    for action in actions:
        for name, label in METHOD_LABELS.items():
            row = result[name][action]
            lines.append(f"{action:8s} {label:14s} " + " ".join(f"{row[k]:9.3f}"
                                                                for k in TABLE_KEYS))
    if result.get("state_shift"):
        lines.append("true states against the checkpoint's training states (mean squared "
                     "z-score; about 1 on its training takes), per subject:")
        for subject, row in result["state_shift"].items():
            offsets = ", ".join(f"{k} {v:+.2f}" for k, v in row["largest_offsets"].items())
            lines.append(f"  subject {subject}: {row['frames']} frames, root tilt "
                         f"{row['tilt_msz']:.2f}, joint angles {row['angles_msz']:.2f}; "
                         f"largest mean offsets (std) {offsets}")
    return "\n".join(lines)


def summary_json(result: dict) -> dict:
    """The --json shape: {"model": {action: metrics}, "model_vio": {...}, "reference": {...},
    "state_shift": {subject: {...}}}; each with "overall" among its actions."""
    out = {name: {action: {k: v for k, v in row.items() if k in TABLE_KEYS}
                  for action, row in result[name].items()} for name in METHOD_LABELS}
    return out | {"state_shift": result.get("state_shift", {})}
