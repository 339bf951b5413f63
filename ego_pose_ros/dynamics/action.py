"""What each policy variant's action means: its size, the PD targets it gives, and (ours_rfc)
the residual force and torque on the root. The one place that defines the variants
(:class:`Variant`, ``_VARIANTS``).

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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ego_pose_ros.geometry import heading

if TYPE_CHECKING:  # only for annotations: the command line reads VARIANTS without MuJoCo
    from ego_pose_ros.humanoid.layout import JointLayout

RFC_FORCE_N = 100.0
RFC_TORQUE_NM = 50.0
RFC_WEIGHT = 0.05
WRENCH_DIM = 6


@dataclass(frozen=True)
class Variant:
    """A policy variant: what its action means and what its state holds. A new variant is one
    more entry in ``_VARIANTS``; the environment, the runner, fine-tuning, the observation
    layout and the command line read it from there."""

    name: str
    residual: bool
    """The action is a residual on the kinematic pose (else the PD target itself, about
    ``action_ref``); the state then holds the kinematic target, the objects and (with
    ``vio_head``) the VIO camera (dynamics/observation.py)."""
    wrench: bool = False
    """WRENCH_DIM more action values: a force and a torque on the pelvis (r_rfc rewards them
    small)."""

    @property
    def reward_terms(self) -> tuple[str, ...]:
        """Reward terms beyond the five imitation terms (dynamics/reward.py)."""
        return ("r_rfc",) if self.wrench else ()

    def action_dim(self, num_joints: int) -> int:
        return num_joints + (WRENCH_DIM if self.wrench else 0)


_VARIANTS = {v.name: v for v in (Variant("ours", residual=True),
                                  Variant("egopose", residual=False),
                                  Variant("ours_rfc", residual=True, wrench=True))}
VARIANTS = tuple(_VARIANTS)
RESIDUAL_VARIANTS = tuple(n for n, v in _VARIANTS.items() if v.residual)  # object-aware


def get(variant: str) -> Variant:
    if variant not in _VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, found {variant!r}")
    return _VARIANTS[variant]


def check_variant(variant: str) -> str:
    return get(variant).name


def action_dim(variant: str, num_joints: int) -> int:
    return get(variant).action_dim(num_joints)


def target_angles(variant: str, layout: JointLayout, action: np.ndarray,
                  kin_qpos: np.ndarray, action_ref=()) -> np.ndarray:
    """The PD target of every hinge (..., J) for actions (..., action_dim) and kinematic
    poses (..., nq): the kinematic pose plus the residual (ours, ours_rfc), or the action
    about ``action_ref`` (egopose: its a_ref, the mean training pose; empty: about zero),
    within the joint ranges."""
    joints = np.asarray(action, float)[..., :layout.num_joints]
    if get(variant).residual:
        base = kin_qpos[..., layout.joint_qpos]
    else:
        base = np.asarray(action_ref, float) if len(action_ref) else 0.0
    return np.clip(base + joints, layout.joint_range[:, 0], layout.joint_range[:, 1])


def wrench_share(variant: str, layout: JointLayout, action: np.ndarray) -> np.ndarray | None:
    """(..., 6) the root force and torque of ours_rfc's action, clipped to [-1, 1] and not yet
    scaled (heading frame); None for the other variants."""
    if not get(variant).wrench:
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
