"""The object catalog: the objects a live system may meet, for when no /take/info says.

A replayed recording describes its objects on /take/info (shapes, markers and, for the
ground truth, where they are). A live headset has no such topic, so object_pose_node and
physics_policy_node take the same descriptions from a file (``objects_file``, YAML or JSON):
a list of objects, each with

    name            the object's name (topics /ego/objects/<name>/pose)
    kind            chair | box | obstacle
    marker_id       its ArUco marker (DICT_4X4_50) and marker_size, the black square's side (m)
    marker_centre   the marker's centre in the object frame (m) and marker_normal, its
                    outward normal there
    parts           boxes in the object frame: centre and half sizes (m)
    movable, mass   a box that can be pushed, and its mass (kg)

Where the objects stand is not part of it: the marker estimator finds that. ``ego_pose
object-catalog`` writes one from recordings' /take/info (config/objects.yaml: the shipped
samples' objects), without their poses.
"""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from ego_pose_ros import recording as rec
from ego_pose_ros.atomic import write_text_atomic
from ego_pose_ros.scene.markers import MarkerModel
from ego_pose_ros.scene.objects import SceneObject

KINDS = ("chair", "box", "obstacle")
POSE_KEYS = ("position", "yaw")
MAX_OBJECTS = 32  # objects tracked and simulated at once (each has its topics)


class CatalogError(ValueError):
    pass


def check_objects(objects, source: str) -> list[dict]:
    """The descriptions of ``objects`` (a list of dicts), each checked as the nodes will use
    it (scene object and marker model), with no pose; a CatalogError names the first bad one."""
    if not isinstance(objects, list):
        raise CatalogError(f"{source}: expected a list of objects, found "
                           f"{type(objects).__name__}")
    if len(objects) > MAX_OBJECTS:
        raise CatalogError(f"{source}: expected at most {MAX_OBJECTS} objects, found "
                           f"{len(objects)}")
    out, names = [], set()
    for i, d in enumerate(objects):
        if not isinstance(d, dict):
            raise CatalogError(f"{source}: object {i} is a {type(d).__name__}, expected a "
                               f"mapping")
        if d.get("kind") not in KINDS:
            raise CatalogError(f"{source}: object {d.get('name', i)!r} has kind "
                               f"{d.get('kind')!r}, expected one of {KINDS}")
        if d.get("name") in names:
            raise CatalogError(f"{source}: two objects are named {d['name']!r}")
        d = {k: v for k, v in d.items() if k not in POSE_KEYS}
        try:
            SceneObject.from_description({**d, "position": [0.0, 0.0, 0.0], "yaw": 0.0})
            model = MarkerModel.from_description(d)
        except (KeyError, TypeError, ValueError) as exc:
            raise CatalogError(f"{source}: object {d.get('name', i)!r}: {exc}") from exc
        if model.size <= 0 or not d["parts"]:
            raise CatalogError(f"{source}: object {d['name']!r} needs a marker_size > 0 and "
                               f"at least one part")
        names.add(d["name"])
        out.append(d)
    return out


def take_info_objects(text: str, source: str = "/take/info") -> list[dict]:
    """The checked object descriptions of a /take/info message (a JSON object whose
    ``objects`` list describes them; none listed: no objects), without their poses."""
    try:
        info = json.loads(text)
    except (json.JSONDecodeError, TypeError) as exc:
        raise CatalogError(f"{source}: expected JSON, found {str(text)[:40]!r}"
                           f"{'...' if len(str(text)) > 40 else ''} ({exc})") from exc
    if not isinstance(info, dict):
        raise CatalogError(f"{source}: expected a JSON object, found {type(info).__name__}")
    return check_objects(info.get("objects", []), source)


def load_catalog(path: str | Path) -> list[dict]:
    """The objects of a catalog file (YAML; JSON is YAML too)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise CatalogError(f"{path}: cannot read the object catalog: {exc}") from exc
    except yaml.YAMLError as exc:
        raise CatalogError(f"{path}: not YAML: {exc}") from exc
    if isinstance(data, dict) and "objects" in data:
        data = data["objects"]
    return check_objects(data, str(path))


def catalog_from_recordings(bags: list[str | Path]) -> list[dict]:
    """Every object the recordings' /take/info describe, once by name, without its pose."""
    out: dict[str, dict] = {}
    for bag in bags:
        for d in rec.read_recording(bag, images=False).info.get("objects", []):
            out.setdefault(d["name"], {k: v for k, v in d.items() if k not in POSE_KEYS})
    return check_objects(list(out.values()), "the recordings")


def write_catalog(path: str | Path, objects: list[dict], header: str = "") -> None:
    text = yaml.safe_dump({"objects": check_objects(objects, str(path))}, sort_keys=False)
    write_text_atomic(Path(path), (header + "\n" if header else "") + text)
