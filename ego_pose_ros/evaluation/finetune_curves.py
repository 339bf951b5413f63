"""What the benchmark's fine-tunings cost and how they went: from each ablation take's
fine-tuning logs (OUT/finetuned/<take>/<variant>.train.json, dynamics/run_state.py), the
minutes, samples and iterations of each variant, and one figure per take (OUT/media/
<take>_finetune.png): the mean reward per step and the head camera's error against VIO per
iteration, a line per variant."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ego_pose_ros.atomic import replacing


def _log(out: Path, take: str, variant: str) -> dict | None:
    path = out / "finetuned" / take / f"{variant}.train.json"
    return json.loads(path.read_text()) if path.is_file() else None


def finetune_cost(out: Path, takes: list[str], variants: tuple[str, ...]) -> dict:
    """Per variant, over the takes that have its log: the mean minutes, samples and PPO
    iterations of one fine-tuning, the runs stopped by the plateau rule, the mean reward and
    head error of the first and the last iteration, and how many runs passed the check
    against VIO."""
    cost = {}
    for v in variants:
        logs = [lg for lg in (_log(out, t, v) for t in takes) if lg and lg["history"]]
        if not logs:
            continue

        def mean(f) -> float:
            return round(float(np.mean([f(lg) for lg in logs])), 4)

        cost[v] = {"takes": len(logs), "minutes": mean(lambda lg: lg["wall_seconds"] / 60),
                   "samples": mean(lambda lg: sum(h["samples"] for h in lg["history"])),
                   "iterations": mean(lambda lg: len(lg["history"])),
                   "plateau": sum(lg.get("stopped") == "plateau" for lg in logs),
                   "reward_first": mean(lambda lg: lg["history"][0]["reward"]),
                   "reward_last": mean(lambda lg: lg["history"][-1]["reward"]),
                   "head_error_m_first": mean(lambda lg: lg["history"][0]["head_error_m"]),
                   "head_error_m_last": mean(lambda lg: lg["history"][-1]["head_error_m"])}
        checks = [lg["vio_check"] for lg in logs if lg.get("vio_check")]
        if checks:  # runs made before the check have none
            cost[v] |= {"checked": len(checks), "accepted": sum(c["accepted"] for c in checks)}
    return cost


def write_curves(out: Path, take: str, variants: tuple[str, ...]) -> Path | None:
    """OUT/media/<take>_finetune.png from the take's logs (None when it has none)."""
    logs = {v: lg for v in variants if (lg := _log(out, take, v)) and lg["history"]}
    if not logs:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.6))
    for v, lg in logs.items():
        it = np.arange(1, len(lg["history"]) + 1)
        ax[0].plot(it, [h["reward"] for h in lg["history"]], label=v)
        ax[1].plot(it, [h["head_error_m"] for h in lg["history"]], label=v)
    ax[0].set(xlabel="PPO iteration", ylabel="mean reward per step",
              title=f"{take}: fine-tuning reward")
    ax[1].set(xlabel="PPO iteration", ylabel="m", title="head camera against VIO")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    path = out / "media" / f"{take}_finetune.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return path
