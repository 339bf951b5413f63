"""The five imitation reward terms of the training stage (DESIGN.md section 1, stage 2).

Each term is 1 at a perfect match and falls towards 0; the reward is their weighted sum, and
the weights sum to 1, so the reward lies in [0, 1]. Against the ground truth (hat):

    r_p  = exp(-5.0 sum_j |q_hat_j (-) q_j|^2)   non-root body rotations relative to their
                                                  parents; (-) is the angle of the relative
                                                  rotation (rad)
    r_e  = exp(-4.5 sum_e |e - e_hat|^2)         feet, hands and head, relative to the root in
                                                  its heading frame (m)
    r_rv = exp(-|l - l_hat|^2 - 0.1 |w - w_hat|^2)  root linear velocity (world, m/s) and
                                                  angular velocity (root frame, rad/s)
    r_rq = exp(-40 |q_r (-) q_r_hat|^2)          root orientation (rad)
    r_rp = exp(-45 |p - p_hat|^2)                root position (m)

The weights are ours (the seed leaves them open): pose 0.3, end effectors 0.2, root velocity
0.1, root orientation 0.2, root position 0.2, following EgoPose's emphasis on the pose with a
larger share for the root, since the root is what PD tracking of a kinematic pose loses.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

TERMS = ("r_p", "r_e", "r_rv", "r_rq", "r_rp")


@dataclass(frozen=True)
class RewardWeights:
    r_p: float = 0.3
    r_e: float = 0.2
    r_rv: float = 0.1
    r_rq: float = 0.2
    r_rp: float = 0.2

    def __post_init__(self):
        values = np.array(list(asdict(self).values()))
        if np.any(values < 0) or not np.isclose(values.sum(), 1.0):
            raise ValueError(f"reward weights must be >= 0 and sum to 1, found {asdict(self)}")


def rotation_angle(a_xyzw: np.ndarray, b_xyzw: np.ndarray) -> np.ndarray:
    """Angle (rad) of the rotation between unit quaternions a and b (..., 4): the relative
    rotation a^-1 b has scalar part <a, b>, so the angle is 2 acos |<a, b>|."""
    dot = np.abs(np.sum(np.asarray(a_xyzw) * np.asarray(b_xyzw), axis=-1))
    return 2.0 * np.arccos(np.minimum(dot, 1.0))


def reward_terms(local_quat, local_quat_hat, ee, ee_hat, lin, lin_hat, ang, ang_hat,
                 root_quat_wxyz, root_quat_hat_wxyz, root_pos, root_pos_hat) -> dict[str, float]:
    pose = rotation_angle(local_quat, local_quat_hat)
    root = rotation_angle(np.asarray(root_quat_wxyz)[[1, 2, 3, 0]],
                          np.asarray(root_quat_hat_wxyz)[[1, 2, 3, 0]])
    return {
        "r_p": float(np.exp(-5.0 * np.sum(pose ** 2))),
        "r_e": float(np.exp(-4.5 * np.sum((np.asarray(ee) - ee_hat) ** 2))),
        "r_rv": float(np.exp(-np.sum((np.asarray(lin) - lin_hat) ** 2)
                             - 0.1 * np.sum((np.asarray(ang) - ang_hat) ** 2))),
        "r_rq": float(np.exp(-40.0 * float(root) ** 2)),
        "r_rp": float(np.exp(-45.0 * np.sum((np.asarray(root_pos) - root_pos_hat) ** 2))),
    }


def total(terms: dict[str, float], weights: RewardWeights) -> float:
    return float(sum(getattr(weights, k) * terms[k] for k in TERMS))
