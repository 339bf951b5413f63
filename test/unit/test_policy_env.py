"""The policy environment: PD equivalence of a zero residual, reward terms, invariants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ego_pose_ros.dynamics import reward as rw
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.env import EgoPoseEnv
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.scene.objects import SceneObject


@pytest.fixture(scope="module")
def refs(sample_refs):
    return [TakeReference.load(p) for p in sample_refs]


def test_zero_residual_is_pd_tracking_of_the_kinematic_pose(refs, layout):
    env = EgoPoseEnv(refs, layout, "ours")
    env.reset(seed=0, options={"take": 0, "frame": 10})
    ref = refs[0]
    sim = SceneSim([SceneObject.from_description(d) for d in ref.objects], layout)
    sim.reset(ref.gt_qpos[10], ref.gt_qvel[10])
    for t in range(11, 21):
        _, _, term, _, _ = env.step(np.zeros(layout.num_joints))
        target = np.clip(layout.joint_angles(ref.kin_qpos[t]), layout.joint_range[:, 0],
                         layout.joint_range[:, 1])
        sim.step(target)
        np.testing.assert_allclose(env.sim.qpos(), sim.qpos(), atol=1e-9)
        if term:
            break


def test_a_residual_changes_the_motion(refs, layout):
    env = EgoPoseEnv(refs, layout, "ours")
    env.reset(options={"take": 0, "frame": 10})
    env.step(np.zeros(layout.num_joints))
    a = env.sim.qpos()
    env.reset(options={"take": 0, "frame": 10})
    env.step(np.full(layout.num_joints, 0.2))
    assert np.abs(env.sim.qpos() - a).max() > 1e-3


def test_reward_terms_are_one_at_a_perfect_match_and_add_up(refs, layout):
    env = EgoPoseEnv(refs, layout, "ours")
    for take, frame in ((0, 5), (1, 40), (2, 77)):
        env.reset(options={"take": take, "frame": frame})
        terms = env.terms()  # the simulated state is the ground truth of this frame
        assert set(terms) == set(rw.TERMS)
        for name, value in terms.items():
            assert value == pytest.approx(1.0, abs=1e-6), name
    _, reward, _, _, info = env.step(np.zeros(layout.num_joints))
    w = dataclasses.asdict(env.config.weights)
    assert reward == pytest.approx(sum(w[k] * v for k, v in info["reward_terms"].items()))
    assert 0.0 <= reward < 1.0
    assert all(0.0 < v < 1.0 for v in info["reward_terms"].values())


def test_reward_terms_against_hand_computed_values():
    I = np.array([[0.0, 0.0, 0.0, 1.0]])  # x y z w
    rz = np.array([[0.0, 0.0, np.sin(0.05), np.cos(0.05)]])  # 0.1 rad about z
    t = rw.reward_terms(rz, I, [[0.1, 0, 0]], [[0, 0, 0]], [1.0, 0, 0], [0, 0, 0],
                        [0, 0, 1.0], [0, 0, 0], [1, 0, 0, 0], [np.cos(0.1), 0, 0, np.sin(0.1)],
                        [0, 0, 1.0], [0, 0.1, 1.0])
    assert t["r_p"] == pytest.approx(np.exp(-5.0 * 0.1 ** 2))
    assert t["r_e"] == pytest.approx(np.exp(-4.5 * 0.01))
    assert t["r_rv"] == pytest.approx(np.exp(-1.0 - 0.1))
    assert t["r_rq"] == pytest.approx(np.exp(-40 * 0.2 ** 2))
    assert t["r_rp"] == pytest.approx(np.exp(-45 * 0.01))
    with pytest.raises(ValueError, match="sum to 1"):
        rw.RewardWeights(r_p=0.9)


def _root_position_error2(qpos, gt_qpos):
    d = qpos[:3] - gt_qpos[:3]
    return (d * d).sum()


def _root_orientation_error2(qpos, gt_qpos):
    xyzw = [1, 2, 3, 0]
    return rw.rotation_angle(qpos[3:7][xyzw], gt_qpos[3:7][xyzw]) ** 2


@pytest.mark.parametrize("field, term, default, error2", [
    ("root_position_scale", "r_rp", 45.0, _root_position_error2),
    ("root_orientation_scale", "r_rq", 40.0, _root_orientation_error2)])
def test_a_sharper_root_scale_is_the_envs_and_old_checkpoints_keep_the_default(
        refs, layout, field, term, default, error2):
    old = EnvConfig().to_dict()
    del old[field]  # a checkpoint written before the field
    assert getattr(EnvConfig.from_dict(old), field) == default
    assert (rw.K_ROOT_POSITION, rw.K_ROOT_ORIENTATION) == (45.0, 40.0)
    r = {}
    for k in (default, 200.0):
        env = EgoPoseEnv(refs, layout, "ours", EnvConfig(**{field: k}))
        env.reset(options={"take": 0, "frame": 10})
        env.step(np.full(layout.num_joints, 0.2))
        r[k] = env.terms()[term]
        assert r[k] == pytest.approx(np.exp(-k * error2(env.sim.qpos(), refs[0].gt_qpos[11])))
    assert r[200.0] < r[default] < 1.0


def test_the_contact_is_the_configs_in_training_and_at_test_and_old_checkpoints_keep_mujocos(
        refs, layout):
    from ego_pose_ros.dynamics.policy import PolicyRunner

    old = EnvConfig().to_dict()
    del old["contact_timeconst"]  # a checkpoint written before the field
    assert EnvConfig.from_dict(old).contact_timeconst == 0.02
    stiff = EnvConfig(physics_hz=210.0, substeps=7, contact_timeconst=0.0096)
    env = EgoPoseEnv(refs, layout, "ours", stiff)
    env.reset(options={"take": 0, "frame": 10})
    runner = PolicyRunner(None, layout, stiff)
    runner.reset(refs[0].kin_qpos[0])
    for sim in (env.sim, runner.sim):
        assert np.all(sim.model.geom_solref[:, 0] == 0.0096)
        assert sim.model.opt.timestep == pytest.approx(1 / 210)


def test_the_box_friction_is_the_configs_and_old_checkpoints_keep_mujocos(refs, layout):
    from ego_pose_ros.dynamics.policy import PolicyRunner
    from ego_pose_ros.scene.objects import SceneObject

    old = EnvConfig().to_dict()
    del old["box_friction"]  # a checkpoint written before the field
    assert EnvConfig.from_dict(old).box_friction == 1.0
    push = next(i for i, r in enumerate(refs) if r.action == "push")
    sliding = EnvConfig(box_friction=0.25)
    env = EgoPoseEnv(refs, layout, "ours", sliding)
    env.reset(options={"take": push, "frame": 10})
    runner = PolicyRunner(None, layout, sliding)
    runner.reset(refs[push].kin_qpos[0],
                 [SceneObject.from_description(d) for d in refs[push].objects])
    for sim in (env.sim, runner.sim):
        box = sim.model.body("box").id
        mine = sim.model.geom_bodyid == box
        assert mine.any() and np.all(sim.model.geom_friction[mine, 0] == 0.25)
        assert np.all(sim.model.geom_priority[mine] == 1)  # its friction in every contact
        assert np.all(sim.model.geom_friction[~mine, 0] == 1.0)
    default = EgoPoseEnv(refs, layout, "ours", EnvConfig())
    default.reset(options={"take": push, "frame": 10})
    assert np.all(default.sim.model.geom_priority == 0)  # the scene as built


def test_the_floor_margin_is_the_configs_and_old_checkpoints_keep_none(refs, layout):
    from ego_pose_ros.dynamics.policy import PolicyRunner

    old = EnvConfig().to_dict()
    del old["floor_margin"]  # a checkpoint written before the field
    assert EnvConfig.from_dict(old).floor_margin == 0.0
    margin = EnvConfig(physics_hz=210.0, substeps=7, contact_timeconst=0.0096,
                       floor_margin=0.002)
    env = EgoPoseEnv(refs, layout, "ours", margin)
    env.reset(options={"take": 0, "frame": 10})
    runner = PolicyRunner(None, layout, margin)
    runner.reset(refs[0].kin_qpos[0])
    for sim in (env.sim, runner.sim):
        floor = sim.model.geom("floor").id
        assert sim.model.geom_margin[floor] == 0.002
        assert np.all(np.delete(sim.model.geom_margin, floor) == 0.0)  # the body's own
    default = EgoPoseEnv(refs, layout, "ours", EnvConfig())
    default.reset(options={"take": 0, "frame": 10})
    assert np.all(default.sim.model.geom_margin == 0.0)  # the scene as built


def test_the_smoothness_term_scores_the_hinge_accelerations_and_is_off_by_default(refs,
                                                                                 layout):
    from ego_pose_ros.dynamics import reward as rw

    assert "r_acc" not in EgoPoseEnv(refs, layout, "ours").reward_term_names
    smooth = EgoPoseEnv(refs, layout, "ours", EnvConfig(smooth_weight=0.1))
    assert smooth.reward_term_names == rw.TERMS + ("r_acc",)
    smooth.reset(options={"take": 0, "frame": 10, "init": "ground_truth"})
    before = smooth.sim.data.qvel[layout.joint_qvel].copy()
    _, reward, *_, info = smooth.step(np.full(layout.num_joints, 0.3))  # a jerk on every hinge
    a = (smooth.sim.data.qvel[layout.joint_qvel] - before) * 30.0
    r_acc = info["reward_terms"]["r_acc"]
    assert r_acc == pytest.approx(np.exp(-rw.K_JOINT_ACCEL * np.mean(a * a)))
    assert 0.0 < r_acc < 1.0
    base = sum(getattr(EnvConfig().weights, k) * info["reward_terms"][k] for k in rw.TERMS)
    assert reward == pytest.approx(0.9 * base + 0.1 * r_acc)
    assert rw.smoothness_term(np.zeros((2, 5))).tolist() == [1.0, 1.0]
    with pytest.raises(ValueError, match=r"smooth_weight must lie in \[0, 1\), found 1.0"):
        EnvConfig(smooth_weight=1.0)


def test_stale_targets_hold_a_pose_on_vio_and_leave_the_rest(refs, layout, model):
    ref = refs[0]
    stale = ref.with_stale_targets(layout, model, 40, 70)
    np.testing.assert_array_equal(stale.kin_qpos[:40], ref.kin_qpos[:40])
    np.testing.assert_array_equal(stale.kin_qpos[71:], ref.kin_qpos[71:])
    np.testing.assert_array_equal(stale.gt_qpos, ref.gt_qpos)  # the truth is the recording's
    held = stale.kin_qpos[40:71]
    # the hinges are frame 40's; the root goes where VIO puts the head camera
    np.testing.assert_array_equal(held[:, 7:], np.repeat(ref.kin_qpos[40:41, 7:], 31, axis=0))
    np.testing.assert_allclose(held[0], ref.kin_qpos[40], atol=1e-9)
    assert np.linalg.norm(held[-1, :2] - held[0, :2]) > 0.3  # the sample walks on
    assert np.all(stale.kin_joint_vel[40:71] == 0.0)
    np.testing.assert_array_equal(stale.kin_joint_vel[71:], ref.kin_joint_vel[71:])
    with pytest.raises(ValueError, match=r"a stale window must lie in \[0, "):
        ref.with_stale_targets(layout, model, 70, 40)


def test_episodes_stall_their_targets_at_the_configured_share(refs, layout):
    plain = EgoPoseEnv(refs, layout, "ours")
    always = EgoPoseEnv(refs, layout, "ours", EnvConfig(stale_target_fraction=1.0,
                                                        stale_target_s=(0.5, 0.5)))
    for seed in range(4):
        plain.reset(seed=seed)
        always.reset(seed=seed)
        assert any(plain.ref is r for r in plain.references)  # off: the take as it is
        assert not any(always.ref is r for r in always.references)
        original = always.references[[r.take_id for r in always.references]
                                     .index(always.ref.take_id)]
        changed = np.flatnonzero(np.any(always.ref.kin_joint_vel != original.kin_joint_vel,
                                        axis=1) | np.all(always.ref.kin_joint_vel == 0, axis=1))
        window = changed[(changed >= always.t) & (changed <= always.end)]
        assert 1 <= len(window) <= 15 and np.all(np.diff(window) == 1)
        _, _, _, _, info = always.step(np.zeros(layout.num_joints))
        assert np.isfinite(info["root_error_m"])
    with pytest.raises(ValueError, match=r"stale_target_fraction must lie in \[0, 1\]"):
        EnvConfig(stale_target_fraction=1.5)
    with pytest.raises(ValueError, match="stale_target_s must be"):
        EnvConfig(stale_target_s=(2.0, 1.0))
    assert EnvConfig.from_dict({"stale_target_s": [0.5, 1.5]}).stale_target_s == (0.5, 1.5)
    assert EnvConfig().stale_target_fraction == 0.0  # off unless a run asks for it


def test_env_invariants(refs, layout):
    env = EgoPoseEnv(refs, layout, "ours")
    assert env.dt == pytest.approx(1 / 30)
    assert env.sim is None
    obs, info = env.reset(seed=3)
    assert env.sim.dt == pytest.approx(15 / 450)
    assert obs.shape == env.observation_space.shape == (env.obs_layout.dim,)
    assert env.observation_space.contains(obs)
    assert env.action_space.shape == (layout.num_joints,)
    parts = env.obs_layout.parts()
    assert list(parts) == ["z", "phi", "o", "q_bar"]
    assert parts["q_bar"].stop == env.obs_layout.dim
    # the same seed draws the same window and state
    again, info2 = EgoPoseEnv(refs, layout, "ours").reset(seed=3)
    assert info == info2
    np.testing.assert_array_equal(obs, again)
    # objects appear in the state: the sit take's chair is in the first slot
    env.reset(options={"take": 0, "frame": 0})
    o = env._observation()[parts["o"]]
    assert o[0] == 1.0 and o[1] == 1.0  # present, a chair
    base = EgoPoseEnv(refs, layout, "egopose")
    assert list(base.obs_layout.parts()) == ["z", "phi"]
    assert base.reset(seed=0)[0].shape == (base.obs_layout.dim,)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="start frame"):
        env.reset(options={"take": 0, "frame": refs[0].num_frames})


def test_truncation_at_the_horizon_and_termination_when_lost(refs, layout):
    env = EgoPoseEnv(refs, layout, "ours", EnvConfig(horizon=3))
    env.reset(options={"take": 1, "frame": 20})
    flags = [env.step(np.zeros(layout.num_joints))[2:4] for _ in range(3)]
    assert flags == [(False, False), (False, False), (False, True)]
    env.reset(options={"take": 1, "frame": refs[1].num_frames - 2})
    assert env.step(np.zeros(layout.num_joints))[3]  # the take's last frame truncates
    strict = EgoPoseEnv(refs, layout, "ours", EnvConfig(max_root_error_m=1e-9))
    strict.reset(options={"take": 1, "frame": 20})
    _, _, term, trunc, info = strict.step(np.zeros(layout.num_joints))
    assert term and not trunc and info["lost"]


def test_a_fall_terminates(refs, layout):
    env = EgoPoseEnv(refs, layout, "ours")
    env.reset(options={"take": 1, "frame": 20})
    q = env.sim.qpos()
    q[2] = 0.15  # lying on the floor, on its side
    q[3:7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0]
    env.sim.reset(q)
    _, _, term, _, info = env.step(np.zeros(layout.num_joints))
    assert term and info["fell"]


def test_kinematic_initial_state_sits_at_the_true_root(refs, layout):
    env = EgoPoseEnv(refs, layout, "ours", EnvConfig(kinematic_init_fraction=1.0))
    _, info = env.reset(seed=0, options={"take": 1, "frame": 30})
    assert info["init"] == "kinematic"
    q, ref = env.sim.qpos(), refs[1]
    np.testing.assert_allclose(q[:2], ref.gt_qpos[30, :2], atol=1e-9)
    assert q[2] == pytest.approx(ref.kin_qpos[30, 2])
    np.testing.assert_allclose(layout.joint_angles(q), layout.joint_angles(ref.kin_qpos[30]))
    from ego_pose_ros.geometry import heading

    assert heading(layout.root_quat(q)) == pytest.approx(heading(layout.root_quat(
        ref.gt_qpos[30])), abs=1e-6)
    v = env.sim.qvel()
    np.testing.assert_allclose(layout.joint_velocities(v), ref.kin_joint_vel[30])
    assert np.linalg.norm(layout.root_linvel(v)) > 0.05  # moving as the kinematic root does
    _, info = EgoPoseEnv(refs, layout, "ours").reset(seed=0)
    assert info["init"] == "ground_truth"
    with pytest.raises(ValueError, match="init must be"):
        env.reset(options={"init": "random"})


def test_the_vector_env_steps_each_copy_as_a_lone_env_would(refs, layout):
    """EgoPoseVectorEnv computes observations and rewards for all copies in one pass; copy i
    must see exactly what a lone EgoPoseEnv seeded with seed + i sees, through resets."""
    from ego_pose_ros.dynamics.env import EgoPoseVectorEnv

    K, cfg = 3, EnvConfig(horizon=6)
    vec = EgoPoseVectorEnv(EgoPoseEnv(refs, layout, "ours", cfg), K)
    lone = [EgoPoseEnv(refs, layout, "ours", cfg) for _ in range(K)]
    obs, _ = vec.reset(seed=11)
    for i, e in enumerate(lone):
        np.testing.assert_array_equal(obs[i], e.reset(seed=11 + i)[0])
    assert vec.observation_space.shape == (K, vec.obs_layout.dim)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(14):
        a = rng.normal(0.0, 0.1, (K, layout.num_joints))
        obs, rew, term, trunc, info = vec.step(a)
        for i, e in enumerate(lone):
            o, r, te, tr, inf = e.step(a[i])
            assert (te, tr) == (term[i], trunc[i])
            assert r == rew[i]
            assert inf["reward_terms"] == {k: v[i] for k, v in info["reward_terms"].items()}
            if te or tr:  # SAME_STEP autoreset: the episode's last observation is kept aside
                ends += 1
                assert info["_final_obs"][i]
                np.testing.assert_array_equal(info["final_obs"][i], o)
                o, _ = e.reset()
            np.testing.assert_array_equal(obs[i], o)
    assert ends >= K  # every copy went through a reset
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((K - 1, layout.num_joints)))


def test_residual_root_force_pushes_the_root_and_is_kept_small_by_its_term(refs, layout):
    from ego_pose_ros.dynamics import action as act

    J = layout.num_joints
    env = EgoPoseEnv(refs, layout, "ours_rfc", EnvConfig(failsafe=dataclasses.replace(
        EnvConfig().failsafe, max_tilt_deg=0.0, max_head_m=0.0)))
    assert env.action_space.shape == (J + 6,)
    assert env.observation_space.shape == EgoPoseEnv(refs, layout, "ours").observation_space.shape
    assert env.reward_term_names[-1] == "r_rfc"
    runs = {}
    for name, force in (("none", 0.0), ("forward", 1.0)):
        env.reset(options={"take": 0, "frame": 10, "init": "ground_truth"})
        start = layout.root_pos(env.sim.qpos())
        a = np.zeros(J + 6)
        a[J] = force  # forward in the heading frame, clipped at 1 = RFC_FORCE_N
        for _ in range(5):
            _, r, _, _, info = env.step(a)
        heading = env.sim.data.xmat[env.sim.model.body("pelvis").id].reshape(3, 3)[:, 0]
        runs[name] = (float(np.dot(layout.root_pos(env.sim.qpos()) - start, heading[:2].tolist()
                                   + [0.0])), info)
    assert runs["forward"][0] > runs["none"][0] + 0.01
    assert runs["none"][1]["reward_terms"]["r_rfc"] == 1.0
    assert runs["forward"][1]["reward_terms"]["r_rfc"] == pytest.approx(np.exp(-1.0))
    assert runs["forward"][1]["force_N"] == pytest.approx(act.RFC_FORCE_N)
    # clipped: twice the limit is the limit
    share = act.wrench_share("ours_rfc", layout, np.r_[np.zeros(J), 2.0, 0, 0, 0, 0, -3.0])
    wrench = act.root_wrench(share, np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]))
    np.testing.assert_allclose(wrench, [0.0, act.RFC_FORCE_N, 0, 0, 0, -act.RFC_TORQUE_NM],
                               atol=1e-9)  # a quarter turn: forward is +y


def test_vio_in_the_state(refs, layout):
    """v_t: zero where the simulated head camera is VIO's camera; the position difference in
    the simulated heading frame; and the training environment and the runner compute the
    same part for the same state."""
    from ego_pose_ros.dynamics.observation import vio_features
    from ego_pose_ros.dynamics.policy import PolicyRunner

    head = np.array([[1.0, 2.0, 1.6, 1.0, 0.0, 0.0, 0.5, 0.0, 0.0]])
    np.testing.assert_allclose(vio_features(head, head, np.zeros(1)),
                               [[0, 0, 0, 1, 0, 0, 0, 0]], atol=1e-12)
    vio = head.copy()
    vio[0, 0] += 0.3  # 0.3 m along world x; the body faces world y
    vio[0, 3:5] = [0.0, 1.0]  # the VIO camera looks 90 deg to the left of the head's
    v = vio_features(head, vio, np.array([np.pi / 2]))[0]
    np.testing.assert_allclose(v[:3], [0.0, -0.3, 0.0], atol=1e-12)  # to the body's right
    np.testing.assert_allclose(v[3:5], [0.0, 1.0], atol=1e-12)

    config = EnvConfig(vio_head=True)
    env = EgoPoseEnv(refs, layout, "ours_rfc", config)
    part = env.obs_layout.parts()["v"]
    assert part.stop == env.obs_layout.dim and part.stop - part.start == 8
    obs, _ = env.reset(seed=1, options={"take": 0, "frame": 20})
    assert np.all(np.isfinite(obs[part]))
    # the true start is within a few centimetres of where VIO says the camera is
    assert np.linalg.norm(obs[part][:3]) < 0.1
    runner = PolicyRunner(None, layout, config)
    runner.obs_layout = env.obs_layout  # its observation alone, no network needed
    ref = refs[0]
    runner.reset(env.sim.qpos(), [], env.sim.qvel(), camera=(ref.vio_position[20],
                                                               ref.vio_quat[20]))
    mine = runner.observation(ref.kin_qpos[21], ref.kin_joint_vel[21], ref.phi[21],
                              camera=(ref.vio_position[21], ref.vio_quat[21]))
    np.testing.assert_allclose(mine[part], obs[part], atol=1e-5)


def test_each_variant_is_one_entry_that_says_what_its_action_and_state_are():
    from ego_pose_ros.dynamics import action as act
    from ego_pose_ros.dynamics.observation import ObservationLayout

    assert act.VARIANTS == ("ours", "egopose", "ours_rfc")
    assert act.RESIDUAL_VARIANTS == ("ours", "ours_rfc")
    rfc, ego = act.get("ours_rfc"), act.get("egopose")
    assert rfc.action_dim(54) == 60 and rfc.reward_terms == ("r_rfc",)
    assert ego.action_dim(54) == 54 and ego.reward_terms == () and not ego.residual
    # the state follows: no objects or kinematic target for a non-residual variant
    assert ObservationLayout("egopose", 54, 18, 32).object_dim == 0
    assert ObservationLayout("ours", 54, 18, 32).object_dim > 0
    with pytest.raises(ValueError, match="variant must be one of"):
        act.get("dance")
