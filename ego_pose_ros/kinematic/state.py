"""The kinematic state z that the regressor predicts, and integrating it into a world pose.

Per frame t (DESIGN.md section 1, as in the seed):

  z_t = [ root height (1),
          root orientation relative to its heading (quaternion w x y z, 4),
          joint angles (J),
          root linear velocity in the heading frame (3),
          root angular velocity in the heading frame (3),
          joint velocities (J) ]

Velocities are forward differences (frame t to t+1; the last frame repeats the one before),
so that integrating them from frame 0 reproduces the trajectory exactly:
  heading_{t+1} = heading_t + w_z,t dt,   xy_{t+1} = xy_t + Rz(heading_t) v_xy,t dt,
while height, tilt and joint angles are read from z_t itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros.geometry import heading
from ego_pose_ros.humanoid.layout import JointLayout


@dataclass(frozen=True)
class StateLayout:
    """Slices of z for a humanoid with ``num_joints`` hinges."""

    num_joints: int

    @property
    def height(self) -> slice:
        return slice(0, 1)

    @property
    def tilt(self) -> slice:
        return slice(1, 5)

    @property
    def angles(self) -> slice:
        return slice(5, 5 + self.num_joints)

    @property
    def linvel(self) -> slice:
        return slice(5 + self.num_joints, 8 + self.num_joints)

    @property
    def angvel(self) -> slice:
        return slice(8 + self.num_joints, 11 + self.num_joints)

    @property
    def joint_vel(self) -> slice:
        return slice(11 + self.num_joints, 11 + 2 * self.num_joints)

    @property
    def dim(self) -> int:
        return 11 + 2 * self.num_joints


def _rz(yaw: np.ndarray) -> Rotation:
    return Rotation.from_euler("z", np.asarray(yaw, float)[:, None])


def _forward_diff(x: np.ndarray, dt: float) -> np.ndarray:
    if len(x) < 2:
        return np.zeros_like(x)
    d = np.diff(x, axis=0) / dt
    return np.concatenate([d, d[-1:]], axis=0)


def qpos_to_state(layout: JointLayout, qpos: np.ndarray, fps: float) -> np.ndarray:
    """(T, nq) qpos -> (T, D) kinematic states."""
    qpos = layout.check_qpos(qpos)
    sl = StateLayout(layout.num_joints)
    dt = 1.0 / fps
    pos, quat = layout.root_pos(qpos), layout.root_quat(qpos)
    yaw = np.unwrap(heading(quat))
    R = Rotation.from_quat(quat[:, [1, 2, 3, 0]])
    tilt = (_rz(-yaw) * R).as_quat()[:, [3, 0, 1, 2]]
    tilt[tilt[:, 0] < 0] *= -1
    z = np.zeros((len(qpos), sl.dim))
    z[:, sl.height] = pos[:, 2:3]
    z[:, sl.tilt] = tilt
    z[:, sl.angles] = layout.joint_angles(qpos)
    z[:, sl.linvel] = _rz(-yaw).apply(_forward_diff(pos, dt))
    # angular velocity of the root, heading frame: from R_t to R_t+1
    if len(qpos) > 1:
        rel = (R[1:] * R[:-1].inv()).as_rotvec() / dt  # world frame
        rel = np.concatenate([rel, rel[-1:]])
    else:
        rel = np.zeros((1, 3))
    z[:, sl.angvel] = _rz(-yaw).apply(rel)
    z[:, sl.angvel.start + 2] = _forward_diff(yaw, dt)  # exact yaw rate for integration
    z[:, sl.joint_vel] = _forward_diff(layout.joint_angles(qpos), dt)
    return z


def integrate_state(layout: JointLayout, z: np.ndarray, fps: float, start_xy: np.ndarray,
                    start_yaw: float) -> np.ndarray:
    """(T, D) states -> (T, nq) world qpos, from a start position and heading."""
    sl = StateLayout(layout.num_joints)
    if z.ndim != 2 or z.shape[1] != sl.dim:
        raise ValueError(f"expected states of shape (T, {sl.dim}), found {z.shape}")
    dt = 1.0 / fps
    T = len(z)
    yaw = np.empty(T)
    xy = np.empty((T, 2))
    yaw[0], xy[0] = start_yaw, np.asarray(start_xy, float)
    for t in range(T - 1):
        c, s = np.cos(yaw[t]), np.sin(yaw[t])
        v = z[t, sl.linvel]
        xy[t + 1] = xy[t] + dt * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])
        yaw[t + 1] = yaw[t] + dt * z[t, sl.angvel.start + 2]
    tilt = z[:, sl.tilt]
    tilt = tilt / np.linalg.norm(tilt, axis=1, keepdims=True)
    quat = (_rz(yaw) * Rotation.from_quat(tilt[:, [1, 2, 3, 0]])).as_quat()[:, [3, 0, 1, 2]]
    for t in range(1, T):
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    return layout.compose_qpos(np.c_[xy, z[:, sl.height]], quat, z[:, sl.angles])
