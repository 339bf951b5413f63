"""Object poses from the ArUco markers on them: OpenCV detection, PnP, then the world.

Each object carries one marker (scene.objects). Its corners, in the marker frame (x right
and y up as printed, z out of the face; scene.assemble.marker_frame), are
(-s/2, s/2), (s/2, s/2), (s/2, -s/2), (-s/2, -s/2) for a black square of side s, in the
order OpenCV's detector returns them. ``solvePnP`` (IPPE_SQUARE) gives the marker in the
camera's optical frame; the camera pose (from VIO) takes it to the world, and the marker's
known place on its object gives the object's pose.

At 160 x 120 a marker 2 m away spans about 10 pixels: one pixel of corner error is 10 % of
its depth. Objects stand upright on the floor, so a sighting keeps only the marker's heading:
the object's origin is placed from the marker through that heading alone, not through the
marker's whole estimated orientation, whose tilt error the marker-to-origin offset would carry
into the position. A fixed object keeps its nearest sighting (ObjectTracker): on the training
split of bench250 (305 fixed objects in 202 takes, placed from the VIO camera) the nearest
upright sighting is 3.5 cm from the truth on average, the mean of every sighting 7.1 cm, the
mean of every upright one 6.1 cm, a 1/range^4 weighted mean of them 5.0 cm and the mean of
those within 5 % of the nearest range 3.5 cm: the error is mostly a bias that grows with the
range, which averaging cannot remove.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros.geometry import object_yaw, yaw_quat
from ego_pose_ros.scene.assemble import marker_frame
from ego_pose_ros.scene.objects import ARUCO_DICTIONARY

FLOOR_Z = 0.0  # the ground plane every object stands on (scene/assemble.py)
MIN_MARKER_PX = 8.0  # smaller detections are too imprecise to use
MIN_DIAGONAL_PX = 1.4 * MIN_MARKER_PX  # corner 0 to corner 2 of a kept marker
# The detector drops a candidate whose contour has fewer points than
# minMarkerPerimeterRate x the image's larger side, before the costly steps (polygon fit,
# corner refinement, decoding the bits). A kept marker's perimeter is at least twice its
# diagonal, and its 8-connected contour has at least perimeter / sqrt(2), about 1.4 x the
# diagonal, points; this bound asks for one diagonal's worth, leaving room for the corner
# refinement. On the 46,450 images of the samples and bench250 the kept markers came out the
# same to the bit as with OpenCV's default rate (0.03), in 0.59 instead of 1.59 ms per image
# (docs/PERFORMANCE.md).
DEFAULT_PERIMETER_RATE = 0.03


@dataclass(frozen=True)
class MarkerModel:
    """Where a marker sits on its object."""

    object_name: str
    marker_id: int
    size: float  # side of the black square, m
    R_obj_marker: np.ndarray  # (3, 3) marker axes in the object frame
    p_obj_marker: np.ndarray  # (3,) marker centre in the object frame
    movable: bool = False

    @classmethod
    def from_description(cls, obj: dict) -> "MarkerModel":
        """From an object of a take's info (SceneObject.describe())."""
        return cls(obj["name"], int(obj["marker_id"]), float(obj["marker_size"]),
                   marker_frame(obj["marker_normal"]), np.asarray(obj["marker_centre"], float),
                   bool(obj.get("movable", False)))


def _detector() -> cv2.aruco.ArucoDetector:
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY), params)


@dataclass(frozen=True)
class Sighting:
    """One object seen in one image: its pose in the world, upright, and how far its marker was
    from the camera."""

    position: np.ndarray  # (3,) object origin, world
    quat_wxyz: np.ndarray  # (4,) a rotation about the world z axis
    range_m: float  # camera to marker centre


def upright(R_wo: np.ndarray) -> np.ndarray:
    """The rotation about the world z axis that keeps the heading of ``R_wo``'s x axis."""
    fwd = R_wo[:, 0]
    yaw = float(np.arctan2(fwd[1], fwd[0]))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class MarkerPoseEstimator:
    def __init__(self, models: list[MarkerModel]):
        self.models = {m.marker_id: m for m in models}
        self.detector = _detector()
        self._side = 0  # the image size the detector's perimeter bound is set for

    def _fit_to(self, side: int) -> None:
        params = self.detector.getDetectorParameters()
        params.minMarkerPerimeterRate = max(DEFAULT_PERIMETER_RATE, MIN_DIAGONAL_PX / side)
        self.detector.setDetectorParameters(params)
        self._side = side

    def detect(self, rgb: np.ndarray) -> dict[int, np.ndarray]:
        """Marker id -> (4, 2) corners, for the known markers that are large enough."""
        gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        side = max(gray.shape)
        if side != self._side:
            self._fit_to(side)
        corners, ids, _ = self.detector.detectMarkers(gray)
        out = {}
        if ids is None:
            return out
        for c, i in zip(corners, ids.ravel()):
            c = c.reshape(4, 2)
            if int(i) in self.models and np.linalg.norm(c[0] - c[2]) >= MIN_DIAGONAL_PX:
                out[int(i)] = c
        return out

    def sightings(self, rgb: np.ndarray, K: np.ndarray, cam_position: np.ndarray,
                  cam_quat_wxyz: np.ndarray) -> dict[str, Sighting]:
        """Object name -> its upright pose in the world and its marker's range, for every
        object whose marker the image shows. The camera pose is the optical frame in the
        world."""
        R_wc = Rotation.from_quat(np.asarray(cam_quat_wxyz)[[1, 2, 3, 0]]).as_matrix()
        out = {}
        for marker_id, corners in self.detect(rgb).items():
            m = self.models[marker_id]
            h = m.size / 2
            obj_pts = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], np.float32)
            ok, rvec, tvec = cv2.solvePnP(obj_pts, corners.astype(np.float32), K, None,
                                          flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if not ok:
                continue
            R_cm = Rotation.from_rotvec(rvec.ravel()).as_matrix()
            p_wm = np.asarray(cam_position, float) + R_wc @ tvec.ravel()
            R_wo = upright(R_wc @ R_cm @ m.R_obj_marker.T)
            p_wo = p_wm - R_wo @ m.p_obj_marker
            x, y, z, w = Rotation.from_matrix(R_wo).as_quat()
            out[m.object_name] = Sighting(p_wo, np.array([w, x, y, z]),
                                          float(np.linalg.norm(tvec)))
        return out


class ObjectTracker:
    """Each object's estimate from its sightings: a movable one's latest, a fixed one's nearest
    (the sighting whose marker was closest to the camera; module docstring). Objects stand on
    the floor (z = FLOOR_Z, the simulation's ground plane), upright: only their x, y and yaw are
    estimated. The marker's height is the least certain of its coordinates (a camera pitch
    error of 1 deg moves a marker 2 m away by 3.5 cm): placed at the marker's height, a chair
    sat 4-9 cm in the floor and the simulated pelvis stayed under the seated height in half
    of the test split's sit takes (docs/RESULTS.md)."""

    def __init__(self, models: list[MarkerModel]):
        self.movable = {m.object_name: m.movable for m in models}
        self._kept: dict[str, tuple[np.ndarray, float, float]] = {}  # xy, yaw, range

    @property
    def names(self) -> list[str]:
        """The objects seen so far."""
        return list(self._kept)

    def update(self, name: str, position: np.ndarray, quat_wxyz: np.ndarray,
               range_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Add a sighting (``range_m``: camera to marker) and return the object's estimate."""
        if not np.isfinite(range_m) or range_m <= 0:
            raise ValueError(f"{name}: expected a sighting's marker range in metres (> 0), "
                             f"found {range_m!r}")
        fwd = Rotation.from_quat(np.asarray(quat_wxyz)[[1, 2, 3, 0]]).apply([1.0, 0.0, 0.0])
        yaw = float(np.arctan2(fwd[1], fwd[0]))
        kept = self._kept.get(name)
        if kept is None or self.movable.get(name, False) or range_m < kept[2]:
            self._kept[name] = (np.asarray(position, float)[:2].copy(), yaw, float(range_m))
        return self.pose(name)

    def pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        xy, yaw, _ = self._kept[name]
        return np.r_[xy, FLOOR_Z], yaw_quat(yaw)


def marker_tracks(described: list[dict], images, K: np.ndarray, cam_position: np.ndarray,
                  cam_quat: np.ndarray) -> dict[str, np.ndarray]:
    """Per object: (T, 4) estimated position and yaw at every frame (NaN until first seen),
    as object_pose_node computes them from the images and the VIO camera poses."""
    models = [MarkerModel.from_description(d) for d in described]
    estimator, tracker = MarkerPoseEstimator(models), ObjectTracker(models)
    T = len(cam_position)
    out = {d["name"]: np.full((T, 4), np.nan) for d in described}
    current: dict[str, np.ndarray] = {}
    for t, image in enumerate(images):
        for name, seen in estimator.sightings(image, K, cam_position[t], cam_quat[t]).items():
            pos, quat = tracker.update(name, seen.position, seen.quat_wxyz, seen.range_m)
            current[name] = np.r_[pos, object_yaw(quat)]
        for name, v in current.items():
            out[name][t] = v
    return out
