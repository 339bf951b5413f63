"""Online adaptation with its worker process: rounds on the windows the node hands over, the
weights it takes in, a window the worker cannot use; and `ego_pose run --finetune online` on a
sample, beside the same replay without it."""

from __future__ import annotations

import json
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader

from ego_pose_ros.dynamics import online as on
from ego_pose_ros.dynamics.policy import DEFAULT_CHECKPOINT, load
from ego_pose_ros.evaluation import adaptation as ea
from ego_pose_ros.humanoid.placement import head_camera_pose
from ego_pose_ros.recording import deserialize, read_recording

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"
# a round small enough for a test: one PPO iteration of 128 samples
TINY_ROUND = """ppo:
  workers: 0
  threads: 1
  envs_per_worker: 2
  samples_per_iter: 128
  iterations: 1
  value_warmup_iters: 0
  env:
    horizon: 20
"""


@pytest.fixture(scope="module")
def tiny_round(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("adapt") / "round.yaml"
    path.write_text(TINY_ROUND)
    return path


def _wait(condition, timeout: float = 60.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.1)
    return False


def test_the_worker_adapts_on_windows_and_survives_a_bad_one(model, layout, tiny_round):
    phi_dim = load(DEFAULT_CHECKPOINT)["obs_layout"]["phi_dim"]
    scratch = mujoco.MjData(model)
    settings = on.AdaptSettings(window_s=3.0, every_s=1.0, min_frames=30,
                                config=str(tiny_round))
    adapt = on.OnlineAdaptation(DEFAULT_CHECKPOINT, [], settings, log=lambda *_: None)
    folder = adapt.folder
    try:
        q = model.qpos0[:layout.nq].copy()
        for t in range(60):  # standing, carried along x at 0.5 m/s
            q[layout.root_qpos] = 0.5 * t / 30.0
            head = head_camera_pose(layout, model, scratch, q)
            adapt.record(on.Frame(t, q.copy(), np.zeros(layout.num_joints),
                                  np.zeros(phi_dim), head, head, {}))
        assert len(adapt.frames) == 60 and adapt.frames.maxlen == 90
        assert _wait(lambda: adapt.latest is not None), adapt.status
        first = adapt.take(0)
        assert first is not None and first.round >= 1 and adapt.take(first.round) is None
        assert first.status["frames"] >= 30 and first.status["samples"] == 128
        before = load(DEFAULT_CHECKPOINT)["policy"]["mean.0.weight"].numpy().T
        # the round's weights moved unless the check against VIO sent them back
        assert first.status["accepted"] in (True, False)
        assert np.array_equal(first.mean.layers[0][0], before) != first.status["accepted"]
        # a window the worker cannot read: an error round, and the worker goes on
        rounds = adapt.loaded
        (folder / on.WINDOW).write_bytes(b"not a window")
        assert _wait(lambda: adapt.loaded > rounds), adapt.status
        assert adapt.errors and adapt.status["adapt_worker"] == "running"
    finally:
        tail = adapt.close()
    assert not folder.exists() and adapt.proc.returncode is not None
    assert "round 1:" in tail and "failed" in tail


def _confidence(path: Path) -> np.ndarray:
    out = []
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(topics=["/ego/pose/confidence"]):
            v = deserialize(message.data, "geometry_msgs/msg/Vector3Stamped").vector
            out.append((v.x, v.y, v.z))
    return np.array(out)


def test_run_with_online_adaptation_beside_the_same_replay_without(tmp_path, tiny_round):
    out = tmp_path / "online"
    # two passes (13 s): the first round, 2 s in, takes 4-5 s with the worker's start on a
    # loaded machine, and one pass of 6.7 s left it unfinished when the replay ended
    summary = ea.run_online(SAMPLE, out, rate=1.0, passes=2, render=False,
                            adapt_config=str(tiny_round), log=lambda *a, **k: None)
    a = summary["adaptation"]
    assert a["rounds"] >= 1 and a["errors"] == 0 and a["worker"] == "running", a
    # both replays are scored against the truth (a looped replay against its pass's:
    # test_online; bag_player's passes: test_bag_player)
    frames = len(read_recording(SAMPLE, images=False).image_stamps_ns)
    assert a["frames_in"] == 2 * frames and a["frames_out"] >= 0.9 * a["frames_in"], a
    for key in ("E_root_first_third", "E_root_last_third", "E_root_first_third_without",
                "E_root_last_third_without"):
        assert 0.0 < a[key] < 3.0, a
    written = json.loads((out / "metrics.json").read_text())
    assert written["adaptation"] == a and "overall" in written
    assert (out / ea.WITHOUT / "estimate.mcap").is_file()
    log = (out / "physics_policy_node.log").read_text()
    assert "adaptation round 1 in use" in log
    # the confidence of every frame but the first: lambda_t, its gap, the head
    conf = _confidence(out / "estimate.mcap")
    assert len(conf) >= 0.8 * a["frames_out"]
    assert np.all((conf[:, 0] >= 0) & (conf[:, 0] <= 1)) and np.all(conf[:, 1:] >= 0)
    assert np.median(conf[:, 0]) > 0.01
    np.testing.assert_allclose(conf[:, 0], np.exp(-17.0 * conf[:, 1]), rtol=1e-6)
