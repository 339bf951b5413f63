"""Scene objects: chair, box, obstacles, with randomised human-range sizes and an ArUco
marker each.

An object is a set of boxes in its own frame: origin on the floor (for the box: at its
bottom face's centre), x pointing to its front (the side a person uses), z up. Its world
pose is (position, yaw). Sizes are drawn uniformly within the ranges below (metres), which
are those of ordinary furniture.

Markers: OpenCV's DICT_4X4_50, one id per object (MARKER_IDS), printed with a one-cell
white border on the object's front.
``marker`` gives the marker's centre and its outward normal in the object frame and its
side length (the black square, without the border).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

ARUCO_DICTIONARY = cv2.aruco.DICT_4X4_50
MARKER_CELLS = 6  # 4x4 bits plus the black frame, in cells
MARKER_BORDER_CELLS = 1  # the white quiet zone around it, in cells
MARKER_MAX_M = 0.3  # side of the black square

CHAIR_SEAT_HEIGHT = (0.42, 0.50)
CHAIR_SEAT_WIDTH = (0.42, 0.50)
CHAIR_SEAT_DEPTH = (0.40, 0.48)
CHAIR_BACK_HEIGHT = (0.35, 0.50)  # above the seat
FLOOR_BOX_SIDE = (0.45, 0.65)
FLOOR_BOX_HEIGHT = (1.00, 1.20)  # a large carton, pushed at hand height
OBSTACLE_SIDE = (0.25, 0.45)
OBSTACLE_HEIGHT = (0.6, 1.3)


@dataclass(frozen=True)
class Part:
    """One box of an object: centre and half-sizes in the object frame."""

    centre: tuple[float, float, float]
    half: tuple[float, float, float]


@dataclass
class SceneObject:
    name: str
    kind: str  # chair | box | obstacle
    parts: list[Part]
    position: np.ndarray  # (3,) world position of the object frame
    yaw: float  # rad, rotation of the object frame about z
    marker_id: int
    marker_centre: tuple[float, float, float]  # object frame
    marker_normal: tuple[float, float, float]  # object frame, outward
    marker_size: float  # side of the black square (m)
    movable: bool = False
    mass: float = 0.0  # kg, movable objects only
    meta: dict = field(default_factory=dict)  # kind-specific sizes (seat height, ...)

    def quat_wxyz(self) -> np.ndarray:
        x, y, z, w = Rotation.from_euler("z", self.yaw).as_quat()
        return np.array([w, x, y, z])

    def to_world(self, local: np.ndarray) -> np.ndarray:
        return Rotation.from_euler("z", self.yaw).apply(np.asarray(local, float)) + self.position

    @classmethod
    def from_description(cls, d: dict) -> "SceneObject":
        """The inverse of describe() (a take's info lists its objects this way)."""
        known = {"name", "kind", "marker_id", "marker_size", "movable", "position", "yaw",
                 "parts", "marker_centre", "marker_normal"}
        try:
            return cls(d["name"], d["kind"],
                       [Part(tuple(p["centre"]), tuple(p["half"])) for p in d["parts"]],
                       np.asarray(d["position"], float), float(d["yaw"]), int(d["marker_id"]),
                       tuple(d["marker_centre"]), tuple(d["marker_normal"]),
                       float(d["marker_size"]), bool(d.get("movable", False)),
                       float(d.get("mass", 0.0) or 10.0) if d.get("movable") else 0.0,
                       {k: v for k, v in d.items() if k not in known})
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"object description {d.get('name', '?')!r} is incomplete: "
                             f"{exc}") from exc

    def describe(self) -> dict:
        """JSON-ready description (for the take info and the manifest)."""
        return {"name": self.name, "kind": self.kind, "marker_id": self.marker_id,
                "marker_size": self.marker_size, "movable": self.movable,
                "position": [round(float(v), 4) for v in self.position],
                "yaw": round(float(self.yaw), 4),
                "parts": [{"centre": list(p.centre), "half": list(p.half)} for p in self.parts],
                "marker_centre": list(self.marker_centre),
                "marker_normal": list(self.marker_normal), "mass": self.mass, **self.meta}


def _u(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(*lo_hi))


def _r(x: float) -> float:
    return round(float(x), 4)


def make_chair(rng, name="chair", marker_id=1) -> SceneObject:
    h, w, d = _u(rng, CHAIR_SEAT_HEIGHT), _u(rng, CHAIR_SEAT_WIDTH), _u(rng, CHAIR_SEAT_DEPTH)
    back = _u(rng, CHAIR_BACK_HEIGHT)
    t, leg = 0.04, 0.025
    parts = [Part((0.0, 0.0, h - t / 2), (d / 2, w / 2, t / 2))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(Part((sx * (d / 2 - leg), sy * (w / 2 - leg), (h - t) / 2),
                              (leg, leg, (h - t) / 2)))
    parts.append(Part((-d / 2 + t / 2, 0.0, h + back / 2), (t / 2, w / 2, back / 2)))
    size = _r(min(MARKER_MAX_M, 0.7 * w * MARKER_CELLS / (MARKER_CELLS + 2), 0.7 * back))
    marker_z = h + back * 0.55
    return SceneObject(name, "chair", [Part(tuple(map(_r, p.centre)), tuple(map(_r, p.half)))
                                       for p in parts], np.zeros(3), 0.0, marker_id,
                       (_r(-d / 2 + t + 0.001), 0.0, _r(marker_z)), (1.0, 0.0, 0.0), size,
                       meta={"seat_height": _r(h), "seat_width": _r(w), "seat_depth": _r(d),
                             "back_height": _r(back)})


def make_box(rng, name="box", marker_id=3) -> SceneObject:
    """A large carton standing on the floor, pushed at hand height."""
    d, w, h = _u(rng, FLOOR_BOX_SIDE), _u(rng, FLOOR_BOX_SIDE), _u(rng, FLOOR_BOX_HEIGHT)
    size = _r(min(MARKER_MAX_M, 0.7 * min(w, h)))
    mass = _r(rng.uniform(8.0, 20.0))
    return SceneObject(name, "box", [Part((0.0, 0.0, _r(h / 2)), (_r(d / 2), _r(w / 2),
                                                                   _r(h / 2)))],
                       np.zeros(3), 0.0, marker_id, (_r(d / 2 + 0.001), 0.0, _r(h * 0.6)),
                       (1.0, 0.0, 0.0), size, movable=True, mass=mass,
                       meta={"depth": _r(d), "width": _r(w), "height": _r(h)})


def make_obstacle(rng, index: int) -> SceneObject:
    s, h = _u(rng, OBSTACLE_SIDE), _u(rng, OBSTACLE_HEIGHT)
    size = _r(min(MARKER_MAX_M, 0.7 * s))
    return SceneObject(f"obstacle_{index}", "obstacle",
                       [Part((0.0, 0.0, _r(h / 2)), (_r(s / 2), _r(s / 2), _r(h / 2)))],
                       np.zeros(3), 0.0, 10 + index, (_r(s / 2 + 0.001), 0.0, _r(min(h - 0.15,
                                                                                     1.0))),
                       (1.0, 0.0, 0.0), size, meta={"side": _r(s), "height": _r(h)})


def marker_image(marker_id: int, cell_px: int = 16) -> np.ndarray:
    """The marker with its white border, as a square grey image (uint8)."""
    dictionary = cv2.aruco.getPredefinedDictionary(ARUCO_DICTIONARY)
    inner = cv2.aruco.generateImageMarker(dictionary, marker_id, MARKER_CELLS * cell_px)
    pad = MARKER_BORDER_CELLS * cell_px
    return cv2.copyMakeBorder(inner, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)
