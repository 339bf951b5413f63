"""A VIO (visual-inertial odometry) model: the true head-camera trajectory, drifting and noisy.

Visual-inertial odometry sees gravity, so its roll and pitch do not drift; its position and
yaw do, as random walks. On top comes white jitter. With the defaults, after one minute the
position has drifted by about 3 cm (1 sigma per axis) and the yaw by about 0.5 deg; each
frame carries 2 mm and 0.2 deg of jitter (1 sigma per axis):

  p_vio(t) = p(t) + d(t) + e_p(t)        d: random walk, sigma DRIFT_POS * sqrt(t)
  R_vio(t) = Rz(y(t)) R(t) R(e_r(t))     y: random walk, sigma DRIFT_YAW * sqrt(t)

Velocities are what an odometry message carries: the drifted (not jittered) trajectory's
finite differences, with the linear and angular velocity expressed in the camera frame
(nav_msgs/Odometry's twist is in its child frame). ``VioNoise(enabled=False)`` returns the
truth.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class VioNoise:
    enabled: bool = True
    drift_pos_m_per_sqrt_s: float = 0.004
    """Position random walk (per axis): 0.004 m/sqrt(s) is 3.1 cm after a minute."""
    drift_yaw_deg_per_sqrt_s: float = 0.06
    """Yaw random walk: 0.06 deg/sqrt(s) is 0.46 deg after a minute."""
    jitter_pos_m: float = 0.002
    """White position noise per frame and axis."""
    jitter_rot_deg: float = 0.2
    """White rotation noise per frame and axis."""

    def describe(self) -> dict:
        return asdict(self)


@dataclass
class VioTrack:
    position: np.ndarray  # (T, 3) world
    quat_wxyz: np.ndarray  # (T, 4) world from camera
    linear_velocity: np.ndarray  # (T, 3) camera frame
    angular_velocity: np.ndarray  # (T, 3) camera frame


def _quat_wxyz(r: Rotation) -> np.ndarray:
    q = r.as_quat()[:, [3, 0, 1, 2]]
    for t in range(1, len(q)):
        if np.dot(q[t], q[t - 1]) < 0:
            q[t] = -q[t]
    return q


def simulate_vio(position: np.ndarray, rotation: np.ndarray, fps: float, noise: VioNoise,
                 rng: np.random.Generator) -> VioTrack:
    """position (T, 3) and rotation matrices (T, 3, 3) of the true camera -> VIO output."""
    position = np.asarray(position, float)
    T = len(position)
    if rotation.shape != (T, 3, 3):
        raise ValueError(f"expected rotations of shape ({T}, 3, 3), found {rotation.shape}")
    dt = 1.0 / fps
    R = Rotation.from_matrix(rotation)
    if noise.enabled:
        drift = np.cumsum(rng.normal(0.0, noise.drift_pos_m_per_sqrt_s * np.sqrt(dt), (T, 3)),
                          axis=0)
        yaw = np.cumsum(rng.normal(0.0, np.radians(noise.drift_yaw_deg_per_sqrt_s) * np.sqrt(dt),
                                   T))
        drifted_p = position + drift
        drifted_R = Rotation.from_euler("z", yaw[:, None]) * R
        out_p = drifted_p + rng.normal(0.0, noise.jitter_pos_m, (T, 3))
        out_R = drifted_R * Rotation.from_rotvec(
            rng.normal(0.0, np.radians(noise.jitter_rot_deg), (T, 3)))
    else:
        drifted_p, drifted_R, out_p, out_R = position, R, position, R
    vel_world = np.gradient(drifted_p, dt, axis=0) if T > 1 else np.zeros((T, 3))
    lin = drifted_R.inv().apply(vel_world)
    ang = np.zeros((T, 3))
    if T > 1:
        for t in range(T):
            a, b = max(t - 1, 0), min(t + 1, T - 1)
            ang[t] = (drifted_R[a].inv() * drifted_R[b]).as_rotvec() / ((b - a) * dt)
    return VioTrack(out_p, _quat_wxyz(out_R), lin, ang)
