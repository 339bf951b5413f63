"""A clip's posture conventions: how far forward its pelvis is pitched and how far its head is
turned from its pelvis, on average.

Both are fixed per subject more than per motion (the capture's marker placement and skeleton
fit), and a head-mounted camera sees neither directly: a pelvis pitched forward with the spine
bent back by as much puts the head camera where it would be anyway. A regressor trained on a
few subjects predicts their mean; on another subject the difference shows in the root's
orientation, which E_root weighs by the root's distance from the origin (README, "The synthetic
egocentric benchmark"). ``ego_pose inspect-motion`` reports both for each clip and each subject.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ego_pose_ros.geometry import heading
from ego_pose_ros.humanoid.kinematics import forward_kinematics

ROOT_BODY = "pelvis"
HEAD_BODY = "head"


def posture(model: mujoco.MjModel, qpos: np.ndarray) -> dict[str, float]:
    """Means over the frames of ``qpos`` (T, nq): ``pelvis_pitch_deg``, the pelvis's forward
    axis below the horizontal (positive: leaning forward); ``head_pelvis_yaw_deg``, the head's
    heading less the pelvis's (positive: the head turned to the left, counter-clockwise seen
    from above)."""
    qpos = np.atleast_2d(np.asarray(qpos, float))
    if len(qpos) == 0:
        raise ValueError("posture needs at least one frame, found none")
    poses = forward_kinematics(model, qpos)
    root = poses.body_quat[:, model.body(ROOT_BODY).id]
    head = poses.body_quat[:, model.body(HEAD_BODY).id]
    w, x, y, z = root.T
    # the pelvis's x axis below the horizontal: minus its world z component, 2 (xz - wy)
    pitch = np.degrees(np.arcsin(np.clip(-2 * (x * z - w * y), -1.0, 1.0)))
    yaw = np.degrees(np.angle(np.exp(1j * (heading(head) - heading(root)))))
    return {"pelvis_pitch_deg": float(pitch.mean()), "head_pelvis_yaw_deg": float(yaw.mean())}


def by_subject(reports: list[dict]) -> dict[str, dict[str, float]]:
    """Subject -> the mean of its clips' ``posture`` (inspect-motion reports) and their count."""
    groups: dict[str, list[dict]] = {}
    for r in reports:
        groups.setdefault(r["subject"] or "?", []).append(r["posture"])
    return {s: {"clips": len(ps),
                **{k: float(np.mean([p[k] for p in ps])) for k in ps[0]}}
            for s, ps in sorted(groups.items())}
