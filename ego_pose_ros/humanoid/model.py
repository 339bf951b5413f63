"""Loading the shipped humanoid model and the CMU reference skeleton it was built from."""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

import mujoco

from ego_pose_ros.bvh import BvhSkeleton, read_bvh

REFERENCE_CLIP = "02_01.bvh"  # every shipped CMU clip has the same bone offsets


def cmu_dir() -> Path:
    """The folder of CMU walks shipped with the package (BVH files, README, catalog)."""
    return Path(str(resources.files("ego_pose_ros") / "data" / "cmu"))


def humanoid_xml_path() -> Path:
    return Path(str(resources.files("ego_pose_ros.humanoid") / "assets" / "humanoid.xml"))


@lru_cache(maxsize=1)
def reference_skeleton() -> BvhSkeleton:
    """The BVH rest skeleton the shipped humanoid was generated from."""
    return read_bvh(cmu_dir() / REFERENCE_CLIP).skeleton


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """The humanoid (or a scene that includes it) as a compiled MjModel."""
    path = humanoid_xml_path() if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no MJCF at {path}: expected the humanoid model file")
    return mujoco.MjModel.from_xml_path(str(path))
