"""Test-time fine-tuning: the reward, the environment, a short run, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros.dynamics import finetune as F
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.ppo import PPOConfig, train_policy

SAMPLE = Path(__file__).resolve().parents[1] / "bags" / "samples" / "take_0001"


@pytest.fixture(scope="module")
def pretrained(sample_refs, tmp_path_factory):
    out = tmp_path_factory.mktemp("ft") / "base.pt"
    cfg = PPOConfig(workers=0, samples_per_iter=256, iterations=1, epochs=1, minibatch=128,
                    value_warmup_iters=0, horizon=10, hidden=(32, 32))
    train_policy(sample_refs, out, cfg, log=lambda *_: None)
    return out


@pytest.fixture(scope="module")
def target():
    return F.build_target(SAMPLE)


def test_target_from_the_sensors(target, layout):
    T = target.num_frames
    assert target.kin_qpos.shape == (T, layout.nq) and target.phi.shape[0] == T
    assert target.vio_position.shape == (T, 3) and target.lam.shape == (T,)
    assert np.all((target.lam > 0) & (target.lam <= 1))
    assert [o["name"] for o in target.objects] == ["box"]  # the marker was seen


def test_weights_subsets_and_the_reward_formula(target, layout, pretrained):
    with pytest.raises(ValueError, match="head term"):
        F.FinetuneConfig(terms=("r_p_kin", "r_a"))
    w = F.FinetuneConfig(terms=("r_hp", "r_hq", "r_hv")).weights()
    assert sum(w.values()) == pytest.approx(1.0) and w["r_a"] == 0.0
    assert w["r_hp"] == pytest.approx(0.5)
    payload = pol.load(pretrained)
    env = F.FinetuneEnv(target, layout, payload, F.FinetuneConfig())
    obs, _ = env.reset(seed=0, options={"frame": 20})
    # the start puts the kinematic pose's camera where VIO is
    cam = env.sim.data.site_xpos[layout.head_camera_site]
    np.testing.assert_allclose(cam[:2], target.vio_position[20, :2], atol=1e-6)
    prior = env.prior(env.norm(obs.astype(float)))
    env.observe_policy_mean(prior)  # the pretrained mean itself: r_a = 1
    obs, r, _, _, info = env.step(prior)
    terms = info["reward_terms"]
    assert terms["r_a"] == pytest.approx(1.0)
    assert all(0 < terms[k] <= 1 for k in F.FT_TERMS)
    lam = target.lam[21]
    expect = (0.3 * terms["r_hp"] + 0.2 * terms["r_hq"] + 0.1 * terms["r_hv"]
              + 0.2 * lam * terms["r_p_kin"] + 0.2 * (1 - lam) * terms["r_a"])
    assert r == pytest.approx(expect)
    prior = env.prior(env.norm(obs.astype(float)))
    env.observe_policy_mean(prior + 0.5)
    _, _, _, _, info = env.step(prior)
    assert info["reward_terms"]["r_a"] == pytest.approx(np.exp(-0.25 * layout.num_joints),
                                                        rel=1e-6)


def test_finetune_cli_writes_a_policy_the_runner_takes(pretrained, tmp_path, layout):
    exe = Path(sys.executable).parent / "ego_pose"
    out = tmp_path / "ft.pt"
    cfg = tmp_path / "ft.yaml"
    cfg.write_text("samples_per_iter: 512\niterations: 2\nworkers: 1\nvalue_warmup_iters: 1\n")
    run = subprocess.run([str(exe), "finetune", "--bag", str(SAMPLE), "--policy",
                          str(pretrained), "--out", str(out), "--config", str(cfg), "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    assert summary["iterations"] == 2 and summary["take"] == "take_0001"
    payload = pol.load(out, layout.joint_names)
    assert payload["finetuned_on"] == str(SAMPLE)
    assert payload["env_config"] == pol.load(pretrained)["env_config"]
    runner = pol.PolicyRunner.from_checkpoint(out, layout)
    assert runner.variant == "ours"
    bad = subprocess.run([str(exe), "finetune", "--bag", str(tmp_path / "none"), "--policy",
                          str(pretrained), "--out", str(out)], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "error:" in bad.stderr
