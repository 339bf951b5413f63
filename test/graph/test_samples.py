"""The sample recordings shipped under bags/: what the dataset card promises."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ego_pose_ros.dataset import generate as G
from ego_pose_ros.dataset.reader import read_take
from ego_pose_ros.humanoid.model import cmu_dir

SAMPLES = Path(__file__).resolve().parents[2] / "bags" / "samples"
# the same command with the current generator (version 2: real turns); bags/samples, which the
# tests and `make run` replay, are still the version 1 takes (bags/README.md)
SAMPLES_V2 = SAMPLES.with_name("samples_v2")


def test_three_samples_sit_push_avoid_under_30_mb():
    manifest = json.loads((SAMPLES / "manifest.json").read_text())
    assert [t["action"] for t in manifest["takes"]] == ["sit", "push", "avoid"]
    size = sum(f.stat().st_size for f in SAMPLES.rglob("*") if f.is_file())
    assert size < 30e6


def test_samples_play_in_an_mcap_reader():
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    for take in sorted(SAMPLES.glob("take_*")):
        (mcap_file,) = take.glob("*.mcap")
        with mcap_file.open("rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            topics = {ch.topic for _, ch, _, _ in reader.iter_decoded_messages()}
        assert {"/camera/image_raw/compressed", "/camera/camera_info", "/vio/odometry",
                "/gt/joint_states", "/gt/root", "/gt/head", "/take/info"} <= topics, take


def test_the_documented_command_reproduces_the_first_sample(tmp_path, layout):
    config = G.GenerateConfig(bvh_dir=str(cmu_dir()), out=str(tmp_path / "s"), takes=1, seed=7,
                              actions=("sit", "push", "avoid"))
    G.generate(config, progress=False)
    shipped = read_take(SAMPLES_V2 / "take_0000", layout, images=False)
    fresh = read_take(tmp_path / "s" / "take_0000", layout, images=False)
    np.testing.assert_allclose(fresh.qpos, shipped.qpos, atol=1e-9)
    np.testing.assert_allclose(fresh.vio_position, shipped.vio_position, atol=1e-9)
