"""Test-time fine-tuning: the reward, the environment, a short run, the CLI."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros.dynamics import finetune as F
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics import targets
from ego_pose_ros.dynamics.config import EnvConfig

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"


def _window(frames: int) -> F.FinetuneConfig:
    """Fine-tuning with episode windows of ``frames`` control steps."""
    return F.FinetuneConfig(ppo=dataclasses.replace(F.FINETUNE_PPO,
                                                    env=EnvConfig(horizon=frames)))


@pytest.fixture(scope="module")
def target():
    return targets.build_target(SAMPLE)


def test_target_from_the_sensors(target, layout):
    T = target.num_frames
    assert target.kin_qpos.shape == (T, layout.nq) and target.phi.shape[0] == T
    assert target.vio_position.shape == (T, 3) and target.velocity_gap.shape == (T,)
    assert np.all(target.velocity_gap >= 0)
    lam = target.lam(0.1)
    assert np.all((lam > 0) & (lam <= 1))
    np.testing.assert_allclose(target.lam(0.0), 1.0)
    assert np.all(target.lam(1.0) <= lam)  # a larger scale trusts the regressor less
    assert [o["name"] for o in target.objects] == ["box"]
    box = target.tracks["box"]
    assert box.shape == (T, 4) and np.isfinite(box[-1]).all()  # the marker was seen


def test_target_survives_a_round_trip(target, tmp_path):
    target.save(tmp_path / "t.npz")
    back = targets.RecordingTarget.load(tmp_path / "t.npz")
    assert back.take_id == target.take_id and back.objects == target.objects
    np.testing.assert_array_equal(back.tracks["box"], target.tracks["box"])
    np.testing.assert_array_equal(back.velocity_gap, target.velocity_gap)


def test_weights_subsets_and_the_reward_formula(target, layout, pretrained):
    with pytest.raises(ValueError, match="head term"):
        F.FinetuneConfig(terms=("r_p_kin", "r_a"))
    w = F.FinetuneConfig(terms=("r_hp", "r_hq", "r_hv")).weights()
    assert sum(w.values()) == pytest.approx(1.0) and w["r_a"] == 0.0
    assert w["r_hp"] == pytest.approx(0.5)
    payload = pol.load(pretrained)
    assert F.FinetuneConfig().head_position_scale == 10.0  # the seed's
    config = F.FinetuneConfig(lambda_scale=0.5, head_position_scale=40.0)
    env = F.FinetuneEnv(target, layout, payload, config)
    obs, _ = env.reset(seed=0, options={"frame": 20})
    # the start puts the kinematic pose's camera where VIO is
    cam = env.sim.data.site_xpos[layout.head_camera_site]
    np.testing.assert_allclose(cam[:2], target.vio_position[20, :2], atol=1e-6)
    prior = env.prior_mean(obs)
    env.observe_policy_mean(prior)  # the pretrained mean itself: r_a = 1
    obs, r, _, _, info = env.step(prior)
    terms = info["reward_terms"]
    assert terms["r_a"] == pytest.approx(1.0)
    assert all(0 < terms[k] <= 1 for k in F.FT_TERMS)
    assert terms["head_error_m"] == pytest.approx(np.sqrt(-np.log(terms["r_hp"]) / 40))
    lam = np.exp(-0.5 * target.velocity_gap[21])
    assert info["lambda"] == pytest.approx(lam)
    expect = (0.3 * terms["r_hp"] + 0.2 * terms["r_hq"] + 0.1 * terms["r_hv"]
              + 0.2 * lam * terms["r_p_kin"] + 0.2 * (1 - lam) * terms["r_a"])
    assert r == pytest.approx(expect)
    # r_a is scored on the action taken, not on the mean it was drawn about (PPO's gradient
    # reaches a reward only through the action)
    prior = env.prior_mean(obs)
    env.observe_policy_mean(prior + 0.5)
    obs, _, _, _, info = env.step(prior)
    assert info["reward_terms"]["r_a"] == pytest.approx(1.0)
    prior = env.prior_mean(obs)
    env.observe_policy_mean(prior)
    _, _, _, _, info = env.step(prior + 0.5)
    assert info["reward_terms"]["r_a"] == pytest.approx(np.exp(-0.25 * layout.num_joints),
                                                        rel=1e-6)


def test_a_take_is_tuned_in_the_loop_that_scores_it(target, layout, pretrained):
    """A fine-tuning window from frame 0, driven by the policy's own mean, is the scored run
    of the take bit for bit, up to the first fall or fail-safe (where scoring resets and the
    window ends)."""
    from ego_pose_ros.dynamics.loop import run_take

    payload = pol.load(pretrained)
    T = target.num_frames
    env = F.FinetuneEnv(target, layout, payload, _window(T))
    obs, _ = env.reset(options={"frame": 30})  # a window before: the reset forgets it
    for _ in range(5):
        obs, *_ = env.step(env.prior_mean(obs) + 0.05)
    obs, _ = env.reset(options={"frame": 0})
    tuned, ended = [env.sim.qpos()], None
    for t in range(1, T):
        obs, _, terminated, truncated, info = env.step(env.prior_mean(obs))
        if terminated:
            ended = t
            break
        tuned.append(env.sim.qpos())
        if truncated:
            break
    scored, falls, resets = run_take(pol.PolicyRunner(payload, layout), target, target.tracks)
    assert len(tuned) > 10  # the comparison covers a real stretch of the take
    print(f"compared {len(tuned)} of {T} frames; the window ended at {ended}")
    np.testing.assert_array_equal(np.array(tuned), scored[:len(tuned)])
    if ended is not None:  # scoring reset the humanoid where the window ended
        assert falls + resets >= 1
    # the box entered both simulations at the frame the marker estimator first saw it
    assert "box" in env.sim.names


def test_windows_step_together(target, layout, pretrained):
    payload = pol.load(pretrained)
    env = F.FinetuneEnv(target, layout, payload, _window(5))
    venv = env.vectorised(3)
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (3, env.obs_layout.dim)
    ended = 0
    for _ in range(12):
        mean = env.prior_mean(obs)
        venv.observe_policy_mean(mean)
        obs, r, term, trunc, info = venv.step(mean)
        assert r.shape == (3,) and info["reward_terms"]["r_a"].shape == (3,)
        np.testing.assert_allclose(info["reward_terms"]["r_a"][~(term | trunc)], 1.0)
        for i in np.flatnonzero(~(term | trunc)):  # the batch's observations are each one's
            np.testing.assert_array_equal(obs[i], venv.envs[i].loop.observation())
        ended += int((term | trunc).sum())
    assert ended >= 3  # windows of 5 steps end and start again in the same step
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, env.action_space.shape[0])))
    # a window that runs into the take's last frame is truncated there
    T = target.num_frames
    obs, _ = env.reset(options={"frame": T - 3})
    done = False
    for _ in range(2):
        obs, _, term, trunc, info = env.step(env.prior_mean(obs))
        done = term or trunc
        if done:
            break
    assert done and info["frame"] <= T - 1


def test_the_stopping_rule():
    from ego_pose_ros.dynamics.ppo import plateaued

    rising = [{"reward": 0.1 * i} for i in range(8)]
    flat = [{"reward": 0.5 + 0.0001 * (i % 2)} for i in range(8)]
    assert not plateaued(rising, 3, 0.002) and plateaued(flat, 3, 0.002)
    assert not plateaued(flat[:5], 3, 0.002)  # too few iterations to tell
    assert not plateaued(flat, 0, 0.002)
    warm = [{"reward": 0.5, "policy_trained": False}] * 6 + flat[:2]
    assert not plateaued(warm, 3, 0.002)  # value-only iterations do not count


def test_lambda_distribution_on_the_samples(sample_data):
    out = targets.lambda_distribution(sample_data, "all", scales=(0.1, 17.0))
    rows = out["actions"]
    assert {"sit", "push", "avoid", "overall"} <= set(rows)
    overall = rows["overall"]
    assert overall["frames"] == sum(r["frames"] for a, r in rows.items() if a != "overall")
    median = overall["gap_quantiles"]["0.5"]
    k = overall["median_half_scale"]
    assert k == pytest.approx(np.log(2) / median)
    # a larger scale trusts the regressor on fewer frames
    assert overall["lambda"]["17.0"]["mean"] < overall["lambda"]["0.1"]["mean"]
    assert "k(median l=0.5)" in targets.format_lambda(out)


def test_the_check_against_vio_keeps_what_is_nearer_vio(target, layout, pretrained, tmp_path,
                                                        monkeypatch):
    """A tuned policy is kept only if, run over the whole recording, its head camera is nearer
    VIO and it is reset no more often; one that fails gets the starting weights back."""
    import torch

    from ego_pose_ros import checkpoint as ckpt

    assert F.vio_check({"head_error_m": 0.2, "resets": 1}, {"head_error_m": 0.1, "resets": 1})
    assert not F.vio_check({"head_error_m": 0.2, "resets": 1},
                           {"head_error_m": 0.1, "resets": 2})
    assert not F.vio_check({"head_error_m": 0.1, "resets": 1},
                           {"head_error_m": 0.1, "resets": 0})
    good = pol.load(pretrained)
    bad = {**good, "policy": dict(good["policy"])}
    last = max(k for k in bad["policy"] if k.endswith(".bias"))
    bad["policy"][last] = bad["policy"][last] + 0.6  # 0.6 rad on every hinge: it falls
    runs = {n: F.vio_run(p, target, layout) for n, p in (("good", good), ("bad", bad))}
    # resets put the head back on VIO, so a body that keeps falling can have the nearer head:
    # the check asks for both
    assert runs["bad"]["resets"] > runs["good"]["resets"] > 0
    out = tmp_path / "tuned.pt"
    ckpt.save(out, bad)
    check = F.accept_or_revert(out, good, target)
    assert not check["accepted"] and check == {"before": runs["good"], "after": runs["bad"],
                                               "accepted": False}
    kept = pol.load(out)
    for k, v in good["policy"].items():
        assert torch.equal(kept["policy"][k], v)
    assert F.accept_or_revert(out, good, target) == check  # checked once, then read back
    # a run that passes keeps its own weights
    monkeypatch.setattr(F, "vio_run", lambda p, *_: {
        "head_error_m": 0.05 if p is not good else 0.1, "resets": 0})
    out2 = tmp_path / "tuned2.pt"
    ckpt.save(out2, bad)
    assert F.accept_or_revert(out2, good, target)["accepted"]
    assert torch.equal(pol.load(out2)["policy"][last], bad["policy"][last])
