"""What a policy-training run carries from iteration to iteration and from one segment to
the next (dynamics/ppo.py): the running observation statistics, the checkpoint payload (its
networks, statistics and configs), how a run starts from another run's networks (with inputs
the other did not have), and the curves beside the checkpoint."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from ego_pose_ros.atomic import replacing
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.reward import TERMS
from ego_pose_ros.dynamics.rollout import END_REASONS


class RunningStats:
    """Mean and variance over every observation seen (parallel update of Chan et al.)."""

    def __init__(self, dim: int):
        self.mean, self.var, self.count = np.zeros(dim), np.ones(dim), 1e-4

    def update(self, x: np.ndarray) -> None:
        m, v, n = x.mean(0), x.var(0), len(x)
        delta, total = m - self.mean, self.count + n
        self.mean = self.mean + delta * n / total
        self.var = (self.var * self.count + v * n + delta ** 2 * self.count * n / total) / total
        self.count = total


def widened(payload: dict, obs_layout) -> tuple[dict, slice | None]:
    """A starting policy for a run whose observation layout is ``obs_layout``: the payload
    itself where the layouts agree; where the run's adds the VIO part v_t at the end (the
    starting policy's observation is a prefix), the payload with both networks' first layers
    given zero weights for the new values (the start behaves exactly as the starting policy)
    and placeholder statistics for them, and the slice of the new values."""
    have = {"vio_head": False, **payload["obs_layout"]}  # checkpoints from before v_t
    want = obs_layout.describe()
    if have == want:
        return payload, None
    same = {k: v for k, v in have.items() if k not in ("parts", "vio_head")} == \
        {k: v for k, v in want.items() if k not in ("parts", "vio_head")}
    old_dim = payload["obs_mean"].shape[0]
    if not (same and not have.get("vio_head") and want["vio_head"]
            and {k: v for k, v in want["parts"].items() if k != "v"} == have["parts"]
            and want["parts"]["v"][0] == old_dim):
        raise ValueError("the starting policy's observation layout differs from the "
                         "environment's (only adding the VIO part v_t is supported)")
    new = obs_layout.dim - old_dim
    out = dict(payload)
    for net in ("policy", "value"):
        weights = dict(payload[net])
        key = next(k for k in weights if k.endswith("0.weight"))
        w = weights[key]
        weights[key] = torch.cat([w, torch.zeros(w.shape[0], new, dtype=w.dtype)], dim=1)
        out[net] = weights
    out["obs_mean"] = torch.cat([payload["obs_mean"], torch.zeros(new,
                                                                  dtype=payload["obs_mean"].dtype)])
    out["obs_var"] = torch.cat([payload["obs_var"], torch.ones(new,
                                                               dtype=payload["obs_var"].dtype)])
    out["obs_layout"] = want
    return out, slice(old_dim, obs_layout.dim)


def numpy_weights(net: torch.nn.Module) -> dict:
    return {k: v.detach().numpy().copy() for k, v in net.mean.state_dict().items()}


def plain_values(d: dict) -> dict:
    """A dict of plain Python values (tuples as lists), as weights-only loading needs."""
    return {k: plain_values(v) if isinstance(v, dict) else list(v) if isinstance(v, tuple) else v
            for k, v in d.items()}


def make_payload(cfg, obs_layout, joint_names, policy_net, value_net, stats,
                 env_config: dict, extra: dict) -> dict:
    return {"format": pol.FORMAT, "version": pol.VERSION, "variant": cfg.variant,
            "obs_layout": obs_layout.describe(), "joint_names": list(joint_names),
            "hidden": list(cfg.hidden), "log_std": float(cfg.log_std),
            "policy": {f"mean.{k}": v for k, v in policy_net.mean.state_dict().items()},
            "value": value_net.state_dict(),
            "obs_mean": torch.tensor(stats.mean, dtype=torch.float64),
            "obs_var": torch.tensor(stats.var, dtype=torch.float64),
            "obs_count": float(stats.count), "obs_clip": float(cfg.obs_clip),
            "env_config": env_config,
            "config": plain_values(asdict(cfg)),
            **extra}


def load_networks(policy_net, value_net, payload: dict) -> None:
    """A checkpoint payload's networks into the run's (the policy's mean MLP, the value)."""
    policy_net.mean.load_state_dict({k.split(".", 1)[1]: v for k, v in payload["policy"].items()})
    value_net.load_state_dict(payload["value"])


def write_curves(history: list[dict], out: Path, names: tuple[str, ...] = TERMS) -> None:
    if not history:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    samples = np.cumsum([h["samples"] for h in history]) / 1e6
    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    ax[0].plot(samples, [h["reward"] for h in history])
    ax[0].set(xlabel="samples (M)", ylabel="mean reward per step", title="reward")
    ax[1].plot(samples, [h["episode_length"] or 0 for h in history])
    ax[1].set(xlabel="samples (M)", ylabel="control steps", title="episode length")
    for t in names:
        ax[2].plot(samples, [h[t] for h in history], label=t)
    ax[2].set(xlabel="samples (M)", title="reward terms")
    ax[2].legend()
    fig.tight_layout()
    path = Path(str(out.with_suffix("")) + ".curves.png")
    with replacing(path) as tmp:
        fig.savefig(tmp, dpi=80)
    plt.close(fig)


def log_row(it: int, batches: list[dict], names: tuple[str, ...], losses: dict,
             t_collect: float, seconds: float, minutes: float, train_pi: bool) -> dict:
    """One iteration of the training log: reward, episodes and how they ended, the reward
    terms, the losses, the speed."""
    episodes = [e for b in batches for e in b["episodes"]]
    terms = np.concatenate([b["terms"] for b in batches]).mean(0)
    rewards = np.concatenate([b["rew"] for b in batches])
    N = len(rewards)
    return {"iteration": it, "samples": N, "reward": float(np.mean(rewards)),
            "episode_return": float(np.mean([e[0] for e in episodes])) if episodes else None,
            "episode_length": float(np.mean([e[1] for e in episodes])) if episodes else None,
            "episodes": len(episodes), "falls": int(sum(e[2] for e in episodes)),
            "ends": {r: sum(e[3] == r for e in episodes) for r in END_REASONS},
            **{t: float(x) for t, x in zip(names, terms)}, **losses,
            "collect_s": t_collect, "iteration_s": seconds, "samples_per_s": N / t_collect,
            "wall_minutes": minutes, "policy_trained": bool(train_pi)}


def log_line(row: dict) -> str:
    return (f"it {row['iteration']:4d}  reward {row['reward']:.3f}  ep_len "
            f"{row['episode_length'] or 0:5.1f}  falls {row['falls']:3d}/{row['episodes']:3d}"
            f"  failsafe {row['ends']['failsafe']:3d}  lost {row['ends']['lost']:3d}"
            f"  v_loss {row['value_loss']:.4f}  clip {row['clip_fraction']:.3f}"
            f"  kl {row['approx_kl']:.4f}  {row['samples_per_s']:.0f} samples/s"
            f"  {row['wall_minutes']:.1f} min")


def write_log(out: Path, config: dict, history: list[dict], wall_seconds: float,
              stopped: str) -> None:
    """``<out>.train.json``: the run's config and its per-iteration log."""
    Path(str(out.with_suffix("")) + ".train.json").write_text(json.dumps(
        {"config": config, "history": history, "wall_seconds": wall_seconds,
         "stopped": stopped}, indent=1))
