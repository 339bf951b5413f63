"""The five imitation reward terms of the training stage (DESIGN.md section 1, stage 2), and
the smoothness term a run may add.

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
# test-time fine-tuning's terms (dynamics/finetune.py: the reward against VIO, no ground truth)
FT_TERMS = ("r_hp", "r_hq", "r_hv", "r_p_kin", "r_a")
HEAD_TERMS = ("r_hp", "r_hq", "r_hv")

# The scales of every term, training's and fine-tuning's (dynamics/finetune.py), defined here
# only: exp(-K |error|^2).
K_POSE = 5.0  # r_p, and fine-tuning's r_p' against the kinematic pose (rad^-2)
K_END_EFFECTOR = 4.5  # r_e (m^-2)
K_ROOT_ANGULAR_VEL = 0.1  # r_rv's angular part ((rad/s)^-2; its linear part has scale 1)
K_ROOT_ORIENTATION = 40.0  # r_rq (rad^-2)
K_ROOT_POSITION = 45.0  # r_rp (m^-2)
K_HEAD_POSITION = 10.0  # fine-tuning's r_hp (m^-2)
K_HEAD_ORIENTATION = 10.0  # fine-tuning's r_hq (rad^-2)
K_HEAD_VELOCITY = 0.1  # fine-tuning's r_hv ((m/s)^-2)
K_ACTION = 1.0  # fine-tuning's r_a: the action taken near the pretrained policy's mean
# r_acc = exp(-K mean_j a_j^2), a_j the simulated hinge accelerations over the control step
# (rad/s^2): a smoothness term a run may add (EnvConfig.smooth_weight, off by default). K is
# read under the training's action noise, which dominates a_j: the margin run's policy, its
# mean action alone, has a median mean a^2 of 452 per frame on 12 training takes (the truth
# 149; a development script), and K = ln 2 / 450 scored the noisy training samples 0.03 on
# average, too low for a gradient (docs/PERFORMANCE.md); at 0.0003 they score about 0.45
K_JOINT_ACCEL = 0.0003

# lambda_t = exp(-k_lambda gap), gap = |h_lv_hat - h_lv|^2: the regressor's own head camera
# linear velocity (camera frame, its integrated pose) against VIO's, (m/s)^2
SEED_LAMBDA_SCALE = 0.1  # the seed's k_lambda, (s/m)^2
# measured: `ego_pose finetune-lambda --data datasets/bench250 --split train` gives a median
# gap of 0.041 (m/s)^2 over the 37,093 training frames (sit 0.022, push 0.036, walk 0.052,
# avoid 0.054); k = ln 2 / 0.041 = 17 puts lambda_t at 0.5 on the median frame, 0.92 on the
# 10th percentile and 0.05 on the 90th, where the seed's 0.1 gives 0.99 on average
MEASURED_LAMBDA_SCALE = 17.0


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
    dot = np.abs((np.asarray(a_xyzw) * np.asarray(b_xyzw)).sum(axis=-1))
    return 2.0 * np.arccos(np.minimum(dot, 1.0))


_XYZW = np.array([1, 2, 3, 0])


def _squared_norm(a, b, axes: int) -> np.ndarray:
    """|a - b|^2 over the last ``axes`` axes."""
    d = np.subtract(a, b)
    d = d * d
    return d.reshape(*d.shape[:d.ndim - axes], -1).sum(axis=-1)


def reward_term_arrays(local_quat, local_quat_hat, ee, ee_hat, lin, lin_hat, ang, ang_hat,
                       root_quat_wxyz, root_quat_hat_wxyz, root_pos, root_pos_hat,
                       root_position_scale: float = K_ROOT_POSITION,
                       root_orientation_scale: float = K_ROOT_ORIENTATION
                       ) -> dict[str, np.ndarray]:
    """The five terms of N samples at once, each (N,): ``local_quat`` (N, B-1, 4) x y z w,
    ``ee`` (N, E, 3), ``lin`` and ``ang`` (N, 3), ``root_quat_wxyz`` (N, 4), ``root_pos``
    (N, 3), and the same shapes for the ground truth. ``root_position_scale`` and
    ``root_orientation_scale`` are r_rp's and r_rq's K (EnvConfig's: a run may train with
    sharper ones)."""
    pose = rotation_angle(local_quat, local_quat_hat)
    root = rotation_angle(np.asarray(root_quat_wxyz)[..., _XYZW],
                          np.asarray(root_quat_hat_wxyz)[..., _XYZW])
    return {
        "r_p": np.exp(-K_POSE * (pose * pose).sum(axis=-1)),
        "r_e": np.exp(-K_END_EFFECTOR * _squared_norm(ee, ee_hat, 2)),
        "r_rv": np.exp(-_squared_norm(lin, lin_hat, 1)
                       - K_ROOT_ANGULAR_VEL * _squared_norm(ang, ang_hat, 1)),
        "r_rq": np.exp(-root_orientation_scale * root ** 2),
        "r_rp": np.exp(-root_position_scale * _squared_norm(root_pos, root_pos_hat, 1)),
    }


def reward_terms(local_quat, local_quat_hat, ee, ee_hat, lin, lin_hat, ang, ang_hat,
                 root_quat_wxyz, root_quat_hat_wxyz, root_pos, root_pos_hat) -> dict[str, float]:
    """The five terms of one sample (:func:`reward_term_arrays` of a batch of one)."""
    args = (local_quat, local_quat_hat, ee, ee_hat, lin, lin_hat, ang, ang_hat,
            root_quat_wxyz, root_quat_hat_wxyz, root_pos, root_pos_hat)
    terms = reward_term_arrays(*(np.asarray(a, float)[None] for a in args))
    return {k: float(v[0]) for k, v in terms.items()}


def smoothness_term(joint_accel: np.ndarray, scale: float = K_JOINT_ACCEL) -> np.ndarray:
    """(N,) r_acc = exp(-scale mean_j a_j^2) of (N, J) hinge accelerations (rad/s^2): 1 for a
    body whose joints move at constant velocity."""
    a = np.asarray(joint_accel, float)
    return np.exp(-scale * (a * a).mean(axis=-1))


def blend(reward, term, weight: float):
    """(1 - weight) reward + weight term: how a term beyond the weighted sum (the root force
    term, the smoothness term) enters the reward, keeping it in [0, 1]; floats or arrays."""
    return (1.0 - weight) * reward + weight * term


def total(terms: dict, weights: RewardWeights):
    """The weighted sum of the terms: of floats, or of arrays term by term."""
    return sum(getattr(weights, k) * terms[k] for k in TERMS)


def finetune_terms(head_pos, head_quat_wxyz, head_vel, local_quat, vio_pos, vio_quat_wxyz,
                   vio_vel, kin_local_quat, action=None, prior=None,
                   k_hp: float = K_HEAD_POSITION,
                   k_hq: float = K_HEAD_ORIENTATION) -> dict[str, float]:
    """Fine-tuning's terms of one control step (dynamics/finetune.py's docstring): the
    simulated head camera's position, orientation and velocity (camera frame) against VIO's,
    the body rotations against the kinematic pose's (``local_quat``: x y z w), and the
    action taken against the pretrained policy's mean (r_a is 1 where either is None).
    ``k_hp`` and ``k_hq``: r_hp's and r_hq's scales (FinetuneConfig's; the seed's 10 by
    default)."""
    r_a = 1.0 if action is None or prior is None else float(
        np.exp(-K_ACTION * np.sum((np.asarray(action) - np.asarray(prior)) ** 2)))
    return {
        "r_hp": float(np.exp(-k_hp * _squared_norm(vio_pos, head_pos, 1))),
        "r_hq": float(np.exp(-k_hq * float(rotation_angle(
            np.asarray(vio_quat_wxyz)[_XYZW], np.asarray(head_quat_wxyz)[_XYZW])) ** 2)),
        "r_hv": float(np.exp(-K_HEAD_VELOCITY * _squared_norm(vio_vel, head_vel, 1))),
        "r_p_kin": float(np.exp(-K_POSE * np.sum(rotation_angle(local_quat,
                                                                 kin_local_quat) ** 2))),
        "r_a": r_a,
    }


def camera_velocity(pos: np.ndarray, mat: np.ndarray, fps: float) -> np.ndarray:
    """Linear velocity (T, 3) of a camera track (positions (T, 3), rotation matrices
    (T, 3, 3), world <- camera) in the camera frame, by central differences (np.gradient);
    zero for a single frame."""
    pos = np.asarray(pos, float)
    v = np.gradient(pos, axis=0) * fps if len(pos) > 1 else np.zeros_like(pos)
    return np.einsum("tji,tj->ti", np.asarray(mat, float), v)


def velocity_gap(integrated_pos: np.ndarray, integrated_mat: np.ndarray,
                 vio_linear_velocity: np.ndarray, fps: float) -> np.ndarray:
    """(T,) lambda_t's gap |h_lv_hat - h_lv|^2: the head camera velocity (camera frame) of the
    regressor's integrated pose (its head camera track) against VIO's, (m/s)^2."""
    gap = np.asarray(vio_linear_velocity, float) - camera_velocity(integrated_pos,
                                                                  integrated_mat, fps)
    return np.sum(gap * gap, axis=1)


def confidence(gap, scale: float = MEASURED_LAMBDA_SCALE):
    """lambda_t = exp(-scale gap): 1 where the regressor's motion agrees with VIO's."""
    return np.exp(-scale * np.asarray(gap, float))


def finetune_total(terms: dict, weights: dict[str, float], lam: float | None) -> float:
    """The fine-tuning reward: the weighted head terms, plus r_p' weighted by lambda_t and
    r_a by 1 - lambda_t (``lam`` None: both by 1, the ablation without lambda_t)."""
    r = sum(weights[k] * terms[k] for k in HEAD_TERMS)
    r += weights["r_p_kin"] * terms["r_p_kin"] * (1.0 if lam is None else lam)
    r += weights["r_a"] * terms["r_a"] * (1.0 if lam is None else 1.0 - lam)
    return float(r)
