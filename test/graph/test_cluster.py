"""The Ray backend (ego_pose_ros/cluster.py) on a local Ray of 2 CPUs on loopback: PPO's
rollout workers as actors give the process pool's samples and networks bit for bit; evaluate
and generate give the local run's numbers and takes."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from ego_pose_ros import cluster
from ego_pose_ros.dataset import generate as G
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.ppo import PPOConfig
from ego_pose_ros.dynamics.train import train_policy
from ego_pose_ros.evaluation import benchmark as B
from ego_pose_ros.humanoid.model import cmu_dir

pytest.importorskip("ray")


@pytest.fixture(scope="module")
def local_ray():
    cluster.connect(cluster.LOCAL, num_cpus=2)
    yield
    cluster.shutdown()


def _tensors(payload: dict) -> dict:
    """What a run learned: the networks, both optimisers' states, the statistics."""
    out = {f"policy.{k}": v for k, v in payload["policy"].items()}
    out.update({f"value.{k}": v for k, v in payload["value"].items()})
    for name in ("opt_policy", "opt_value"):
        for i, state in payload[name]["state"].items():
            out.update({f"{name}.{i}.{k}": v for k, v in state.items()
                        if isinstance(v, torch.Tensor)})
    out["obs_mean"], out["obs_var"] = payload["obs_mean"], payload["obs_var"]
    return out


def test_ray_rollout_workers_give_the_process_pool_s_run_bit_for_bit(local_ray, sample_refs,
                                                                    layout, tmp_path):
    cfg = PPOConfig(variant="ours_rfc", workers=2, envs_per_worker=2, samples_per_iter=256,
                    iterations=2, epochs=1, minibatch=128, value_warmup_iters=1,
                    env=EnvConfig(horizon=10), hidden=(32, 32), threads=1)
    runs = {}
    for backend in ("pool", "ray"):
        out = tmp_path / f"{backend}.pt"
        train_policy(sample_refs[:2], out, cfg, log=lambda *_: None,
                     ray=cluster.LOCAL if backend == "ray" else None)
        runs[backend] = pol.load(out, layout.joint_names)
    a, b = _tensors(runs["pool"]), _tensors(runs["ray"])
    assert a.keys() == b.keys() and len(a) > 10
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert runs["pool"]["iteration"] == runs["ray"]["iteration"] == 2
    assert runs["pool"]["samples"] == runs["ray"]["samples"] == 512


def test_evaluate_scores_a_take_on_ray_as_it_does_here(local_ray, sample_data, tmp_path):
    config = B.BenchmarkConfig(split="all", takes=1, finetune_enabled=False, media=False)
    here = B.evaluate_benchmark(sample_data, tmp_path / "here", config, log=lambda *_: None)
    there = B.evaluate_benchmark(sample_data, tmp_path / "ray", config, log=lambda *_: None,
                                 ray=cluster.LOCAL, ray_workers=1)
    assert here["per_take"] == there["per_take"] and len(there["per_take"]) == 1
    assert there["ours"] == here["ours"] and (tmp_path / "ray" / "takes").is_dir()


def _digests(folder: Path) -> dict[str, str]:
    """Every file of every take (not the manifest, whose timings differ, nor the caches other
    tests leave beside the takes)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.glob("take_*/**/*")) if p.is_file()}


def test_generate_makes_the_same_takes_on_ray(local_ray, small_dataset, tmp_path):
    """The session's four generated takes (seed 11), made again on two Ray actors."""
    here, manifest = small_dataset
    again = G.generate(G.GenerateConfig(bvh_dir=str(cmu_dir()), out=str(tmp_path / "ray"),
                                        takes=4, seed=11, workers=2, ray=cluster.LOCAL),
                       progress=False)
    assert [t["id"] for t in again["takes"]] == [t["id"] for t in manifest["takes"]]
    a, b = _digests(here), _digests(tmp_path / "ray")
    assert a == b and len(a) >= 8


def test_the_projection_and_the_report():
    from ego_pose_ros.evaluation import scaling as S

    history = [{"samples": 1000, "samples_per_s": 10.0, "iteration_s": 900.0,
                "collect_s": 100.0}] + [
        {"samples": 1000, "samples_per_s": 1000.0, "iteration_s": 1.5, "collect_s": 1.0}] * 3
    rates = S._rates(history)  # the first iteration (starting the workers) is left out
    assert rates == {"rollout_samples_per_s": 1000, "samples_per_s": 667,
                     "update_us_per_sample": 500.0}
    # 63 rollout cores at 1000 samples/s each, 0.5 ms of update per sample
    assert S.project(1000.0, 5e-4, 64) == pytest.approx(1 / (1 / 63000 + 5e-4))
    assert S.project(1000.0, 0.0, 2) == pytest.approx(1000.0)


def test_without_ray_installed_the_flag_says_what_is_missing(tmp_path):
    """A machine without the optional dependency: --ray is refused with the install command
    (exit 2), and the local default needs no Ray."""
    code = ("import sys, builtins; real = builtins.__import__\n"
            "def no_ray(name, *a, **k):\n"
            "    if name == 'ray' or name.startswith('ray.'):\n"
            "        raise ImportError('no ray')\n"
            "    return real(name, *a, **k)\n"
            "builtins.__import__ = no_ray\n"
            "from ego_pose_ros.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    run = subprocess.run([sys.executable, "-c", code, "generate", "--bvh-dir", str(cmu_dir()),
                          "--out", str(tmp_path / "o"), "--takes", "1", "--seed", "1", "--ray",
                          "--quiet"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2, run.stderr
    assert "pip install 'ray==2.40.0'" in run.stderr
    assert not (tmp_path / "o" / "take_0000").exists()


def test_more_workers_than_the_cluster_s_cpus_is_refused_not_a_hang(local_ray, sample_refs,
                                                                   tmp_path):
    cfg = PPOConfig(workers=3, samples_per_iter=64, iterations=1, hidden=(8,))
    with pytest.raises(cluster.RayError, match="3 Ray actors of 1 CPUs need 3 CPUs, the "
                                               "cluster has 2"):
        train_policy(sample_refs[:1], tmp_path / "x.pt", cfg, log=lambda *_: None,
                     ray=cluster.LOCAL)
    with pytest.raises(cluster.RayError, match="of 4 CPUs need 4 CPUs"):
        list(cluster.actor_map(str, (), lambda s, i: i, [1, 2], address=cluster.LOCAL, cpus=4))
