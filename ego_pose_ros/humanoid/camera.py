"""Pinhole intrinsics of the head-mounted camera (OpenCV / ROS CameraInfo conventions).

Defaults (humanoid.spec): 160 x 120 pixels, 80 deg vertical field of view, square pixels,
principal point at the image centre, no distortion. MuJoCo renders exactly this camera: its
``fovy`` is the full vertical angle, and with pixel centres at integer coordinates (OpenCV)
the optical axis meets the image at ((W - 1) / 2, (H - 1) / 2). Frame: ROS optical
(x right, y down, z forward), the ``head_camera`` site of the model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ego_pose_ros.humanoid import spec


@dataclass(frozen=True)
class CameraIntrinsics:
    width: int
    height: int
    fovy_deg: float

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, found {self.width}x{self.height}")
        if not 0.0 < self.fovy_deg < 180.0:
            raise ValueError(f"fovy must be in (0, 180) degrees, found {self.fovy_deg}")

    @classmethod
    def head_camera_default(cls) -> "CameraIntrinsics":
        return cls(*spec.HEAD_CAMERA_SIZE, spec.HEAD_CAMERA_FOVY_DEG)

    @property
    def focal_px(self) -> float:
        return (self.height / 2.0) / np.tan(np.radians(self.fovy_deg) / 2.0)

    def matrix(self) -> np.ndarray:
        """The 3x3 K matrix (fx = fy, principal point at the centre)."""
        f = self.focal_px
        return np.array([[f, 0.0, (self.width - 1) / 2.0],
                         [0.0, f, (self.height - 1) / 2.0],
                         [0.0, 0.0, 1.0]])

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """(N, 2) pixel coordinates of (N, 3) points in the optical frame (z > 0)."""
        p = np.asarray(points_cam, float)
        uvw = p @ self.matrix().T
        return uvw[:, :2] / uvw[:, 2:3]
