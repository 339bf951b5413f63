"""PPO: GAE against a hand-computed case, a tiny run that learns, checkpoints."""

from __future__ import annotations

import dataclasses

from pathlib import Path

import numpy as np
import pytest
import torch

from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics import run_state
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.ppo import PPOConfig, gae
from ego_pose_ros.dynamics.run_state import RunningStats
from ego_pose_ros.dynamics.train import train_policy


def test_gae_hand_computed():
    # two episodes in one segment: steps 0-1 truncated after step 1, step 2 terminated
    r = np.array([1.0, 2.0, 3.0])
    v = np.array([0.5, 0.4, 0.3])
    v_next = np.array([0.4, 9.0, 7.0])  # V(s1), V(final state of episode 1), V(after step 2)
    term = np.array([0.0, 0.0, 1.0])
    end = np.array([0.0, 1.0, 1.0])
    g, lam = 0.9, 0.8
    d1 = 2.0 + g * 9.0 - 0.4  # truncation: bootstrap on the final state's value
    d0 = 1.0 + g * 0.4 - 0.5
    d2 = 3.0 - 0.3  # termination: no bootstrap
    adv, ret = gae(r, v, v_next, term, end, g, lam)
    np.testing.assert_allclose(adv, [d0 + g * lam * d1, d1, d2])
    np.testing.assert_allclose(ret, adv + v)


def test_running_stats_match_numpy():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, (1000, 4))
    s = RunningStats(4)
    for chunk in np.array_split(x, 7):
        s.update(chunk)
    np.testing.assert_allclose(s.mean, x.mean(0), atol=1e-4)
    np.testing.assert_allclose(s.var, x.var(0), rtol=1e-3)


def test_normalising_in_place_gives_the_same_numbers():
    rng = np.random.default_rng(3)
    norm = pol.Normaliser(rng.normal(size=7), rng.uniform(0.01, 4.0, 7), clip=2.0)
    obs = rng.normal(scale=5.0, size=(50, 7))
    expected = norm(obs)
    work = obs.copy()
    assert norm.apply_(work) is work
    np.testing.assert_array_equal(work, expected)
    assert np.abs(expected).max() == 2.0  # some were clipped


def test_policy_training_can_leave_the_held_out_subjects_out(sample_data, sample_refs):
    from ego_pose_ros.dynamics.reference import reference_paths

    refs = reference_paths(sample_data, "train", split_key="cross_subject_split")
    assert [p.stem for p in refs] == ["take_0000", "take_0001"]  # take_0002's subject: test
    assert PPOConfig(split_key="cross_subject_split").split_key == "cross_subject_split"
    with pytest.raises(ValueError, match="split_key must be one of"):
        PPOConfig(split_key="subjects")


def test_the_cross_subject_configs_hold_the_subjects_out():
    from ego_pose_ros.kinematic.train import TrainConfig

    config = Path(__file__).resolve().parents[2] / "config"
    for name, variant in (("train_policy_cross_subject.yaml", "ours"),
                          ("train_policy_egopose_cross_subject.yaml", "egopose"),
                          ("train_policy_rfc_vio_imitation_cross_subject.yaml", "ours_rfc"),
                          ("train_policy_rfc_vio_cross_subject.yaml", "ours_rfc"),
                          ("train_policy_rfc_vio_stiff_cross_subject.yaml", "ours_rfc"),
                          ("train_policy_rfc_vio_box_cross_subject.yaml", "ours_rfc"),
                          ("train_policy_rfc_vio_box_glutes_cross_subject.yaml", "ours_rfc"),
                          ("train_policy_rfc_vio_box_glutes_margin_smooth_cross_subject.yaml",
                           "ours_rfc"),
                          ("train_policy_ours_today_cross_subject.yaml", "ours")):
        cfg = PPOConfig.from_yaml(config / name)
        assert (cfg.split_key, cfg.variant) == ("cross_subject_split", variant)
    # the cross-subject seed-faithful ours is the single-subject retraining on other takes
    today = PPOConfig.from_yaml(config / "train_policy_ours_today.yaml")
    today_cross = PPOConfig.from_yaml(config / "train_policy_ours_today_cross_subject.yaml")
    assert dataclasses.replace(today_cross, split_key=today.split_key) == today
    # stage 2 of the cross-subject ours_rfc is the single-subject run's recipe on other takes
    single = PPOConfig.from_yaml(config / "train_policy_rfc_vio.yaml")
    cross = PPOConfig.from_yaml(config / "train_policy_rfc_vio_cross_subject.yaml")
    assert dataclasses.replace(cross, split_key=single.split_key,
                               max_minutes=single.max_minutes) == single
    # the stiff-floor runs are the same recipes on other physics
    for stiff_name, recipe in (("train_policy_rfc_vio_stiff.yaml", single),
                               ("train_policy_rfc_vio_stiff_cross_subject.yaml", cross),
                               ("train_policy_imitation_vio_stiff.yaml",
                                PPOConfig.from_yaml(config / "train_policy_imitation_vio.yaml"))):
        stiff = PPOConfig.from_yaml(config / stiff_name)
        assert (stiff.env.physics_hz, stiff.env.substeps, stiff.env.contact_timeconst) == (
            210.0, 7, 0.0096), stiff_name
        assert dataclasses.replace(
            stiff, max_minutes=recipe.max_minutes,
            env=dataclasses.replace(stiff.env, physics_hz=150.0, substeps=5,
                                    contact_timeconst=0.02)) == recipe, stiff_name
    # the sliding-box runs are the stiff-floor recipes with a box that slides
    for box_name, stiff_name in (("train_policy_rfc_vio_box.yaml",
                                  "train_policy_rfc_vio_stiff.yaml"),
                                 ("train_policy_imitation_vio_box.yaml",
                                  "train_policy_imitation_vio_stiff.yaml"),
                                 ("train_policy_rfc_vio_box_cross_subject.yaml",
                                  "train_policy_rfc_vio_stiff_cross_subject.yaml")):
        box = PPOConfig.from_yaml(config / box_name)
        stiff = PPOConfig.from_yaml(config / stiff_name)
        assert (box.env.box_friction, stiff.env.box_friction) == (0.25, 1.0), box_name
        assert dataclasses.replace(
            box, max_minutes=stiff.max_minutes,
            env=dataclasses.replace(box.env, box_friction=1.0)) == stiff, box_name
    # the looser head test is the shipped run's recipe with the fail-safe's head at 0.7 m
    box = PPOConfig.from_yaml(config / "train_policy_rfc_vio_box.yaml")
    head = PPOConfig.from_yaml(config / "train_policy_rfc_vio_box_head07.yaml")
    assert head.env.failsafe.max_head_m == 0.7
    assert dataclasses.replace(head, max_minutes=box.max_minutes, env=dataclasses.replace(
        head.env, failsafe=box.env.failsafe)) == box
    # the cross-subject glutes run is the shipped default's recipe on other takes
    glutes = PPOConfig.from_yaml(config / "train_policy_rfc_vio_box_glutes.yaml")
    glutes_cross = PPOConfig.from_yaml(
        config / "train_policy_rfc_vio_box_glutes_cross_subject.yaml")
    assert dataclasses.replace(glutes_cross, split_key=glutes.split_key) == glutes
    # the cross-subject margin and smooth run: the default's last two segments' recipe in one
    smooth_cross = PPOConfig.from_yaml(
        config / "train_policy_rfc_vio_box_glutes_margin_smooth_cross_subject.yaml")
    assert dataclasses.replace(smooth_cross, split_key=glutes.split_key) == PPOConfig.from_yaml(
        config / "train_policy_rfc_vio_box_glutes_margin_smooth.yaml")
    kin = TrainConfig.from_yaml(config / "train_kinematic_cross_subject.yaml")
    assert kin.split_key == "cross_subject_split"


def test_a_worker_returns_each_environment_s_steps_contiguously(sample_refs):
    """A rollout worker steps several environments together and hands back every
    environment's steps as one contiguous segment: inside a segment each step's next
    observation is the following step's observation, except where an episode ended."""
    import functools
    import multiprocessing as mp
    import threading

    from ego_pose_ros.dynamics.rollout import _worker, imitation_env

    make = functools.partial(imitation_env, [str(p) for p in sample_refs], "ours",
                             EnvConfig(horizon=8).to_dict())
    probe = make()
    D = probe.obs_layout.dim
    net = pol.PolicyNet(D, probe.layout.num_joints, (16,))
    weights = {k: v.numpy() for k, v in net.mean.state_dict().items()}
    parent, child = mp.Pipe()
    worker = threading.Thread(target=_worker, args=(child, make, 0, 3))
    worker.start()
    try:
        parent.send((weights, np.zeros(D), np.ones(D), 5.0, -2.3, 30))
        assert parent.poll(120), "the worker sent nothing back"
        buf = parent.recv()
    finally:
        parent.send(None)
        worker.join(60)
    assert len(buf["obs"]) == 30 and buf["terms"].shape == (30, len(probe.reward_term_names))
    ends = np.flatnonzero(buf["end"])
    assert {9, 19, 29} <= set(ends.tolist())  # the end of each environment's 10 steps
    for k in range(29):
        if not buf["end"][k]:
            np.testing.assert_array_equal(buf["next_obs"][k], buf["obs"][k + 1])
    assert buf["episodes"] and all(length <= 8 for _, length, _, _ in buf["episodes"])
    assert {e[3] for e in buf["episodes"]} <= {"window_end", "fall", "failsafe", "lost"}
    assert np.all(buf["term"] <= buf["end"])


def test_a_run_starts_from_another_runs_networks(sample_refs, layout, tmp_path):
    tiny = dict(workers=0, samples_per_iter=256, epochs=1, minibatch=128, value_warmup_iters=0,
                env=EnvConfig(horizon=10), hidden=(16, 16))
    first = tmp_path / "imitation.pt"
    train_policy(sample_refs[:1], first, PPOConfig(**tiny, iterations=1, targets="truth"),
                 log=lambda *_: None)
    second = tmp_path / "kinematic.pt"
    train_policy(sample_refs[:1], second, PPOConfig(**tiny, iterations=0), log=lambda *_: None,
                 init_from=first)
    a, b = pol.load(first, layout.joint_names), pol.load(second, layout.joint_names)
    for key, value in a["policy"].items():
        assert torch.equal(value, b["policy"][key])
    assert torch.equal(a["obs_mean"], b["obs_mean"]) and b["init_from"] == str(first)
    assert a["config"]["targets"] == "truth" and b["config"]["targets"] == "kinematic"
    with pytest.raises(ValueError, match="cannot start a egopose run"):
        train_policy(sample_refs[:1], tmp_path / "x.pt",
                     PPOConfig(**tiny, iterations=0, variant="egopose"), init_from=first)
    with pytest.raises(ValueError, match="targets must be one of"):
        PPOConfig(targets="vio")


def test_a_run_with_vio_in_the_state_starts_from_a_run_without(sample_refs, layout, tmp_path):
    """--init-from a policy whose state has no VIO part: the new inputs start with zero
    weights, so the first actions are the starting policy's, whatever VIO says."""
    tiny = dict(workers=0, samples_per_iter=256, epochs=1, minibatch=128, value_warmup_iters=0,
                env=EnvConfig(horizon=10), hidden=(16, 16), variant="ours_rfc")
    first = tmp_path / "plain.pt"
    train_policy(sample_refs[:1], first, PPOConfig(**tiny, iterations=1), log=lambda *_: None)
    second = tmp_path / "vio.pt"
    vio = EnvConfig(horizon=10, vio_head=True)
    train_policy(sample_refs[:1], second, PPOConfig(**{**tiny, "env": vio}, iterations=1),
                 log=lambda *_: None, init_from=first)
    a, b = pol.load(first, layout.joint_names), pol.load(second, layout.joint_names)
    la, lb = pol.obs_layout_from(a), pol.obs_layout_from(b)
    assert lb.dim == la.dim + 8 and lb.parts()["v"] == slice(la.dim, la.dim + 8)
    widened, fresh = run_state.widened(a, lb)
    assert fresh == slice(la.dim, lb.dim)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((5, lb.dim))
    old = pol.NumpyMLP(a["policy"])(obs[:, :la.dim])
    np.testing.assert_allclose(pol.NumpyMLP(widened["policy"])(obs), old, rtol=1e-6)
    # the run's statistics for the new values come from its samples, not the placeholders
    assert not np.allclose(b["obs_var"][la.dim:].numpy(), 1.0)
    with pytest.raises(ValueError, match="observation layout differs"):
        run_state.widened(b, la)  # a part cannot be dropped


def test_a_checkpoint_from_before_the_vio_part_starts_a_run_as_it_is(layout):
    """Layouts from before v_t have no vio_head key (the ours of 2026-12-15, in git history);
    they and a later layout without v_t (the retrained policy_ours.pt) start a run without v_t
    unchanged (fine-tuning does)."""
    ours = pol.load(pol.OURS_CHECKPOINT, layout.joint_names)
    old = dict(ours, obs_layout={k: v for k, v in ours["obs_layout"].items() if k != "vio_head"})
    assert pol.obs_layout_from(old) == pol.obs_layout_from(ours)
    assert ours["obs_layout"]["vio_head"] is False
    for payload in (old, ours):
        same, fresh = run_state.widened(payload, pol.obs_layout_from(payload))
        assert same is payload and fresh is None


def test_the_shipped_configs_nest_the_environment_and_the_optimiser(tmp_path):
    from ego_pose_ros.dynamics.finetune import FinetuneConfig

    config = Path(__file__).resolve().parents[2] / "config"
    for path in sorted(config.glob("train_policy*.yaml")):
        assert isinstance(PPOConfig.from_yaml(path).env, EnvConfig), path.name
    vio = PPOConfig.from_yaml(config / "train_policy_rfc_vio.yaml")
    assert (vio.env.vio_head, vio.env.kinematic_init_fraction, vio.env.horizon) == (True, 0.5, 90)
    assert vio.env.failsafe.max_tilt_deg == 20.0 and vio.samples_per_iter == 16384
    sharp = PPOConfig.from_yaml(config / "train_policy_rfc_vio_sharp.yaml")
    assert sharp.env.root_position_scale == 200.0 and vio.env.root_position_scale == 45.0
    assert dataclasses.replace(sharp, max_minutes=vio.max_minutes,
                               env=dataclasses.replace(sharp.env, root_position_scale=45.0)) == vio
    # the glutes run is the shipped default's with r_rq's K 200 and a longer budget
    head07 = PPOConfig.from_yaml(config / "train_policy_rfc_vio_box_head07.yaml")
    glutes = PPOConfig.from_yaml(config / "train_policy_rfc_vio_box_glutes.yaml")
    assert glutes.env.root_orientation_scale == 200.0 == 5 * head07.env.root_orientation_scale
    assert dataclasses.replace(glutes, max_minutes=head07.max_minutes, env=dataclasses.replace(
        glutes.env, root_orientation_scale=40.0)) == head07
    # the margin run is the glutes run on a floor with a 2 mm contact margin
    margin = PPOConfig.from_yaml(config / "train_policy_rfc_vio_box_glutes_margin.yaml")
    assert margin.env.floor_margin == 0.002 and glutes.env.floor_margin == 0.0
    assert dataclasses.replace(margin, env=dataclasses.replace(margin.env,
                                                               floor_margin=0.0)) == glutes
    # the smooth run is the margin run with the smoothness term
    from ego_pose_ros.dynamics.reward import K_JOINT_ACCEL
    smooth = PPOConfig.from_yaml(config / "train_policy_rfc_vio_box_glutes_margin_smooth.yaml")
    assert (smooth.env.smooth_weight, smooth.env.smooth_scale) == (0.2, K_JOINT_ACCEL)
    assert margin.env.smooth_weight == 0.0
    assert dataclasses.replace(smooth, env=dataclasses.replace(smooth.env,
                                                               smooth_weight=0.0)) == margin
    # the stale run is the smooth run with stalled targets in 30 % of its episodes
    stale = PPOConfig.from_yaml(
        config / "train_policy_rfc_vio_box_glutes_margin_smooth_stale.yaml")
    assert (stale.env.stale_target_fraction, stale.env.stale_target_s) == (0.3, (0.5, 2.5))
    assert dataclasses.replace(stale, env=dataclasses.replace(
        stale.env, stale_target_fraction=0.0, stale_target_s=(0.5, 2.0))) == smooth
    assert FinetuneConfig.from_yaml(config / "finetune.yaml") == FinetuneConfig()
    # the longer fine-tuning differs from the default in its optimiser's step, batch and
    # stopping rule only
    long = FinetuneConfig.from_yaml(config / "finetune_long.yaml")
    assert (long.ppo.policy_lr, long.ppo.max_minutes, long.ppo.samples_per_iter) == (1e-4, 5.0,
                                                                                     4096)
    assert dataclasses.replace(long, ppo=dataclasses.replace(
        long.ppo, policy_lr=2e-5, max_minutes=3.0, samples_per_iter=2048, minibatch=512,
        plateau_iters=10)) == FinetuneConfig()
    assert FinetuneConfig().ppo.env.horizon == 60
    bad = tmp_path / "bad.yaml"
    bad.write_text("env:\n  horizon: 10\n  failsafe:\n    tilt: 5.0\n")
    with pytest.raises(ValueError, match=r"bad.yaml: env: failsafe: unknown keys \['tilt'\]"):
        PPOConfig.from_yaml(bad)
    bad.write_text("env: 10\n")
    with pytest.raises(ValueError, match="bad.yaml: env: expected a mapping"):
        PPOConfig.from_yaml(bad)
