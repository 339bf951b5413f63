"""Online adaptation without processes: the window the node hands over and the target the
worker makes of it, the per-frame confidence, frames meeting their integrated head poses,
the weight swap, the looped replay's scoring."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from ego_pose_ros import graph as G
from ego_pose_ros.dynamics import adaptation as ad
from ego_pose_ros.dynamics import online as on
from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.policy import DEFAULT_CHECKPOINT, PolicyRunner, load, networks
from ego_pose_ros.evaluation import adaptation as ea
from ego_pose_ros.evaluation.run import truth_index
from ego_pose_ros.humanoid.placement import head_camera_pose
from ego_pose_ros.recording import loop_period_ns

FPS = 30.0


def _walk(model, layout, frames: int, speed: float = 1.0):
    """The standing pose moving along x at ``speed`` m/s, and its head camera track."""
    scratch = mujoco.MjData(model)
    q0 = model.qpos0[:layout.nq].copy()
    poses, heads = [], []
    for t in range(frames):
        q = q0.copy()
        q[layout.root_qpos] += speed * t / FPS
        poses.append(q)
        heads.append(head_camera_pose(layout, model, scratch, q))
    return np.array(poses), heads


def _frames(model, layout, frames: int, integrated_speed: float = 1.0, phi_dim: int = 4):
    poses, heads = _walk(model, layout, frames)
    _, integrated = _walk(model, layout, frames, integrated_speed)
    box = {"box": np.array([2.0, 0.0, 0.2, 0.5])}
    return [on.Frame(1000 + t, poses[t], np.zeros(layout.num_joints), np.full(phi_dim, 0.1),
                     heads[t], integrated[t], box if t >= 5 else {}) for t in range(frames)]


def test_a_window_becomes_the_workers_target(model, layout):
    frames = _frames(model, layout, 20, integrated_speed=1.0)
    objects = [{"name": "box", "kind": "box"}]
    arrays = on.window_arrays(frames, objects)
    meta = json.loads(str(arrays.pop("meta")))
    target = ad.window_target(arrays, meta, model, layout)
    assert target.num_frames == 20 and target.objects == objects
    assert target.phi.shape == (20, 4) and target.kin_local_quat.shape[0] == 20
    # VIO moves 1 m/s along world x: the camera-frame velocity has that length
    np.testing.assert_allclose(np.linalg.norm(target.vio_linear_velocity, axis=1), 1.0,
                               atol=1e-6)
    # the integrated pose moves as VIO does: no gap, lambda_t = 1
    np.testing.assert_allclose(target.velocity_gap, 0.0, atol=1e-9)
    track = target.tracks["box"]
    assert np.isnan(track[:5]).all() and np.allclose(track[5:], [2.0, 0.0, 0.2, 0.5])
    # an integrated pose that stands still while VIO walks: a gap of (1 m/s)^2
    still = on.window_arrays(_frames(model, layout, 20, integrated_speed=0.0), objects)
    gap = ad.window_target(still, meta, model, layout).velocity_gap
    np.testing.assert_allclose(gap, 1.0, atol=1e-6)
    np.testing.assert_allclose(rw.confidence(gap), np.exp(-rw.MEASURED_LAMBDA_SCALE), rtol=1e-5)


def test_a_window_with_a_missing_or_short_array_is_refused(model, layout):
    arrays = on.window_arrays(_frames(model, layout, 5), [])
    meta = json.loads(str(arrays.pop("meta")))
    with pytest.raises(ValueError, match="missing \\['phi'\\]"):
        ad.window_target({k: v for k, v in arrays.items() if k != "phi"}, meta, model, layout)
    short = {k: v[:1] for k, v in arrays.items()}
    with pytest.raises(ValueError, match="at least 2 frames"):
        ad.window_target(short, meta, model, layout)


def test_the_confidence_of_consecutive_frames(model, layout):
    poses, heads = _walk(model, layout, 4)
    _, still = _walk(model, layout, 4, 0.0)
    same = on.Confidence(scale=2.0)
    assert same.update(0, heads[0], heads[0]) is None  # no frame before it
    lam, gap = same.update(33_333_333, heads[1], heads[1])
    assert lam == pytest.approx(1.0) and gap == pytest.approx(0.0, abs=1e-12)
    c = on.Confidence(scale=2.0)  # VIO walks 1 m/s, the regressor's pose stands
    c.update(0, heads[0], still[0])
    lam, gap = c.update(33_333_333, heads[1], still[1])
    assert gap == pytest.approx(1.0, rel=1e-6) and lam == pytest.approx(np.exp(-2.0), rel=1e-6)
    assert c.update(200_000_000, heads[3], still[3]) is None  # frames missing in between
    assert c.update(233_333_333, None, still[3]) is None  # no VIO pose
    assert c.last is None


def test_frames_meet_their_integrated_poses_in_either_order():
    pair = on.Pairing(pending=30)
    awaiting, integrated = {1: "f1", 2: "f2"}, {2: "i2"}
    # frame 1's pose was lost (frame 2's came): it is dropped, frame 2 goes
    assert pair.ready(awaiting, integrated) == [(2, "f2", "i2")]
    assert awaiting == {} and integrated == {}
    integrated.update({3: "i3", 4: "i4"})  # poses before their frames
    assert pair.ready(awaiting, integrated) == []
    awaiting[3] = "f3"
    assert pair.ready(awaiting, integrated) == [(3, "f3", "i3")]
    assert integrated == {4: "i4"}  # kept for frame 4


def test_new_weights_replace_the_policy_and_nothing_else(layout):
    runner = PolicyRunner.from_checkpoint(DEFAULT_CHECKPOINT, layout)
    payload = load(DEFAULT_CHECKPOINT)
    mean, norm = networks(payload)
    runner.use_weights(mean, norm)
    assert runner.mean is mean and runner.norm is norm
    with pytest.raises(ValueError, match="expected weights for"):
        runner.use_weights(mean, on.Normaliser(np.zeros(3), np.ones(3)))
    with pytest.raises(RuntimeError, match="zero-residual"):
        PolicyRunner(None, layout).use_weights(mean, norm)


def test_adaptation_settings_are_checked(tmp_path):
    assert on.AdaptSettings().validate() is None
    assert "window_s" in on.AdaptSettings(window_s=0.01).validate()
    assert "every_s" in on.AdaptSettings(every_s=0.0).validate()
    assert "no such fine-tuning config" in on.AdaptSettings(
        config=str(tmp_path / "none.yaml")).validate()


def test_the_graph_passes_adaptation_and_passes_on():
    specs = {s.name: s for s in G.graph(None, adapt="config/finetune.yaml")}
    params = specs["physics_policy_node"].parameters
    assert params["adapt"] is True and params["adapt_config"].endswith("config/finetune.yaml")
    assert "adapt" not in {s.name: s for s in G.graph(None)}["physics_policy_node"].parameters
    player = G.player("bag", {"/camera/image_raw": "x", "/vio/odometry": "y"}, passes=10)
    assert player.parameters["passes"] == 10
    assert "passes" not in G.player("bag", {"/vio/odometry": "y"}).parameters


def test_a_looped_replay_is_scored_against_its_pass_of_the_truth():
    gt = np.array([100, 133, 166])
    period = loop_period_ns(100, 167)
    stamps = [100, 166, 100 + period, 133 + 2 * period, 150 + period]
    index = truth_index(gt, stamps, (100, 167), passes=3)
    assert index == {100: 0, 166: 2, 100 + period: 0, 133 + 2 * period: 1}
    assert truth_index(gt, stamps, (100, 167), passes=1) == {100: 0, 166: 2}


def test_thirds_of_e_root(model, layout):
    poses, _ = _walk(model, layout, 9)
    off = poses.copy()
    off[6:, layout.root_qpos] += 0.5  # the last third half a metre out
    first, last = ea.thirds_e_root(layout, off, poses)
    assert first == pytest.approx(0.0, abs=1e-9) and last == pytest.approx(0.5, rel=1e-6)
    with pytest.raises(Exception, match="too few"):
        ea.thirds_e_root(layout, poses[:2], poses[:2])


def test_the_physics_nodes_adaptation_parameters_are_checked(tmp_path):
    from ego_pose_ros.nodes.physics_policy import Params

    assert Params(adapt=True).validate() is None
    assert "needs mode policy" in Params(adapt=True, mode="zero_residual").validate()
    assert "every_s" in Params(adapt=True, adapt_every_s=0.0).validate()
    assert "lambda_scale must be >= 0" in Params(lambda_scale=-1.0).validate()
    # the other checks still apply with adapt on
    missing = str(tmp_path / "none.pt")
    assert "no such policy checkpoint" in Params(adapt=True, checkpoint=missing).validate()
