"""What retargeting measures of its result (motion/retarget.py): the floor the feet stand on
(its tilt, how uneven it is), the root walking backwards, and joint angles beyond the
humanoid's human limits."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import minimum_filter1d
from scipy.spatial.transform import Rotation

from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.motion.motion import Defect

STANCE_WINDOW_S = 1.0  # a walking foot lands at least once a second
PENETRATION_REPORT_M = 0.01
FLOOR_FIT_MIN_EXTENT_M = 1.0  # fit the floor only over a walk of at least this length
BACKTRACK_SPEED_M_S = 0.2
BACKTRACK_MAX_FRACTION = 0.05
TURNING_WALK_DEG = 45.0  # a walk whose heading turns more than this has no one direction


def _stance_height(sole_z: np.ndarray, fps: float) -> np.ndarray:
    """Per frame, the lowest sole point within STANCE_WINDOW_S around it: the floor height
    under a walking person (one foot is always down within a second)."""
    window = max(1, int(round(STANCE_WINDOW_S * fps)))
    return minimum_filter1d(sole_z, size=window, mode="nearest")


def floor_tilt(root_pos: np.ndarray, sole_z: np.ndarray, fps: float,
                report_slope: float) -> tuple[Rotation, Defect | None]:
    """Fit a plane to the stance height against the root's horizontal position. A capture
    whose vertical axis was off makes a straight walk climb or descend steadily; the
    rotation returned levels it (identity where the slope is under ``report_slope``)."""
    xy = root_pos[:, :2] - root_pos[:, :2].mean(axis=0)
    # Only the slope along the walk is observable from a straight walk: fit that one.
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    direction = vt[0]
    along = xy @ direction
    if np.ptp(along) < FLOOR_FIT_MIN_EXTENT_M:
        return Rotation.identity(), None
    stance = _stance_height(sole_z, fps)
    slope, _ = np.polyfit(along, stance, 1)
    if abs(slope) < report_slope:
        return Rotation.identity(), None
    # Rotate about the horizontal axis across the walk by the angle that levels the slope.
    angle = float(np.arctan(slope))
    axis = np.array([-direction[1], direction[0], 0.0])
    tilt = Rotation.from_rotvec(axis * angle)
    if tilt.apply(np.append(direction, slope))[2] > abs(slope) * 1e-6:
        tilt = tilt.inv()
    slope = abs(slope)
    defect = Defect("tilted_floor", (),
                    f"the feet's contact height climbs {slope * 100:.1f} cm per metre walked, "
                    f"a {np.degrees(abs(angle)):.2f} deg tilt along the walk (the capture's "
                    "vertical axis was off, or the floor slopes)",
                    "levelled: the clip is rotated so that the floor it walks on is horizontal")
    return tilt, defect


def floor_defects(sole_z: np.ndarray, fps: float, source_frames: np.ndarray,
                   uneven_m: float) -> list[Defect]:
    out = []
    if len(sole_z) >= STANCE_WINDOW_S * fps:
        stance = _stance_height(sole_z, fps)
        spread = float(stance.max() - stance.min())
        if spread > uneven_m:
            out.append(Defect(
                "uneven_floor", (),
                f"the lowest foot's contact height changes by {spread * 100:.1f} cm over the "
                f"take (limit {uneven_m * 100:.0f} cm): the capture floor was not flat",
                "kept; the root height is set from the lowest contacts, so on a flat floor "
                "some steps float or penetrate"))
    deep = sole_z < -PENETRATION_REPORT_M
    if deep.any():
        where = np.flatnonzero(deep)
        out.append(Defect(
            "floor_penetration", (int(source_frames[where[0]]), int(source_frames[where[-1]])),
            f"{where.size} of {len(sole_z)} frames put a sole more than "
            f"{PENETRATION_REPORT_M * 100:.0f} cm below the floor (deepest "
            f"{-sole_z.min() * 100:.1f} cm)", "kept"))
    return out


def backtracking(root_xy: np.ndarray, fps: float, source_frames: np.ndarray,
                  root_quat: np.ndarray | None = None) -> list[Defect]:
    """A walk's pelvis never moves backwards; a clip where it does often is not a clean walk
    (07_12 surges forward and slides back every step). "Backwards" is against the net
    direction of travel, or, for a walk whose pelvis heading (from ``root_quat``, w x y z)
    turns by more than TURNING_WALK_DEG, against where the pelvis faces: a walk that turns
    round has no single direction of travel."""
    net = root_xy[-1] - root_xy[0]
    if len(root_xy) < 3:
        return []
    yaw = None
    if root_quat is not None:
        fwd = Rotation.from_quat(root_quat[:, [1, 2, 3, 0]]).apply([1.0, 0.0, 0.0])
        yaw = np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))
    if yaw is not None and np.degrees(np.ptp(yaw)) > TURNING_WALK_DEG:
        velocity = np.gradient(root_xy, 1.0 / fps, axis=0)
        speed = velocity[:, 0] * np.cos(yaw) + velocity[:, 1] * np.sin(yaw)
    elif np.linalg.norm(net) < 0.1:
        return []
    else:
        speed = np.gradient(root_xy @ (net / np.linalg.norm(net)), 1.0 / fps)
    back = speed < -BACKTRACK_SPEED_M_S
    if back.mean() <= BACKTRACK_MAX_FRACTION:
        return []
    where = np.flatnonzero(back)
    return [Defect("root_backtracking",
                   (int(source_frames[where[0]]), int(source_frames[where[-1]])),
                   f"the root moves backwards (faster than {BACKTRACK_SPEED_M_S} m/s against "
                   f"the direction of travel) in {where.size} of {len(speed)} frames",
                   "kept, but this is not a clean walk")]


def limit_excess(layout: JointLayout, angles: np.ndarray) -> dict[str, float]:
    lo, hi = layout.joint_range[:, 0], layout.joint_range[:, 1]
    excess = np.maximum(lo - angles, angles - hi).max(axis=0)
    return {name: float(np.degrees(e)) for name, e in zip(layout.joint_names, excess) if e > 0}
