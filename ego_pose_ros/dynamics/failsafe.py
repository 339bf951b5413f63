"""The fail-safe: when the simulated body has left what the sensors say, put it back.

A physical fall (head under 0.6 m or pelvis under 0.3 m, dynamics/tracking.py) comes far too
late: the simulated root spent long stretches 15-19 deg tilted before one. So the simulated
humanoid is also reset when

- its root tilt (the up axis of the pelvis, heading ignored) is more than ``max_tilt_deg``
  from the tilt of the VIO-placed kinematic pose of the frame, or
- its head camera is more than ``max_head_m`` from where VIO puts the camera.

Both compare the simulation with inputs the estimator really has (the regressor's tilt and
VIO), never with the ground truth, so training episodes end by the same rule as a test take
resets (:class:`FailSafe` is in the environment's config and in every checkpoint). The reset
state is the VIO-placed kinematic pose moving with the kinematic velocities
(:meth:`PolicyRunner.reset_state`). A reset is counted apart from a physical fall: reset counts
only compare under one fail-safe definition.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ego_pose_ros.geometry import up_axes

def tilt_error_deg(quat_wxyz: np.ndarray, target_quat_wxyz: np.ndarray) -> np.ndarray:
    """(...,) angle in degrees between the up axes of two root orientations (a tilt error that
    no heading difference changes)."""
    a, b = up_axes(quat_wxyz), up_axes(target_quat_wxyz)
    cos = (a * b).sum(axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


@dataclass(frozen=True)
class FailSafe:
    """``max_tilt_deg`` and ``max_head_m``: the thresholds (0 turns a test off). Chosen by the
    sweep of ``ego_pose sweep-failsafe`` on the training split (its output in the policy
    cards)."""

    max_tilt_deg: float = 20.0
    max_head_m: float = 0.5

    def triggered(self, root_quat: np.ndarray, target_root_quat: np.ndarray,
                  head_position: np.ndarray | None = None,
                  camera_position: np.ndarray | None = None) -> np.ndarray:
        """(...,) bool: where the simulated state ((..., 4) root quaternions, (..., 3) head
        camera positions) is out of bounds against the targets (the kinematic root and the
        VIO camera; without a camera position, tilt alone)."""
        out = np.zeros(np.shape(root_quat)[:-1], bool)
        if self.max_tilt_deg > 0:
            out |= tilt_error_deg(root_quat, target_root_quat) > self.max_tilt_deg
        if self.max_head_m > 0 and head_position is not None and camera_position is not None:
            d = np.asarray(head_position, float) - np.asarray(camera_position, float)
            out |= np.sqrt((d * d).sum(axis=-1)) > self.max_head_m
        return out

    def to_dict(self) -> dict:
        return {"max_tilt_deg": self.max_tilt_deg, "max_head_m": self.max_head_m}


OFF = FailSafe(0.0, 0.0)
