"""Shared fixtures: the humanoid model and the shipped CMU clips (retargeted once per run)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from ego_pose_ros.humanoid.layout import JointLayout  # noqa: E402
from ego_pose_ros.humanoid.model import cmu_dir, load_model  # noqa: E402

CLIPS = sorted(cmu_dir().glob("*.bvh"))


@pytest.fixture(scope="session")
def model():
    return load_model()


@pytest.fixture(scope="session")
def layout(model):
    return JointLayout.from_model(model)


@pytest.fixture(scope="session")
def retargeted(model):
    """Every shipped clip retargeted with the default config, by file stem."""
    from ego_pose_ros.motion.retarget import load_motion

    return {p.stem: load_motion(p, model) for p in CLIPS}


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """Four generated takes (sit, push, avoid, walk), seed 11: (folder, manifest)."""
    from ego_pose_ros.dataset import generate as G

    out = tmp_path_factory.mktemp("ds") / "data"
    config = G.GenerateConfig(bvh_dir=str(cmu_dir()), out=str(out), takes=4, seed=11)
    return out, G.generate(config, progress=False)


@pytest.fixture(scope="session")
def sample_data(tmp_path_factory):
    """A copy of the shipped sample takes (sit, push, avoid), so that caches stay out of the
    repository."""
    import shutil
    from pathlib import Path

    out = tmp_path_factory.mktemp("samples") / "samples"
    shutil.copytree(Path(__file__).resolve().parents[1] / "bags" / "samples", out)
    return out


@pytest.fixture(scope="session")
def sample_refs(sample_data):
    """The policy environment's references of the sample takes (paths, sit/push/avoid)."""
    from ego_pose_ros.dynamics.reference import reference_paths

    return reference_paths(sample_data, None)
