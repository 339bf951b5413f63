"""PPO: GAE against a hand-computed case, a tiny run that learns, checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics import ppo
from ego_pose_ros.dynamics.env import EgoPoseEnv, EnvConfig
from ego_pose_ros.dynamics.ppo import PPOConfig, RunningStats, gae, train_policy
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.kinematic.checkpoint import CheckpointError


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


def _mean_return(payload, refs, layout, windows) -> float:
    runner_net = pol.NumpyMLP(payload["policy"])
    norm = pol.Normaliser(payload["obs_mean"].numpy(), payload["obs_var"].numpy())
    config = dataclasses.replace(EnvConfig.from_dict(payload["env_config"]), horizon=10)
    env = EgoPoseEnv(refs, layout, payload["variant"], config)
    total = 0.0
    for take, frame in windows:
        obs, _ = env.reset(options={"take": take, "frame": frame})
        for _ in range(10):
            obs, r, term, trunc, _ = env.step(runner_net(norm(obs.astype(float))))
            total += r
            if term or trunc:
                break
    return total / len(windows)


def test_normalising_in_place_gives_the_same_numbers():
    rng = np.random.default_rng(3)
    norm = pol.Normaliser(rng.normal(size=7), rng.uniform(0.01, 4.0, 7), clip=2.0)
    obs = rng.normal(scale=5.0, size=(50, 7))
    expected = norm(obs)
    work = obs.copy()
    assert norm.apply_(work) is work
    np.testing.assert_array_equal(work, expected)
    assert np.abs(expected).max() == 2.0  # some were clipped


def test_tiny_ppo_run_raises_the_return(sample_refs, layout, tmp_path):
    refs = [TakeReference.load(p) for p in sample_refs[:1]]
    # one 10-step window of the sit take, so that 12k samples give a clear signal
    cfg = PPOConfig(variant="egopose", workers=2, samples_per_iter=1024, iterations=12,
                    epochs=4, minibatch=256, policy_lr=3e-4, value_warmup_iters=1, horizon=10,
                    start_frames=(40,), hidden=(64, 64), checkpoint_every=100, seed=1)
    out = tmp_path / "tiny.pt"
    summary = train_policy(sample_refs[:1], out, cfg, log=lambda *_: None)
    assert summary["iterations"] == 12
    assert (tmp_path / "tiny.curves.png").is_file() and (tmp_path / "tiny.train.json").is_file()
    # the first iteration trains the value alone (no policy step: no KL); the others move the
    # policy a little, and the clip keeps it close
    kls = [h["approx_kl"] for h in summary["history"]]
    assert kls[0] == 0.0 and all(0.0 < k < 0.5 for k in kls[1:]), kls
    trained = pol.load(out, layout.joint_names)
    # EgoPose's action is centred on the mean true pose of its training takes (a_ref)
    mean = layout.joint_angles(refs[0].gt_qpos).mean(axis=0)
    np.testing.assert_allclose(trained["env_config"]["action_ref"], mean)
    untrained = dict(trained, policy={k: torch.zeros_like(v) if k.endswith(
        ("4.weight", "4.bias")) else v for k, v in trained["policy"].items()})
    before = _mean_return(untrained, refs, layout, [(0, 40)])
    after = _mean_return(trained, refs, layout, [(0, 40)])
    assert after > before + 0.25, (before, after)
    # resume continues the count within the same budget
    cfg2 = PPOConfig(**{**cfg.__dict__, "iterations": 13})
    assert train_policy(sample_refs[:1], out, cfg2, resume=True,
                        log=lambda *_: None)["iterations"] == 13
    assert pol.load(out)["iteration"] == 13


def test_the_parallel_update_trains_the_networks_of_one_thread(sample_refs, tmp_path):
    """Value and policy updates side by side give the networks, optimiser states and losses
    of the one-thread update, bit for bit (the first iteration trains the value only)."""
    base = dict(workers=1, samples_per_iter=512, iterations=2, epochs=2, minibatch=128,
                value_warmup_iters=1, horizon=10, checkpoint_every=100)
    runs = {}
    for name, extra in (("one", dict(threads=1)), ("side", dict(threads=1, parallel_update=True))):
        out = tmp_path / f"{name}.pt"
        runs[name] = (train_policy(sample_refs[:1], out, PPOConfig(**base, **extra),
                                   log=lambda *_: None)["history"], pol.load(out))
    (h1, p1), (h2, p2) = runs["one"], runs["side"]
    for net in ("policy", "value"):
        for key, value in p1[net].items():
            assert torch.equal(value, p2[net][key]), (net, key)
    for opt in ("opt_policy", "opt_value"):
        for k, state in p1[opt]["state"].items():
            assert all(torch.equal(v, p2[opt]["state"][k][n]) for n, v in state.items())
    assert [(r["value_loss"], r["policy_loss"], r["clip_fraction"]) for r in h1] == \
        [(r["value_loss"], r["policy_loss"], r["clip_fraction"]) for r in h2]
    assert h1[1]["policy_loss"] != 0.0


def test_checkpoint_round_trip_and_clear_errors(sample_refs, layout, tmp_path):
    cfg = PPOConfig(workers=1, samples_per_iter=256, iterations=1, epochs=1, minibatch=128,
                    value_warmup_iters=0, horizon=10)
    out = tmp_path / "one.pt"
    train_policy(sample_refs[:1], out, cfg, log=lambda *_: None)
    payload = pol.load(out, layout.joint_names)
    net = pol.PolicyNet(payload["obs_mean"].shape[0], layout.num_joints, tuple(payload["hidden"]))
    net.mean.load_state_dict({k.split(".", 1)[1]: v for k, v in payload["policy"].items()})
    x = np.random.default_rng(0).normal(size=(3, payload["obs_mean"].shape[0]))
    np.testing.assert_allclose(pol.NumpyMLP(payload["policy"])(x),
                               net(torch.tensor(x, dtype=torch.float32)).detach().numpy(),
                               atol=1e-4)
    with pytest.raises(CheckpointError, match="wrong joint layout"):
        pol.load(out, layout.joint_names[:-1])
    from ego_pose_ros.kinematic.infer import DEFAULT_CHECKPOINT

    with pytest.raises(CheckpointError, match="expected a ego_pose_ros/policy checkpoint"):
        pol.load(DEFAULT_CHECKPOINT)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="not a readable"):
        pol.load(junk)
    bad = dict(payload, obs_mean=payload["obs_mean"][:-1])
    pol.save(tmp_path / "bad.pt", bad)
    with pytest.raises(CheckpointError, match="inputs"):
        pol.load(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="cannot resume"):
        train_policy(sample_refs[:1], out, PPOConfig(**{**cfg.__dict__, "variant": "egopose"}),
                     resume=True, log=lambda *_: None)


def test_policy_training_can_leave_the_held_out_subjects_out(sample_data, sample_refs):
    from ego_pose_ros.dynamics.reference import reference_paths

    refs = reference_paths(sample_data, "train", split_key="cross_subject_split")
    assert [p.stem for p in refs] == ["take_0000", "take_0001"]  # take_0002's subject: test
    assert PPOConfig(split_key="cross_subject_split").split_key == "cross_subject_split"
    with pytest.raises(ValueError, match="split_key must be one of"):
        PPOConfig(split_key="subjects")


def test_the_cross_subject_configs_hold_the_subjects_out():
    from pathlib import Path

    from ego_pose_ros.kinematic.train import TrainConfig

    config = Path(__file__).resolve().parents[1] / "config"
    for name, variant in (("train_policy_cross_subject.yaml", "ours"),
                          ("train_policy_egopose_cross_subject.yaml", "egopose")):
        cfg = PPOConfig.from_yaml(config / name)
        assert (cfg.split_key, cfg.variant) == ("cross_subject_split", variant)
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


def test_an_in_process_rollout_thread_collects_what_a_worker_process_does(sample_refs):
    import functools

    from ego_pose_ros.dynamics.ppo import _numpy_weights
    from ego_pose_ros.dynamics.rollout import WorkerPool, imitation_env

    cfg = PPOConfig(variant="ours_rfc", hidden=(16, 16), wrench_log_std=-0.7)
    make_env = functools.partial(imitation_env, [str(sample_refs[0])], cfg.variant,
                                 cfg.env_config().to_dict(), "truth")
    probe = make_env()
    A = probe.action_space.shape[0]
    log_std = cfg.log_stds(A, probe.layout.num_joints)
    assert log_std[0] == -2.3 and log_std[-1] == -0.7 and len(log_std) == A
    torch.manual_seed(0)
    weights = _numpy_weights(pol.PolicyNet(probe.obs_layout.dim, A, (16, 16)))
    mean, var = np.zeros(probe.obs_layout.dim), np.ones(probe.obs_layout.dim)
    batches = {}
    for workers in (0, 1):
        pool = WorkerPool(make_env, workers, seed=3, envs_per_worker=2)
        try:
            batches[workers] = pool.collect(weights, mean, var, 5.0, log_std, 64)[0]
        finally:
            pool.close()
    for key in ("obs", "act", "rew", "end"):
        np.testing.assert_allclose(batches[0][key], batches[1][key], rtol=1e-5, atol=1e-6)
    # the force shares explore at their own scale, the hinges at theirs
    spread = batches[0]["act"].std(axis=0)
    assert spread[-6:].min() > 2.5 * spread[:-6].max()  # std 0.50 against 0.10


def test_a_run_starts_from_another_runs_networks(sample_refs, layout, tmp_path):
    tiny = dict(workers=0, samples_per_iter=256, epochs=1, minibatch=128, value_warmup_iters=0,
                horizon=10, hidden=(16, 16))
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
                horizon=10, hidden=(16, 16), variant="ours_rfc")
    first = tmp_path / "plain.pt"
    train_policy(sample_refs[:1], first, PPOConfig(**tiny, iterations=1), log=lambda *_: None)
    second = tmp_path / "vio.pt"
    train_policy(sample_refs[:1], second, PPOConfig(**tiny, iterations=1, vio_head=True),
                 log=lambda *_: None, init_from=first)
    a, b = pol.load(first, layout.joint_names), pol.load(second, layout.joint_names)
    la, lb = pol.obs_layout_from(a), pol.obs_layout_from(b)
    assert lb.dim == la.dim + 8 and lb.parts()["v"] == slice(la.dim, la.dim + 8)
    widened, fresh = ppo.widened(a, lb)
    assert fresh == slice(la.dim, lb.dim)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((5, lb.dim))
    old = pol.NumpyMLP(a["policy"])(obs[:, :la.dim])
    np.testing.assert_allclose(pol.NumpyMLP(widened["policy"])(obs), old, rtol=1e-6)
    # the run's statistics for the new values come from its samples, not the placeholders
    assert not np.allclose(b["obs_var"][la.dim:].numpy(), 1.0)
    with pytest.raises(ValueError, match="observation layout differs"):
        ppo.widened(b, la)  # a part cannot be dropped


def test_a_checkpoint_from_before_the_vio_part_starts_a_run_as_it_is(layout):
    """The shipped policies' layouts have no vio_head key: they start a run without v_t
    unchanged (fine-tuning does)."""
    payload = pol.load(pol.OURS_CHECKPOINT, layout.joint_names)
    assert "vio_head" not in payload["obs_layout"]
    same, fresh = ppo.widened(payload, pol.obs_layout_from(payload))
    assert same is payload and fresh is None
