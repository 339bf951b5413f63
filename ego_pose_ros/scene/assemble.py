"""A take's scene: the humanoid, a textured room and the take's objects, as one MjModel.

The room is ROOM_HALF_M on each side of the origin with textured walls (a random-dot
checker, so that optical flow has something to track) and a textured floor. Objects are
bodies made of boxes that collide with the humanoid (body geoms have contype 1, conaffinity
0; object geoms have both 1); a movable object (the box) has a free joint. Each marker is a
thin textured plane, 1 mm proud of its face, that does not collide.

The humanoid's qpos comes first in the scene's qpos (its root joint is named ``root``), the
movable objects' free joints after it; ``ObjectLayout`` says where.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from ego_pose_ros.humanoid.model import humanoid_xml_path
from ego_pose_ros.scene.objects import MARKER_BORDER_CELLS, MARKER_CELLS, SceneObject, marker_image

ROOM_HALF_M = 7.0
WALL_HEIGHT_M = 3.0
OBJECT_RGBA = {"chair": "0.55 0.35 0.2 1", "box": "0.75 0.6 0.4 1", "obstacle": "0.3 0.45 0.6 1"}


def marker_frame(normal) -> np.ndarray:
    """Columns: the marker's x (right, as printed), y (up, as printed) and outward normal, in
    the object frame. Front markers (normal +x) read upright; top markers (normal +z) read
    with their top edge towards the object's back (-x)."""
    n = np.asarray(normal, float)
    up = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([-1.0, 0.0, 0.0])
    right = np.cross(up, n)
    return np.column_stack([right, up, n])


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _quat(R: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def build_scene_xml(objects: list[SceneObject]) -> tuple[str, dict[str, bytes]]:
    """The scene MJCF and the texture files it names (for MjModel.from_xml_string)."""
    root = ET.fromstring(humanoid_xml_path().read_text())
    root.set("model", "ego_pose_scene")
    asset = root.find("asset")
    world = root.find("worldbody")
    # Floor and walls: checkers with random dots, so that flow has texture everywhere.
    for tex in asset.findall("texture"):
        if tex.get("name") == "grid":
            tex.set("mark", "random")
            tex.set("random", "0.03")
            tex.set("markrgb", "0.9 0.9 0.85")
    ET.SubElement(asset, "texture", name="wall", type="2d", builtin="checker",
                  rgb1="0.62 0.58 0.5", rgb2="0.45 0.5 0.55", width="512", height="512",
                  mark="random", random="0.04", markrgb="0.1 0.1 0.1")
    ET.SubElement(asset, "material", name="wall", texture="wall", texrepeat="6 2",
                  reflectance="0")
    h = WALL_HEIGHT_M / 2
    ET.SubElement(asset, "texture", name="ceiling", type="2d", builtin="checker",
                  rgb1="0.85 0.85 0.8", rgb2="0.7 0.72 0.75", width="256", height="256",
                  mark="random", random="0.02", markrgb="0.3 0.3 0.3")
    ET.SubElement(asset, "material", name="ceiling", texture="ceiling", texrepeat="10 10",
                  reflectance="0")
    ET.SubElement(world, "geom", name="ceiling", type="box", material="ceiling",
                  pos=_fmt((0, 0, WALL_HEIGHT_M + 0.05)), size=_fmt((ROOM_HALF_M,
                                                                    ROOM_HALF_M, 0.05)),
                  contype="0", conaffinity="0")
    for name, pos, size in [
        ("wall_n", (0, ROOM_HALF_M, h), (ROOM_HALF_M, 0.05, h)),
        ("wall_s", (0, -ROOM_HALF_M, h), (ROOM_HALF_M, 0.05, h)),
        ("wall_e", (ROOM_HALF_M, 0, h), (0.05, ROOM_HALF_M, h)),
        ("wall_w", (-ROOM_HALF_M, 0, h), (0.05, ROOM_HALF_M, h)),
    ]:
        ET.SubElement(world, "geom", name=name, type="box", pos=_fmt(pos), size=_fmt(size),
                      material="wall", contype="1", conaffinity="1")

    files: dict[str, bytes] = {}
    for obj in objects:
        texture = f"marker_{obj.marker_id}"
        png = cv2.imencode(".png", marker_image(obj.marker_id))[1].tobytes()
        files[f"{texture}.png"] = png
        ET.SubElement(asset, "texture", name=texture, type="2d", file=f"{texture}.png")
        ET.SubElement(asset, "material", name=texture, texture=texture, texrepeat="1 1",
                      reflectance="0", rgba="1 1 1 1")
        body = ET.SubElement(world, "body", name=obj.name, pos=_fmt(obj.position),
                             quat=_fmt(obj.quat_wxyz()))
        if obj.movable:
            ET.SubElement(body, "freejoint", name=f"{obj.name}_free")
        for k, part in enumerate(obj.parts):
            attrs = dict(name=f"{obj.name}_part{k}", type="box", pos=_fmt(part.centre),
                         size=_fmt(part.half), rgba=OBJECT_RGBA[obj.kind], contype="1",
                         conaffinity="1")
            if obj.movable:
                attrs["mass"] = _fmt(obj.mass)
            ET.SubElement(body, "geom", **attrs)
        half = obj.marker_size / 2 * (MARKER_CELLS + 2 * MARKER_BORDER_CELLS) / MARKER_CELLS
        ET.SubElement(body, "geom", name=f"{obj.name}_marker", type="box",
                      pos=_fmt(obj.marker_centre), quat=_fmt(_quat(marker_frame(
                          obj.marker_normal))), size=_fmt([half, half, 0.0005]),
                      material=texture, contype="0", conaffinity="0", mass="0")
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode"), files


@dataclass(frozen=True)
class ObjectLayout:
    """Where each object lives in a scene model."""

    names: tuple[str, ...]
    body_ids: np.ndarray
    free_qpos: dict[str, int]  # movable object -> qpos address of its free joint
    geom_ids: np.ndarray  # every collision geom of every object
    humanoid_geom_ids: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel, objects: list[SceneObject]) -> "ObjectLayout":
        names = tuple(o.name for o in objects)
        body_ids = np.array([model.body(n).id for n in names], dtype=int)
        free = {o.name: int(model.jnt_qposadr[model.joint(f"{o.name}_free").id])
                for o in objects if o.movable}
        obj_bodies = set(body_ids.tolist())
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in obj_bodies
                 and model.geom_contype[g]]
        pelvis = model.body("pelvis").id
        humanoid = [g for g in range(model.ngeom)
                    if _is_descendant(model, int(model.geom_bodyid[g]), pelvis)]
        return cls(names, body_ids, free, np.array(geoms, dtype=int), np.array(humanoid,
                                                                              dtype=int))


def _is_descendant(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return False


def build_scene(objects: list[SceneObject]) -> tuple[mujoco.MjModel, ObjectLayout]:
    xml, files = build_scene_xml(objects)
    model = mujoco.MjModel.from_xml_string(xml, files)
    return model, ObjectLayout.from_model(model, objects)


def deepest_penetration(model: mujoco.MjModel, data: mujoco.MjData,
                        layout: ObjectLayout) -> tuple[float, str]:
    """After mj_forward: the deepest body-object interpenetration (m, >= 0) and the pair."""
    humanoid, objects = set(layout.humanoid_geom_ids.tolist()), set(layout.geom_ids.tolist())
    worst, pair = 0.0, ""
    for c in data.contact[:data.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in humanoid and g2 in objects) or (g2 in humanoid and g1 in objects):
            if -c.dist > worst:
                worst = float(-c.dist)
                pair = f"{model.geom(g1).name}/{model.geom(g2).name}"
    return worst, pair
