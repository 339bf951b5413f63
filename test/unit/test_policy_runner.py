"""The inference API (PolicyRunner) and `ego_pose evaluate-policy`."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from ego_pose_ros.dynamics import objects
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.loop import objects_at, run_take
from ego_pose_ros.dynamics.ppo import PPOConfig
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.dynamics.train import train_policy
from ego_pose_ros.scene.objects import SceneObject, make_box, make_chair


@pytest.fixture(scope="module")
def refs(sample_refs):
    return [TakeReference.load(p) for p in sample_refs]


def test_zero_residual_runner_is_pd_tracking(refs, layout):
    ref = refs[1]
    runner = pol.PolicyRunner(None, layout)
    objects = [SceneObject.from_description(d) for d in ref.objects]
    runner.reset(ref.kin_qpos[0], objects)
    sim = SceneSim(objects, layout)
    sim.reset(ref.kin_qpos[0])
    for t in range(1, 15):
        out = runner.step(ref.kin_qpos[t], ref.kin_joint_vel[t], ref.phi[t], objects)
        fell = sim.step(np.clip(layout.joint_angles(ref.kin_qpos[t]), layout.joint_range[:, 0],
                                layout.joint_range[:, 1]))
        assert out.fell == fell
        if out.reset:  # a fall, or the fail-safe (its own test below)
            break
        np.testing.assert_allclose(out.qpos, sim.qpos(), atol=1e-9)
        assert out.body_pos.shape == (len(layout.body_ids), 3)
        assert set(out.object_poses) == {o.name for o in objects}


def test_a_fall_resets_to_the_kinematic_pose_and_is_counted(refs, layout, tiny_policy):
    ref = refs[1]
    runner = pol.PolicyRunner.from_checkpoint(tiny_policy, layout)
    lying = ref.kin_qpos[0].copy()
    lying[2], lying[3:7] = 0.15, [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]
    runner.reset(lying, [])
    out = runner.step(ref.kin_qpos[1], ref.kin_joint_vel[1], ref.phi[1], [])
    assert out.reset and runner.fall_resets == 1
    np.testing.assert_allclose(out.qpos, ref.kin_qpos[1])
    # the targets come placed on VIO (kinematic.infer.take_targets, kinematic_node): with a
    # camera pose far from the pose's own head camera, the reset is still the target itself,
    # never placed a second time
    runner.reset(lying, [])
    cam_pos, yaw = np.array([1.0, -2.0, 1.6]), 0.7
    R = np.array([[0, -np.sin(yaw), np.cos(yaw)], [0, np.cos(yaw), np.sin(yaw)], [-1, 0, 0]])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R.ravel())  # optical axis (z) along the heading, level
    out = runner.step(ref.kin_qpos[1], ref.kin_joint_vel[1], ref.phi[1], [], (cam_pos, quat))
    assert out.reset and runner.fall_resets == 2
    np.testing.assert_allclose(out.qpos, ref.kin_qpos[1])


def test_an_object_seen_later_joins_the_scene_and_the_humanoid_keeps_its_state(refs, layout):
    ref = refs[1]  # push: the box
    box = [SceneObject.from_description(d) for d in ref.objects]
    runner = pol.PolicyRunner(None, layout)
    runner.reset(ref.kin_qpos[0], [])
    runner.step(ref.kin_qpos[1], ref.kin_joint_vel[1], ref.phi[1], [])
    before = runner.sim.qpos()
    seen = [dataclasses.replace(box[0], position=box[0].position.copy())]
    out = runner.step(ref.kin_qpos[2], ref.kin_joint_vel[2], ref.phi[2], seen)
    assert runner.sim.names == (box[0].name,)
    assert np.abs(out.qpos - before).max() < 0.2  # one control step on from where it was
    np.testing.assert_allclose(out.object_poses[box[0].name][0][:2], seen[0].position[:2],
                               atol=1e-3)  # at rest where it was placed


def test_objects_at_places_each_object_where_its_track_is(refs):
    described = [SceneObject.from_description(d) for d in refs[0].objects]
    name = described[0].name
    track = np.full((10, 4), np.nan)
    track[4:] = [1.0, 2.0, 0.0, 0.5]
    assert objects_at(described, {name: track}, 3) == []
    (obj,) = objects_at(described, {name: track}, 8)
    assert obj.position.tolist() == [1.0, 2.0, 0.0] and obj.yaw == 0.5


def _scene_objects():
    rng = np.random.default_rng(3)
    return [make_chair(rng), make_box(rng)]


def test_a_fixed_object_follows_its_estimate_until_the_root_comes_within_reach():
    chair, box = _scene_objects()
    T = 8
    est = {n: np.full((T, 4), np.nan) for n in (chair.name, box.name)}
    est[chair.name][2:] = [[3.0 - 0.01 * t, 0.0, 0.0, 0.1] for t in range(2, T)]
    est[box.name][1:] = [[0.0, 3.0 + 0.5 * t, 0.0, 0.2] for t in range(1, T)]
    root = np.zeros((T, 2))
    root[5:, 0] = 3.0 - objects.REACH_M + 0.05  # within reach of the chair from frame 5
    placed = objects.placement_tracks([chair, box], est, root)
    c, b = placed[chair.name], placed[box.name]
    assert np.isnan(c[:2]).all() and np.isnan(b[0]).all()  # not seen yet
    np.testing.assert_array_equal(c[2:6, 0], [3.0 - 0.01 * t for t in range(2, 6)])
    assert (c[5:, 0] == c[5, 0]).all()  # settled at frame 5's estimate
    assert (b[1:] == [0.0, 3.5, 0.0, 0.2]).all()  # the box stays where first seen


def test_the_node_s_placer_wants_only_estimates_it_uses():
    chair, box = _scene_objects()
    placer = objects.ObjectPlacer([chair, box])
    assert placer.wants(chair.name) and placer.wants(box.name) and not placer.wants("lamp")
    placer.observe(box.name, [0.0, 3.0, 0.0], 0.0)
    assert not placer.wants(box.name)  # the simulation moves it from now on
    placer.observe(chair.name, [3.0, 0.0, 0.0], 0.0)
    placer.objects([0.0, 0.0])
    assert placer.wants(chair.name)
    placer.objects([2.5, 0.0])
    assert not placer.wants(chair.name) and placer.settled == {chair.name}


def test_a_fixed_object_placed_elsewhere_moves_in_the_simulation(refs, layout):
    ref = refs[0]
    chair, _ = _scene_objects()
    runner = pol.PolicyRunner(None, layout)
    near = dataclasses.replace(chair, position=np.array([3.0, 0.0, 0.0]), yaw=0.0)
    runner.reset(ref.kin_qpos[0], [near])
    sim = runner.sim
    far = dataclasses.replace(near, position=np.array([3.2, 0.1, 0.0]), yaw=0.3)
    runner.step(ref.kin_qpos[1], ref.kin_joint_vel[1], ref.phi[1], [far])
    assert runner.sim is sim  # moved, not rebuilt
    p, q = runner.sim.object_poses()[chair.name]
    np.testing.assert_allclose(p, far.position)
    np.testing.assert_allclose(np.abs(q), np.abs(far.quat_wxyz()), atol=1e-12)
    # a reset into the kept scene puts it back where that reset asks
    runner.reset(ref.kin_qpos[0], [near])
    assert runner.sim is sim
    np.testing.assert_allclose(runner.sim.object_poses()[chair.name][0], near.position)


def test_run_take_with_the_policy(refs, layout, tiny_policy):
    runner = pol.PolicyRunner.from_checkpoint(tiny_policy, layout)
    qpos, falls, resets = run_take(runner, refs[2], {})
    assert qpos.shape == refs[2].gt_qpos.shape and np.isfinite(qpos).all()
    assert falls == runner.fall_resets >= 0 and resets == runner.failsafe_resets >= 0


def test_the_failsafe_resets_a_tilted_body_and_counts_it_apart_from_falls(refs, layout):
    ref = refs[0]
    runner = pol.PolicyRunner(None, layout)
    assert runner.env_config.failsafe.max_tilt_deg == 20.0
    tilted = ref.kin_qpos[0].copy()
    half = np.radians(35.0) / 2  # 35 deg about the forward axis: standing, not fallen
    w, x, y, z = tilted[3:7]
    tilted[3:7] = [np.cos(half) * w - np.sin(half) * x, np.cos(half) * x + np.sin(half) * w,
                   np.cos(half) * y - np.sin(half) * z, np.cos(half) * z + np.sin(half) * y]
    runner.reset(tilted, [])
    out = runner.step(ref.kin_qpos[1], ref.kin_joint_vel[1], ref.phi[1], [])
    assert out.reset and not out.fell
    assert runner.failsafe_resets == 1 and runner.fall_resets == 0
    np.testing.assert_allclose(out.qpos, ref.kin_qpos[1])
    # the head camera far from where VIO puts the camera resets too
    runner.reset(ref.kin_qpos[1], [])
    far = (ref.vio_position[2] + np.array([1.0, 0.0, 0.0]), ref.vio_quat[2])
    out = runner.step(ref.kin_qpos[2], ref.kin_joint_vel[2], ref.phi[2], [], far)
    assert out.reset and runner.failsafe_resets == 2
    # and tracking the placed kinematic pose next to its own VIO does not
    runner.reset(ref.kin_qpos[1], [])
    out = runner.step(ref.kin_qpos[2], ref.kin_joint_vel[2], ref.phi[2], [],
                      (ref.vio_position[2], ref.vio_quat[2]))
    assert not out.reset


def test_an_imitation_policy_is_scored_tracking_the_truth(sample_data, tiny_policy):
    from ego_pose_ros.evaluation.evaluate_policy import evaluate_policy, format_table

    online = evaluate_policy(sample_data, tiny_policy, "all", takes=1)
    truth = evaluate_policy(sample_data, tiny_policy, "all", takes=1, targets="truth")
    assert (online["targets"], truth["targets"]) == ("kinematic", "truth")
    # PD tracking of the truth follows the true joints far better than of the regressor's
    pd_truth, pd_online = truth["zero_residual"]["overall"], online["zero_residual"]["overall"]
    assert pd_truth["E_joint"] < 0.8 * pd_online["E_joint"]
    assert "truth targets" in format_table(truth)
    with pytest.raises(ValueError, match="targets must be one of"):
        evaluate_policy(sample_data, tiny_policy, "all", takes=1, targets="vio")


def test_a_policy_can_be_scored_on_a_floor_with_a_margin(sample_data, tiny_policy):
    from ego_pose_ros.evaluation.evaluate_policy import evaluate_policy, format_table

    own = evaluate_policy(sample_data, tiny_policy, "all", takes=1, targets="truth")
    lifted = evaluate_policy(sample_data, tiny_policy, "all", takes=1, targets="truth",
                             floor_margin=0.005)
    assert (own["floor_margin"], lifted["floor_margin"]) == (0.0, 0.005)
    assert "floor margin" not in format_table(own)
    assert "truth targets, floor margin 5 mm" in format_table(lifted)
    for name in ("policy", "zero_residual"):  # both on the margin: the soles sink less
        a, b = own[name]["overall"], lifted[name]["overall"]
        assert b["penetration_mm"] < 0.8 * a["penetration_mm"]


def test_the_held_out_subjects_are_scored_with_the_cross_subject_split(sample_data, tiny_policy):
    from ego_pose_ros.evaluation.evaluate_policy import evaluate_policy, format_table

    # the samples: take_0002 (subject 02) is the one held-out subject's take
    held_out = evaluate_policy(sample_data, tiny_policy, "test", targets="truth",
                               split_key="cross_subject_split")
    assert [t["id"] for t in held_out["takes"]] == ["take_0002"]
    assert "split test of cross_subject_split: 1 takes" in format_table(held_out)
    with pytest.raises(ValueError, match="no takes in split 'test' \\(split\\)"):
        evaluate_policy(sample_data, tiny_policy, "test", targets="truth")  # all are train


def test_the_failsafe_sweep_measures_each_setting(sample_data, sample_refs):
    from ego_pose_ros.evaluation.evaluate_policy import format_sweep, sweep_failsafe

    result = sweep_failsafe(sample_data, None, "all", 2, tilts=(0.0, 20.0), heads=(0.0,))
    off, on = result["rows"]
    assert (off["max_tilt_deg"], on["max_tilt_deg"]) == (0.0, 20.0) and result["takes"] == 2
    assert off["failsafe_resets"] == 0.0 < on["failsafe_resets"]
    assert result["best"] in result["rows"]
    assert "<- chosen" in format_sweep(result)
    budget = off["fall_resets"] + off["failsafe_resets"]
    assert on["fall_resets"] + on["failsafe_resets"] > budget
    strict = sweep_failsafe(sample_data, None, "all", 2, tilts=(0.0, 20.0), heads=(0.0,),
                            max_resets=budget)
    assert strict["best"]["max_tilt_deg"] == 0.0  # the only setting within the budget


def test_a_residual_force_policy_trains_runs_and_reports_its_help(sample_refs, refs, layout,
                                                                   tmp_path):
    out = tmp_path / "rfc.pt"
    cfg = PPOConfig(variant="ours_rfc", workers=0, samples_per_iter=256, iterations=2,
                    epochs=1, minibatch=128, value_warmup_iters=1, env=EnvConfig(horizon=10),
                    hidden=(32, 32))
    history = train_policy(sample_refs, out, cfg, log=lambda *_: None)["history"]
    assert "r_rfc" in history[-1] and sum(history[-1]["ends"].values()) > 0
    runner = pol.PolicyRunner.from_checkpoint(out, layout)
    assert runner.variant == "ours_rfc"
    qpos, falls, resets = run_take(runner, refs[2], {})
    assert np.isfinite(qpos).all()
    # the untrained mean is zero, so the help is the policy's own; it is counted per frame
    assert runner.steps == refs[2].num_frames - 1 and runner.mean_force_N >= 0.0
