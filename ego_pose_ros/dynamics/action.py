"""What each policy variant's action means: its size, the PD targets it gives, and (ours_rfc)
the residual force and torque on the root. The one place that defines the variants' actions.

- ours: a residual on every hinge of the kinematic pose, q_d = q_bar + a (the seed's action).
- egopose: the PD target itself, about the mean training pose (EgoPose's a_ref).
- ours_rfc: ours plus implicit residual force control (Yuan and Kitani, NeurIPS 2020): six
  more numbers, a force and a torque on the pelvis in its heading frame (x forward, y left,
  z up), each component clipped to [-1, 1] and scaled by RFC_FORCE_N and RFC_TORQUE_NM. They
  are the help the body gets that no muscle gives; the reward term r_rfc
  (exp(-|a_f|^2 - |a_tau|^2) over the clipped, unscaled components, weight RFC_WEIGHT) keeps
  them small, and every table reports their mean magnitude.

The state of ours_rfc is that of ours (dynamics/observation.py).
"""

from __future__ import annotations

import numpy as np

from ego_pose_ros.geometry import heading
from ego_pose_ros.humanoid.layout import JointLayout

VARIANTS = ("ours", "egopose", "ours_rfc")
RESIDUAL_VARIANTS = ("ours", "ours_rfc")  # a residual on the kinematic pose; object-aware
RFC_FORCE_N = 100.0
RFC_TORQUE_NM = 50.0
RFC_WEIGHT = 0.05
WRENCH_DIM = 6


def check_variant(variant: str) -> str:
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, found {variant!r}")
    return variant


def action_dim(variant: str, num_joints: int) -> int:
    return num_joints + (WRENCH_DIM if check_variant(variant) == "ours_rfc" else 0)


def target_angles(variant: str, layout: JointLayout, action: np.ndarray,
                  kin_qpos: np.ndarray, action_ref=()) -> np.ndarray:
    """The PD target of every hinge (..., J) for actions (..., action_dim) and kinematic
    poses (..., nq): the kinematic pose plus the residual (ours, ours_rfc), or the action
    about ``action_ref`` (egopose: its a_ref, the mean training pose; empty: about zero),
    within the joint ranges."""
    joints = np.asarray(action, float)[..., :layout.num_joints]
    if variant in RESIDUAL_VARIANTS:
        base = kin_qpos[..., layout.joint_qpos]
    else:
        base = np.asarray(action_ref, float) if len(action_ref) else 0.0
    return np.clip(base + joints, layout.joint_range[:, 0], layout.joint_range[:, 1])


def wrench_share(variant: str, layout: JointLayout, action: np.ndarray) -> np.ndarray | None:
    """(..., 6) the root force and torque of ours_rfc's action, clipped to [-1, 1] and not yet
    scaled (heading frame); None for the other variants."""
    if variant != "ours_rfc":
        return None
    return np.clip(np.asarray(action, float)[..., layout.num_joints:], -1.0, 1.0)


def root_wrench(share: np.ndarray, root_quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 6) world force (N) and torque (N m) on the root from the clipped shares
    (..., 6) in the root's heading frame (root quaternions (..., 4) w x y z)."""
    yaw = heading(root_quat_wxyz)
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.empty(np.shape(share))
    for i, scale in ((0, RFC_FORCE_N), (3, RFC_TORQUE_NM)):
        a, b = share[..., i] * scale, share[..., i + 1] * scale
        out[..., i] = c * a - s * b
        out[..., i + 1] = s * a + c * b
        out[..., i + 2] = share[..., i + 2] * scale
    return out


def rfc_term(share: np.ndarray) -> np.ndarray:
    """(...,) r_rfc = exp(-|share|^2): 1 with no external help."""
    return np.exp(-(np.asarray(share, float) ** 2).sum(axis=-1))
