"""Training and data generation with worker processes: the same numbers as in one process,
and runs that learn."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from ego_pose_ros import checkpoint
from ego_pose_ros.checkpoint import CheckpointError
from ego_pose_ros.dataset import generate as G
from ego_pose_ros.dataset.reader import read_take
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.env import EgoPoseEnv
from ego_pose_ros.dynamics.ppo import PPOConfig
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.dynamics.train import train_policy
from ego_pose_ros.humanoid.model import cmu_dir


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


def test_tiny_ppo_run_raises_the_return(sample_refs, layout, tmp_path):
    refs = [TakeReference.load(p) for p in sample_refs[:1]]
    # one 10-step window of the sit take, so that 12k samples give a clear signal
    cfg = PPOConfig(variant="egopose", workers=2, samples_per_iter=1024, iterations=12,
                    epochs=4, minibatch=256, policy_lr=3e-4, value_warmup_iters=1,
                    env=EnvConfig(horizon=10, start_frames=(40,)), hidden=(64, 64),
                    checkpoint_every=100, seed=1)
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
                value_warmup_iters=1, env=EnvConfig(horizon=10), checkpoint_every=100)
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
                    value_warmup_iters=0, env=EnvConfig(horizon=10))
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
    checkpoint.save(tmp_path / "bad.pt", bad)
    with pytest.raises(CheckpointError, match="inputs"):
        pol.load(tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="cannot resume"):
        train_policy(sample_refs[:1], out, PPOConfig(**{**cfg.__dict__, "variant": "egopose"}),
                     resume=True, log=lambda *_: None)


def test_an_in_process_rollout_thread_collects_what_a_worker_process_does(sample_refs):
    import functools

    from ego_pose_ros.dynamics.rollout import WorkerPool, imitation_env
    from ego_pose_ros.dynamics.run_state import numpy_weights as _numpy_weights

    cfg = PPOConfig(variant="ours_rfc", hidden=(16, 16), wrench_log_std=-0.7)
    make_env = functools.partial(imitation_env, [str(sample_refs[0])], cfg.variant,
                                 cfg.env.to_dict(), "truth")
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


def test_two_workers_and_another_size_give_the_same_ground_truth(small_dataset, tmp_path, layout):
    out, manifest = small_dataset
    par = tmp_path / "par"
    G.generate(G.GenerateConfig(bvh_dir=str(cmu_dir()), out=str(par), takes=2, seed=11, workers=2,
                                width=192, height=144), progress=False)
    for k in range(2):
        a = read_take(out / f"take_000{k}", layout)
        b = read_take(par / f"take_000{k}", layout)
        np.testing.assert_array_equal(a.qpos, b.qpos)
        assert b.images.shape[1:] == (144, 192, 3) and b.camera["width"] == 192
