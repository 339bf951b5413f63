"""Shared fixtures: the humanoid model and the shipped CMU clips (retargeted once per run)."""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from ego_pose_ros.humanoid.layout import JointLayout  # noqa: E402
from ego_pose_ros.humanoid.model import cmu_dir, load_model  # noqa: E402
from ego_pose_ros.dynamics.config import EnvConfig  # noqa: E402
from ego_pose_ros.dynamics.ppo import PPOConfig  # noqa: E402
from ego_pose_ros.dynamics.train import train_policy  # noqa: E402
from ego_pose_ros.kinematic.train import TrainConfig, train  # noqa: E402

CLIPS = sorted(cmu_dir().glob("*.bvh"))
GRAPH_TESTS = Path(__file__).resolve().parent / "graph"


def pytest_collection_modifyitems(config, items):
    """Every test under test/graph/ carries the ``graph`` marker (pytest.ini)."""
    for item in items:
        if GRAPH_TESTS in Path(str(item.fspath)).resolve().parents:
            item.add_marker(pytest.mark.graph)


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


# A PoseReg run of 150 steps: what the kinematic tests train and read back.
TINY_KINEMATIC = TrainConfig(window=30, batch=8, max_steps=150, eval_every=50,
                             checkpoint_every=75, lr=3e-3, max_minutes=5.0)


@pytest.fixture(scope="session")
def tiny_checkpoint(small_dataset, tmp_path_factory):
    """PoseReg trained briefly on the small data set: (data folder, checkpoint, summary)."""
    data, _ = small_dataset
    out = tmp_path_factory.mktemp("k") / "tiny.pt"
    summary = train(data, out, TINY_KINEMATIC, progress=False)
    return data, out, summary


def _tiny_policy(sample_refs, out: Path, iterations: int, warmup: int) -> Path:
    cfg = PPOConfig(workers=0, samples_per_iter=256, iterations=iterations, epochs=1,
                    minibatch=128, value_warmup_iters=warmup, env=EnvConfig(horizon=10),
                    hidden=(32, 32))
    train_policy(sample_refs, out, cfg, log=lambda *_: None)
    return out


@pytest.fixture(scope="session")
def tiny_policy(sample_refs, tmp_path_factory):
    """An ours policy of two tiny PPO iterations (the first the value function's only)."""
    return _tiny_policy(sample_refs, tmp_path_factory.mktemp("policy") / "tiny.pt", 2, 1)


@pytest.fixture(scope="session")
def pretrained(sample_refs, tmp_path_factory):
    """An ours policy of one tiny PPO iteration: what the fine-tuning tests start from."""
    return _tiny_policy(sample_refs, tmp_path_factory.mktemp("ft") / "base.pt", 1, 0)
