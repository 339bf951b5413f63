"""Quaternion facts used across the package, batched over leading axes (w x y z order, the
order of MuJoCo and of geometry_msgs' fields read in that order).

- :func:`heading`: yaw of a body's x axis projected on the floor (the root's heading, used by
  the placement on VIO, the root-relative features and the residual root wrench);
- :func:`up_axes`: a body's z axis in the world (its tilt, heading ignored);
- :func:`object_yaw` and :func:`yaw_quat`: the pose of an object that only turns about the
  vertical, as the scene and the marker tracker keep it.
"""

from __future__ import annotations

import numpy as np


def heading(quat_wxyz) -> np.ndarray:
    """(...,) yaw (rad) of the rotated x axis: atan2(r10, r00) of the rotation matrix."""
    q = np.asarray(quat_wxyz, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def camera_heading(quat_wxyz) -> np.ndarray:
    """(...,) yaw (rad) of a camera's optical axis (its z axis) projected on the floor."""
    z = up_axes(quat_wxyz)
    return np.arctan2(z[..., 1], z[..., 0])


def up_axes(quat_wxyz) -> np.ndarray:
    """(..., 3) the rotated z axis in the world (the third column of the rotation matrix)."""
    q = np.asarray(quat_wxyz, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=-1)


def object_yaw(quat_wxyz) -> np.ndarray:
    """(...,) the angle of rotations about the vertical (an object's yaw from its quaternion)."""
    q = np.asarray(quat_wxyz, float)
    return 2 * np.arctan2(q[..., 3], q[..., 0])


def yaw_quat(yaw) -> np.ndarray:
    """(..., 4) the rotation by ``yaw`` about the vertical."""
    yaw = np.asarray(yaw, float)
    out = np.zeros(yaw.shape + (4,))
    out[..., 0], out[..., 3] = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return out


def quat_mul(a, b) -> np.ndarray:
    """(..., 4) the Hamilton product a * b (w x y z)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def compose(position, quat_wxyz, local_position, local_quat_wxyz):
    """The pose (position, quaternion) of a frame given in another frame's coordinates
    (``local_*``), that frame being at (``position``, ``quat_wxyz``) in the world."""
    q = np.asarray(quat_wxyz, float)
    t = np.concatenate([np.zeros(np.shape(local_position)[:-1] + (1,)),
                        np.asarray(local_position, float)], axis=-1)
    conj = q * np.array([1.0, -1.0, -1.0, -1.0])
    rotated = quat_mul(quat_mul(q, t), conj)[..., 1:]
    return np.asarray(position, float) + rotated, quat_mul(q, local_quat_wxyz)
