"""`ego_pose bench-scaling`: what the Ray backend costs on this machine and what it would give
on a larger one (docs/SCALING.md).

PPO on the shipped sample takes with the shipped policy's settings (config/train_policy_rfc_vio.yaml:
ours_rfc with VIO in its state, 8 environments per worker, the value and policy updates side
by side), a few iterations each of:

- the process pool (the default backend) with 1 and 2 rollout workers;
- Ray actors on a local Ray started with as many CPUs as workers (1 and 2).

Per run, over the iterations after the first (which includes starting the workers): the
median rollout rate (samples per second of collection, the transfer of the samples to the
learner included) and the median rate of whole iterations (collection plus the update of
both networks). The overhead of Ray is its rate against the pool's at the same worker count.

The projection to a node of C cores keeps the learner on one core as it is here and gives
the rollout the other C - 1: an iteration of S samples takes S / ((C - 1) r) to collect, at
the measured per-worker rollout rate r, plus S u to learn from, at the measured update time
per sample u; so samples per second = 1 / (1 / ((C - 1) r) + u). It assumes rollout workers
that scale linearly (each owns a core and shares nothing but the policy) and says what the
learner's update then limits.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ego_pose_ros import cluster
from ego_pose_ros.dynamics.ppo import PPOConfig
from ego_pose_ros.dynamics.reference import reference_paths
from ego_pose_ros.dynamics.train import train_policy
from ego_pose_ros.evaluation.bench import machine, samples_dir, shipped_config

CONFIG = "train_policy_rfc_vio.yaml"


def _rates(history: list[dict]) -> dict:
    later = history[1:]  # the first iteration includes starting the workers
    collect = float(np.median([h["samples_per_s"] for h in later]))
    whole = float(np.median([h["samples"] / h["iteration_s"] for h in later]))
    update = float(np.median([(h["iteration_s"] - h["collect_s"]) / h["samples"]
                              for h in later]))
    return {"rollout_samples_per_s": round(collect), "samples_per_s": round(whole),
            "update_us_per_sample": round(update * 1e6, 1)}


def project(per_worker_rollout: float, update_s_per_sample: float, cores: int) -> float:
    """Samples per second on ``cores`` cores: the learner on one, rollout on the rest."""
    return 1.0 / (1.0 / ((cores - 1) * per_worker_rollout) + update_s_per_sample)


def scaling(tmp: Path, iterations: int = 5, samples_per_iter: int = 8192,
            workers: tuple[int, ...] = (1, 2), log=print) -> dict:

    data = tmp / "samples"
    if not data.is_dir():
        shutil.copytree(samples_dir(), data)
    refs = reference_paths(data, None)
    shipped = PPOConfig.from_yaml(shipped_config(CONFIG))
    runs: dict[str, dict] = {}
    for backend in ("pool", "ray"):
        for w in workers:
            cfg = replace(shipped, workers=w, iterations=iterations, samples_per_iter=
                          samples_per_iter, checkpoint_every=1000, max_minutes=60.0,
                          value_warmup_iters=0)
            if backend == "ray":
                cluster.connect(cluster.LOCAL, num_cpus=w)
            t0 = time.perf_counter()
            try:
                summary = train_policy(refs, tmp / f"{backend}{w}.pt", cfg, log=lambda *_: None,
                                       ray=cluster.LOCAL if backend == "ray" else None)
            finally:
                if backend == "ray":
                    cluster.shutdown()
            runs[f"{backend}_{w}"] = {**_rates(summary["history"]), "workers": w,
                                      "wall_s": round(time.perf_counter() - t0, 1)}
            log(f"{backend} {w}: {runs[f'{backend}_{w}']}")
    top = max(workers)
    overhead = {f"workers_{w}": round(1.0 - runs[f"ray_{w}"]["samples_per_s"]
                                      / runs[f"pool_{w}"]["samples_per_s"], 3)
                for w in workers}
    one = runs["pool_1"]
    per_worker = one["rollout_samples_per_s"]
    update = one["update_us_per_sample"] * 1e-6
    return {"machine": machine(), "date": time.strftime("%Y-%m-%d"), "config": CONFIG,
            "iterations": iterations, "samples_per_iter": samples_per_iter, "runs": runs,
            "ray_overhead": overhead,
            "ray_speedup_1_to_2": round(runs[f"ray_{top}"]["samples_per_s"]
                                        / runs["ray_1"]["samples_per_s"], 2)
            if top > 1 else None,
            "projection": {"per_worker_rollout_samples_per_s": per_worker,
                           "update_us_per_sample": one["update_us_per_sample"],
                           **{f"cores_{c}_samples_per_s": round(project(per_worker, update, c))
                              for c in (2, 16, 64)},
                           "learner_bound_samples_per_s": round(1.0 / update)}}


def format_scaling(r: dict) -> str:
    m = r["machine"]
    lines = [f"machine: {m['cpu']}, {m['cores']} cores; {r['date']}; config/{r['config']}, "
             f"{r['iterations']} iterations of {r['samples_per_iter']} samples per run", "",
             "backend  workers  rollout samples/s  samples/s (with the update)  "
             "update us/sample"]
    for name, v in r["runs"].items():
        backend = name.split("_")[0]
        lines.append(f"{backend:8s} {v['workers']:7d}  {v['rollout_samples_per_s']:17d}  "
                     f"{v['samples_per_s']:27d}  {v['update_us_per_sample']:16.1f}")
    lines += ["", "Ray's overhead against the pool (share of samples/s lost): " + ", ".join(
        f"{k.replace('_', ' ')} {v:+.1%}" for k, v in r["ray_overhead"].items())]
    if r.get("ray_speedup_1_to_2"):
        lines.append(f"Ray with 2 CPUs against 1: {r['ray_speedup_1_to_2']}x samples/s")
    p = r["projection"]
    lines += ["", f"projection (the learner on one core, rollout on the others at "
                  f"{p['per_worker_rollout_samples_per_s']} samples/s each, update "
                  f"{p['update_us_per_sample']} us per sample):",
              "  " + ", ".join(f"{k.split('_')[1]} cores {v} samples/s" for k, v in p.items()
                               if k.startswith("cores_")),
              f"  the learner alone bounds it at {p['learner_bound_samples_per_s']} samples/s"]
    return "\n".join(lines)
