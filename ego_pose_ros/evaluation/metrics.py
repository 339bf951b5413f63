"""Pose metrics (DESIGN.md section 2), over whole takes and per action.

Conventions: an estimate (no hat) is compared with the ground truth (hat); T frames at
``fps``; joint angles are the humanoid's non-root hinge angles in radians (each ball joint is
three hinges, so these are its Euler angles in the body's hinge order). The functions take
plain arrays; :func:`evaluate_motion` computes them all from two qpos sequences.

- E_root  = 1/T sum_t || I - M_t M_hat_t^-1 ||_F, M the 4x4 root transform.
- E_joint = 1/T sum_t || p_t - p_hat_t ||_2 over the joint-angle vector (rad).
- E_vel   = mean over the T-1 forward differences of || v_t - v_hat_t ||_2 (rad/s).
- A_accel = mean over all elements of |a| for the estimate's second differences (rad/s^2):
  the mean over elements, as the EgoPose code that produced the seed's baselines takes it,
  not the L1 norm the seed's text writes.
- E_mpjpe = mean over t and the 15 MPJPE joints of || J_t - J_hat_t ||_2, world frame, mm.
- foot skating: mean horizontal motion (mm/frame) of a sole point (heel or toe) over the
  frame pairs where it is in contact (below CONTACT_HEIGHT_M in both frames).
- ground penetration: mean over frames of how far the lowest sole point is below the floor
  (mm; 0 for a frame above it).
- floating: mean, over the frames whose lowest sole point is within CONTACT_HEIGHT_M of the
  floor, of how far it is above it (mm; 0 for a frame in it): a body that hovers over the
  floor instead of standing on it. With penetration it reads a contact model both ways (a
  floor margin trades one for the other).
- where E_root lies (:func:`root_errors`): root_cm, the mean distance of the root from the
  truth's (cm); tilt_deg, the mean angle between their up axes; yaw_deg, the mean absolute
  heading difference. E_root's translation column is t - R R_hat^T t_hat, so an orientation
  error of theta (rad) adds about theta * |t_hat| to it: a root 5 m from the world origin
  turns one degree of tilt or yaw into about 0.09, as much as 9 cm of position error.
"""

from __future__ import annotations

from collections import defaultdict

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros.humanoid.kinematics import forward_kinematics
from ego_pose_ros.humanoid.layout import JointLayout

CONTACT_HEIGHT_M = 0.02
METRIC_KEYS = ("E_root", "E_joint", "E_vel", "A_accel", "E_mpjpe", "foot_skate_mm",
               "penetration_mm", "float_mm", "root_cm", "tilt_deg", "yaw_deg")


def _same_length(name: str, a: np.ndarray, b: np.ndarray) -> None:
    if a.shape != b.shape:
        raise ValueError(f"{name}: estimate and ground truth differ in shape: "
                         f"{a.shape} vs {b.shape}")
    if a.shape[0] == 0:
        raise ValueError(f"{name}: expected at least one frame, found none")


def root_transforms(root_pos: np.ndarray, root_quat_wxyz: np.ndarray) -> np.ndarray:
    """(T, 4, 4) homogeneous root transforms from positions and MuJoCo (w x y z) quaternions."""
    root_pos = np.asarray(root_pos, float)
    q = np.asarray(root_quat_wxyz, float)
    M = np.tile(np.eye(4), (len(root_pos), 1, 1))
    M[:, :3, :3] = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    M[:, :3, 3] = root_pos
    return M


def e_root(M: np.ndarray, M_hat: np.ndarray) -> float:
    _same_length("E_root", M, M_hat)
    diff = np.eye(4) - M @ np.linalg.inv(M_hat)
    return float(np.linalg.norm(diff, ord="fro", axis=(1, 2)).mean())


def root_errors(M: np.ndarray, M_hat: np.ndarray) -> dict[str, float]:
    """E_root's parts in units a reader can picture (both (T, 4, 4)): the mean root position
    error (cm), tilt error (deg, between the up axes) and absolute heading error (deg, of the
    forward axes projected on the floor)."""
    _same_length("root_errors", M, M_hat)
    R, R_hat = M[:, :3, :3], M_hat[:, :3, :3]
    up = np.clip(np.einsum("ti,ti->t", R[:, :, 2], R_hat[:, :, 2]), -1.0, 1.0)
    heading = np.arctan2(R[:, 1, 0], R[:, 0, 0]) - np.arctan2(R_hat[:, 1, 0], R_hat[:, 0, 0])
    return {"root_cm": float(np.linalg.norm(M[:, :3, 3] - M_hat[:, :3, 3], axis=1).mean() * 100),
            "tilt_deg": float(np.degrees(np.arccos(up)).mean()),
            "yaw_deg": float(np.degrees(np.abs(np.angle(np.exp(1j * heading)))).mean())}


def e_joint(p: np.ndarray, p_hat: np.ndarray) -> float:
    _same_length("E_joint", p, p_hat)
    return float(np.linalg.norm(p - p_hat, axis=1).mean())


def e_vel(p: np.ndarray, p_hat: np.ndarray, dt: float) -> float:
    _same_length("E_vel", p, p_hat)
    if len(p) < 2:
        return 0.0
    v, v_hat = np.diff(p, axis=0) / dt, np.diff(p_hat, axis=0) / dt
    return float(np.linalg.norm(v - v_hat, axis=1).mean())


def a_accel(p: np.ndarray, dt: float) -> float:
    if len(p) < 3:
        return 0.0
    return float(np.abs(np.diff(p, n=2, axis=0) / dt**2).mean())


def e_mpjpe_mm(J: np.ndarray, J_hat: np.ndarray) -> float:
    _same_length("E_mpjpe", J, J_hat)
    return float(np.linalg.norm(J - J_hat, axis=-1).mean() * 1000.0)


def foot_skate_mm(feet: np.ndarray, contact_height: float = CONTACT_HEIGHT_M) -> float:
    """feet: (T, P, 3) sole points (or feet): horizontal position, and height in z."""
    if len(feet) < 2:
        return 0.0
    low = feet[..., 2] < contact_height
    contact = low[1:] & low[:-1]  # (T-1, F)
    if not contact.any():
        return 0.0
    slide = np.linalg.norm(np.diff(feet[..., :2], axis=0), axis=-1)
    return float(slide[contact].mean() * 1000.0)


def penetration_mm(points: np.ndarray) -> float:
    """points: (T, P, 3) points that should stay above the floor z = 0."""
    depth = np.maximum(0.0, -points[..., 2].min(axis=1))
    return float(depth.mean() * 1000.0)


def float_mm(points: np.ndarray, contact_height: float = CONTACT_HEIGHT_M) -> float:
    """points: (T, P, 3) sole points: the mean height (mm) of the lowest one above the floor
    over the frames where it is below ``contact_height`` (in contact or about to be), 0 for a
    frame below the floor; 0 when no frame is."""
    low = points[..., 2].min(axis=1)
    near = low < contact_height
    if not near.any():
        return 0.0
    return float(np.maximum(0.0, low[near]).mean() * 1000.0)


def foot_points(layout: JointLayout, site_pos: np.ndarray) -> np.ndarray:
    """(T, P, 3) world positions of the sole points (heel and toe of each foot): each point
    counts as in contact, and can skate, on its own."""
    return site_pos[:, layout.foot_site_ids]


def evaluate_motion(model: mujoco.MjModel, layout: JointLayout, qpos: np.ndarray,
                    qpos_hat: np.ndarray, fps: float) -> dict[str, float]:
    """Every metric of an estimated qpos sequence against the ground truth (both (T, nq))."""
    qpos, qpos_hat = layout.check_qpos(qpos), layout.check_qpos(qpos_hat)
    _same_length("qpos", qpos, qpos_hat)
    dt = 1.0 / fps
    est, gt = forward_kinematics(model, qpos), forward_kinematics(model, qpos_hat)
    feet = foot_points(layout, est.site_pos)
    p, p_hat = layout.joint_angles(qpos), layout.joint_angles(qpos_hat)
    M = root_transforms(layout.root_pos(qpos), layout.root_quat(qpos))
    M_hat = root_transforms(layout.root_pos(qpos_hat), layout.root_quat(qpos_hat))
    return {
        "E_root": e_root(M, M_hat),
        "E_joint": e_joint(p, p_hat),
        "E_vel": e_vel(p, p_hat, dt),
        "A_accel": a_accel(p, dt),
        "E_mpjpe": e_mpjpe_mm(est.body_pos[:, layout.mpjpe_ids], gt.body_pos[:, layout.mpjpe_ids]),
        "foot_skate_mm": foot_skate_mm(feet),
        "penetration_mm": penetration_mm(feet),
        "float_mm": float_mm(feet),
        **root_errors(M, M_hat),
    }


def aggregate(per_take: list[tuple[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    """Mean over takes per action, and ``overall`` as the mean over all takes.

    per_take: (action, metrics) pairs; every metrics dict must have the same keys.
    """
    if not per_take:
        raise ValueError("aggregate: expected at least one take, found none")
    keys = list(per_take[0][1])
    groups: dict[str, list[dict[str, float]]] = defaultdict(list)
    for action, metrics in per_take:
        if list(metrics) != keys:
            raise ValueError(f"aggregate: take of action {action!r} has keys {list(metrics)}, "
                             f"expected {keys}")
        groups[action].append(metrics)
        groups["overall"].append(metrics)
    return {action: {k: float(np.mean([m[k] for m in takes])) for k in keys} | {
        "takes": len(takes)} for action, takes in groups.items()}
