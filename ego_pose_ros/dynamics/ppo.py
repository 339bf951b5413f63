"""`ego_pose train-policy`: PPO for the physics policy (ours, or the EgoPose baseline).

Per iteration, ``workers`` processes (dynamics/rollout.py; or Ray actors with ``--ray``:
ego_pose_ros/cluster.py) each collect ``samples_per_iter / workers`` control steps
with the current policy (Gaussian, fixed log std, the mean evaluated with numpy), stepping
``envs_per_worker`` environments together (EgoPoseVectorEnv), and send back observations,
actions, rewards and flags, each environment's steps contiguous. The
main process then computes the values, generalised advantage estimates (which bootstrap
through a truncation, and stop at a termination), and runs ``epochs`` passes of the clipped
surrogate objective over minibatches, with a separate value loss and optimiser. Observations
are normalised by running statistics (kept in the checkpoint); the workers use the statistics
of the start of the iteration.

The checkpoint (atomic) is written every ``checkpoint_every`` iterations and at the end;
``--resume`` continues from it, within the same total budget (``max_minutes`` of wall time and
``iterations``, counted over all runs). Curves of reward, episode length and the five terms go
to ``<out>.curves.png``, and the per-iteration log to ``<out>.train.json``.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import platform
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from ego_pose_ros.atomic import replacing
from ego_pose_ros.configfile import from_yaml
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.env import EnvConfig
from ego_pose_ros.dynamics.failsafe import FailSafe
from ego_pose_ros.dynamics.reference import TARGETS, TakeReference
from ego_pose_ros.dynamics.reward import TERMS
from ego_pose_ros.dynamics.rollout import END_REASONS, RayWorkerPool, WorkerPool, imitation_env


@dataclass(frozen=True)
class PPOConfig:
    variant: str = "ours"
    """ours: residual on the kinematic pose, with objects and the kinematic target in the state;
    egopose: the action is the PD target, the state is the humanoid and phi only; ours_rfc:
    ours plus a residual force and torque on the root (dynamics/action.py)."""
    seed: int = 0
    """Seeds torch, the workers' environments and their action noise."""
    workers: int = 2
    """Rollout processes (0: one rollout thread in this process, for tiny runs)."""
    envs_per_worker: int = 8
    """Environments each worker steps together, their observations and rewards computed in
    one numpy pass (EgoPoseVectorEnv): 1 steps one environment at a time, as before this
    option existed."""
    samples_per_iter: int = 4096
    """Control steps collected per iteration, over all workers."""
    iterations: int = 1000
    """Upper bound on iterations, over all resumed runs."""
    max_minutes: float = 60.0
    """Wall-clock budget in minutes, over all resumed runs together."""
    epochs: int = 10
    """Passes over an iteration's samples."""
    minibatch: int = 512
    gamma: float = 0.95
    lam: float = 0.95
    """GAE lambda."""
    clip: float = 0.2
    """PPO ratio clip."""
    policy_lr: float = 5e-5
    value_lr: float = 3e-4
    max_grad_norm: float = 1.0
    log_std: float = -2.3
    """Fixed log standard deviation of every hinge's action (std 0.10 rad)."""
    wrench_log_std: float | None = None
    """ours_rfc: fixed log standard deviation of the six root force and torque shares (None:
    ``log_std``). At -2.3 the exploration is 10 N and 5 N m, too little to find that the
    force helps (the first ours_rfc segment used 5 N of its 100)."""
    targets: str = "kinematic"
    """What the policy tracks in training: ``kinematic`` (the regressor's VIO-placed poses,
    the method) or ``truth`` (the ground truth: an imitation run, which says whether the
    controller can perform the motion at all, and a start for the kinematic run)."""
    hidden: tuple = (300, 200)
    """Hidden widths of both MLPs."""
    obs_clip: float = 5.0
    """Normalised observations are clipped to +-obs_clip."""
    value_warmup_iters: int = 2
    """Iterations at the start that train the value function only."""
    horizon: int = 90
    """Control steps per episode window."""
    max_root_error_m: float = 0.5
    """Episode ends when the root strays farther than this from the truth."""
    start_frames: tuple = ()
    """Start episodes at these frames only (empty: reference state initialisation anywhere)."""
    kinematic_init_fraction: float = 0.0
    """Share of episodes started from the kinematic pose (the test-time reset) instead of the
    ground truth (EnvConfig)."""
    root_target: bool = True
    """The kinematic root relative to the simulated one in the state (ObservationLayout)."""
    vio_head: bool = False
    """The VIO camera against the simulated head camera in the state (ObservationLayout,
    v_t)."""
    failsafe_tilt_deg: float = 20.0
    """Episode ends when the root tilt is this far from the kinematic pose's (FailSafe)."""
    failsafe_head_m: float = 0.5
    """Episode ends when the head camera is this far from the VIO camera (FailSafe)."""
    checkpoint_every: int = 10
    threads: int = 2
    """torch CPU threads of the main process (its update), without ``parallel_update``."""
    parallel_update: bool = False
    """Run the value and the policy updates of an iteration side by side on two threads,
    torch on one thread in each. They share nothing but the samples, so this gives the same
    networks, bit for bit, as ``threads: 1``, in about half its update time on two cores and
    two thirds of ``threads: 2``'s (docs/PERFORMANCE.md). Not the same bits as ``threads: 2``,
    whose matrix products split their sums differently."""
    plateau_iters: int = 0
    """Stop when the mean reward per step of the last ``plateau_iters`` iterations is no more
    than ``plateau_tol`` above that of the ``plateau_iters`` before them (0: no such rule;
    the budget alone ends the run): fine-tuning's convergence test."""
    plateau_tol: float = 0.002
    split_key: str = "split"
    """The manifest's split whose train takes `ego_pose train-policy` trains on: ``split`` or
    ``cross_subject_split`` (the held-out subjects are never seen)."""

    def __post_init__(self):
        from ego_pose_ros.dataset.reader import check_split_key

        check_split_key(self.split_key)
        if self.targets not in TARGETS:
            raise ValueError(f"targets must be one of {TARGETS}, found {self.targets!r}")
        if self.envs_per_worker < 1:
            raise ValueError(f"envs_per_worker must be >= 1, found {self.envs_per_worker}")
        if self.plateau_iters < 0:
            raise ValueError(f"plateau_iters must be >= 0, found {self.plateau_iters}")

    @classmethod
    def from_yaml(cls, path: str | Path) -> "PPOConfig":
        return from_yaml(cls, path)

    def log_stds(self, action_dim: int, num_joints: int) -> np.ndarray:
        """(action_dim,) the fixed log standard deviation of each action value."""
        out = np.full(action_dim, float(self.log_std))
        if self.wrench_log_std is not None:
            out[num_joints:] = float(self.wrench_log_std)
        return out

    def env_config(self) -> EnvConfig:
        return EnvConfig(horizon=self.horizon, max_root_error_m=self.max_root_error_m,
                         start_frames=tuple(self.start_frames),
                         kinematic_init_fraction=self.kinematic_init_fraction,
                         root_target=self.root_target, vio_head=self.vio_head,
                         failsafe=FailSafe(self.failsafe_tilt_deg, self.failsafe_head_m))


def gae(rewards: np.ndarray, values: np.ndarray, next_values: np.ndarray,
        terminated: np.ndarray, ends: np.ndarray, gamma: float, lam: float):
    """Advantages and returns of one worker's segment, in time order.

    ``next_values[t]`` is V(s_{t+1}) of the state the step led to (the last state of an
    episode that was truncated, not the first of the next one); ``terminated[t]`` zeroes it;
    ``ends[t]`` (terminated, truncated, or the segment's last step) stops the recursion.
    """
    adv = np.zeros(len(rewards))
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        delta = rewards[t] + gamma * next_values[t] * (1.0 - terminated[t]) - values[t]
        running = delta + gamma * lam * (1.0 - ends[t]) * running
        adv[t] = running
    return adv, adv + values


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


# -- training --------------------------------------------------------------------------------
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


def plateaued(history: list[dict], window: int, tol: float) -> bool:
    """The stopping rule of ``plateau_iters``: the mean reward per step of the last
    ``window`` policy-training iterations at most ``tol`` above the ``window`` before."""
    rewards = [h["reward"] for h in history if h.get("policy_trained", True)]
    if window <= 0 or len(rewards) < 2 * window:
        return False
    return float(np.mean(rewards[-window:])) - float(np.mean(rewards[-2 * window:-window])) \
        <= tol


def _numpy_weights(net: torch.nn.Module) -> dict:
    return {k: v.detach().numpy().copy() for k, v in net.mean.state_dict().items()}


def _plain(d: dict) -> dict:
    """A dict of plain Python values (tuples as lists), as weights-only loading needs."""
    return {k: _plain(v) if isinstance(v, dict) else list(v) if isinstance(v, tuple) else v
            for k, v in d.items()}


def make_payload(cfg: PPOConfig, obs_layout, joint_names, policy_net, value_net, stats,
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
            "config": _plain(asdict(cfg)),
            **extra}


def _value_update(value_net, opt_v, obs, ret, minibatches, max_grad_norm: float) -> float:
    """One iteration's value-function steps; the sum of their losses."""
    total = 0.0
    for idx in minibatches:
        v_loss = ((value_net(obs[idx]) - ret[idx]) ** 2).mean()
        opt_v.zero_grad()
        v_loss.backward()
        torch.nn.utils.clip_grad_norm_(value_net.parameters(), max_grad_norm)
        opt_v.step()
        total += float(v_loss.detach())
    return total


def log_prob(act: torch.Tensor, mean: torch.Tensor, inv_var: torch.Tensor) -> torch.Tensor:
    """The Gaussian policy's log-probability of actions, up to the constant that the ratio
    of two of them cancels (the standard deviation is fixed)."""
    return -0.5 * (inv_var * (act - mean) ** 2).sum(1)


def _load_networks(policy_net, value_net, payload: dict) -> None:
    """A checkpoint payload's networks into the run's (the policy's mean MLP, the value)."""
    policy_net.mean.load_state_dict({k.split(".", 1)[1]: v for k, v in payload["policy"].items()})
    value_net.load_state_dict(payload["value"])


def _policy_update(policy_net, opt_pi, obs, act, adv, old_logp, minibatches, inv_var,
                   cfg: PPOConfig) -> tuple[float, float, float]:
    """One iteration's clipped-surrogate steps; the sums of their losses, clip fractions and
    approximate KL divergences from the policy that collected the samples (the estimator
    E[(r - 1) - log r] of the ratio r, always >= 0; read, not optimised)."""
    loss_sum, clip_frac, kl_sum = 0.0, 0.0, 0.0
    for idx in minibatches:
        logp = log_prob(act[idx], policy_net(obs[idx]), inv_var)
        ratio = torch.exp(logp - old_logp[idx])
        surr = torch.min(ratio * adv[idx], ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * adv[idx])
        pi_loss = -surr.mean()
        opt_pi.zero_grad()
        pi_loss.backward()
        torch.nn.utils.clip_grad_norm_(policy_net.parameters(), cfg.max_grad_norm)
        opt_pi.step()
        loss_sum += float(pi_loss.detach())
        with torch.no_grad():
            clip_frac += float(((ratio - 1).abs() > cfg.clip).float().mean())
            kl_sum += float(((ratio - 1) - (logp - old_logp[idx])).mean())
    return loss_sum, clip_frac, kl_sum


def train_policy(ref_paths: list[Path], out: str | Path, cfg: PPOConfig, resume: bool = False,
                 log=print, meta: dict | None = None,
                 init_from: str | Path | None = None, ray: str | None = None) -> dict:
    """Imitation training (stage 2) over the take references ``ref_paths``. The EgoPose
    baseline's action is centred on the mean true pose of these takes (its a_ref).
    ``init_from``: a checkpoint of the same variant and state whose networks and observation
    statistics a new run starts from (the kinematic run after an imitation run). ``ray``:
    see :func:`train_ppo`."""
    env_config = cfg.env_config()
    if cfg.variant == "egopose":
        env_config = dataclasses.replace(env_config, action_ref=tuple(
            float(v) for v in mean_joint_angles(ref_paths)))
    make_env = functools.partial(imitation_env, [str(r) for r in ref_paths], cfg.variant,
                                 env_config.to_dict(), cfg.targets)
    start_from = None
    if init_from is not None:
        from ego_pose_ros.humanoid.layout import JointLayout
        from ego_pose_ros.humanoid.model import load_model

        start_from = pol.load(init_from, JointLayout.from_model(load_model()).joint_names)
        if start_from["variant"] != cfg.variant:
            raise ValueError(f"{init_from}: a {start_from['variant']} checkpoint cannot start "
                             f"a {cfg.variant} run")
        meta = {**(meta or {}), "init_from": str(init_from)}
    return train_ppo(make_env, out, cfg, _plain(env_config.to_dict()), resume, log, meta,
                     start_from, ray)


def mean_joint_angles(ref_paths: list[Path]) -> np.ndarray:
    """(J,) the mean true hinge angles over every frame of the takes."""
    from ego_pose_ros.humanoid.layout import JointLayout
    from ego_pose_ros.humanoid.model import load_model

    layout = JointLayout.from_model(load_model())
    total, frames = np.zeros(layout.num_joints), 0
    for path in ref_paths:
        angles = layout.joint_angles(TakeReference.load(Path(path)).gt_qpos)
        total += angles.sum(axis=0)
        frames += len(angles)
    return total / max(frames, 1)


def train_ppo(make_env, out: str | Path, cfg: PPOConfig, env_config: dict,
              resume: bool = False, log=print, meta: dict | None = None,
              start_from: dict | None = None, ray: str | None = None) -> dict:
    """PPO on the environments ``make_env`` builds. ``env_config``: the physics settings the
    checkpoint's users simulate with. ``start_from``: a policy payload whose networks and
    observation statistics the run starts from (fine-tuning). ``ray``: run the rollout
    workers as Ray actors, on this machine ("local") or the cluster at this address (None:
    worker processes here)."""
    out = Path(out)
    torch.set_num_threads(1 if cfg.parallel_update else cfg.threads)
    # the value and the policy updates are independent given the iteration's samples
    side = ThreadPoolExecutor(1, thread_name_prefix="value_update") if cfg.parallel_update \
        else None
    torch.manual_seed(cfg.seed)
    probe = make_env()
    layout = probe.layout
    obs_layout, D, A = probe.obs_layout, probe.obs_layout.dim, probe.action_space.shape[0]
    log_std = cfg.log_stds(A, layout.num_joints)
    policy_net = pol.PolicyNet(D, A, tuple(cfg.hidden))
    value_net = pol.ValueNet(D, tuple(cfg.hidden))
    opt_pi = torch.optim.Adam(policy_net.parameters(), lr=cfg.policy_lr)
    opt_v = torch.optim.Adam(value_net.parameters(), lr=cfg.value_lr)
    stats = RunningStats(D)
    history: list[dict] = []
    start_iter, elapsed_before = 0, 0.0
    fresh = None  # observation values the starting policy did not have
    if start_from is not None and not (resume and out.is_file()):
        start_from, fresh = widened(start_from, obs_layout)
        _load_networks(policy_net, value_net, start_from)
        stats.mean = start_from["obs_mean"].numpy().copy()
        stats.var = start_from["obs_var"].numpy().copy()
        stats.count = float(start_from["obs_count"])
    if resume and out.is_file():
        payload = pol.load(out, layout.joint_names)
        if payload["variant"] != cfg.variant:
            raise ValueError(f"{out}: a {payload['variant']} checkpoint cannot resume as "
                             f"{cfg.variant}")
        _load_networks(policy_net, value_net, payload)
        opt_pi.load_state_dict(payload["opt_policy"])
        opt_v.load_state_dict(payload["opt_value"])
        stats.mean, stats.var = payload["obs_mean"].numpy(), payload["obs_var"].numpy()
        stats.count = payload["obs_count"]
        history = json.loads(payload["history"])
        start_iter, elapsed_before = payload["iteration"], payload["wall_seconds"]
        log(f"resuming {out} at iteration {start_iter} ({elapsed_before / 60:.1f} min spent)")
        torch.manual_seed(cfg.seed + start_iter)
    seed = cfg.seed + 7919 * start_iter
    if ray is None:
        pool = WorkerPool(make_env, cfg.workers, seed, cfg.envs_per_worker)
    else:  # the same workers as Ray actors (ego_pose_ros/cluster.py)
        pool = RayWorkerPool(make_env, cfg.workers, seed, cfg.envs_per_worker, ray)
    names = probe.reward_term_names
    t_start = time.perf_counter()
    it = start_iter
    stopped = "budget"

    def elapsed() -> float:
        return elapsed_before + time.perf_counter() - t_start

    def checkpoint() -> None:
        extra = {"iteration": it, "wall_seconds": elapsed(), "history": json.dumps(history),
                 "opt_policy": opt_pi.state_dict(), "opt_value": opt_v.state_dict(),
                 "samples": int(sum(h["samples"] for h in history)),
                 "machine": f"{platform.processor() or platform.machine()}, "
                            f"{os.cpu_count()} cores", **(meta or {})}
        pol.save(out, make_payload(cfg, obs_layout, layout.joint_names, policy_net,
                                   value_net, stats, env_config, extra))

    try:
        while it < cfg.iterations and elapsed() < cfg.max_minutes * 60:
            t_iter = time.perf_counter()
            batches = pool.collect(_numpy_weights(policy_net), stats.mean, stats.var,
                                   cfg.obs_clip, log_std, cfg.samples_per_iter)
            t_collect = time.perf_counter() - t_iter
            norm = pol.Normaliser(stats.mean, stats.var, cfg.obs_clip)
            obs_raw = np.concatenate([b["obs"] for b in batches])
            obs = torch.tensor(norm.apply_(obs_raw.astype(float)), dtype=torch.float32)
            nxt = torch.tensor(norm.apply_(np.concatenate([b["next_obs"] for b in batches])
                                           .astype(float)), dtype=torch.float32)
            act = torch.tensor(np.concatenate([b["act"] for b in batches]))
            with torch.no_grad():
                v, v_next = value_net(obs).numpy(), value_net(nxt).numpy()
                old_mean = policy_net(obs)
            adv, ret, start = [], [], 0
            for b in batches:
                n = len(b["rew"])
                a_, r_ = gae(b["rew"], v[start:start + n], v_next[start:start + n], b["term"],
                             b["end"], cfg.gamma, cfg.lam)
                adv.append(a_)
                ret.append(r_)
                start += n
            adv = torch.tensor(np.concatenate(adv), dtype=torch.float32)
            ret = torch.tensor(np.concatenate(ret), dtype=torch.float32)
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            inv_var = torch.tensor(np.exp(-2 * log_std), dtype=torch.float32)
            old_logp = log_prob(act, old_mean, inv_var)
            N = len(adv)
            train_pi = it >= cfg.value_warmup_iters
            # the same minibatches for both networks, drawn as the epochs would draw them
            perms = [torch.randperm(N) for _ in range(cfg.epochs)]
            minibatches = [idx for perm in perms for idx in perm.split(cfg.minibatch)]
            value_job = functools.partial(_value_update, value_net, opt_v, obs, ret,
                                          minibatches, cfg.max_grad_norm)
            policy_job = functools.partial(_policy_update, policy_net, opt_pi, obs, act, adv,
                                           old_logp, minibatches, inv_var, cfg)
            if side is not None and train_pi:
                value_future = side.submit(value_job)
                pi_loss_sum, clip_frac, kl_sum = policy_job()
                v_loss_sum = value_future.result()
            else:
                v_loss_sum = value_job()
                pi_loss_sum, clip_frac, kl_sum = policy_job() if train_pi else (0.0, 0.0, 0.0)
            steps = len(minibatches)
            stats.update(obs_raw.astype(float))
            if fresh is not None:  # new values: their statistics from their first samples
                stats.mean[fresh] = obs_raw[:, fresh].mean(0)
                stats.var[fresh] = obs_raw[:, fresh].var(0)
                fresh = None
            episodes = [e for b in batches for e in b["episodes"]]
            terms = np.concatenate([b["terms"] for b in batches]).mean(0)
            it += 1
            seconds = time.perf_counter() - t_iter
            row = {"iteration": it, "samples": N, "reward": float(np.mean(
                np.concatenate([b["rew"] for b in batches]))),
                "episode_return": float(np.mean([e[0] for e in episodes])) if episodes else None,
                "episode_length": float(np.mean([e[1] for e in episodes])) if episodes else None,
                "episodes": len(episodes), "falls": int(sum(e[2] for e in episodes)),
                "ends": {r: sum(e[3] == r for e in episodes) for r in END_REASONS},
                **{t: float(x) for t, x in zip(names, terms)},
                "value_loss": v_loss_sum / steps, "policy_loss": pi_loss_sum / steps,
                "clip_fraction": clip_frac / steps, "approx_kl": kl_sum / steps,
                "collect_s": t_collect,
                "iteration_s": seconds, "samples_per_s": N / t_collect,
                "wall_minutes": elapsed() / 60}
            row["policy_trained"] = bool(train_pi)
            history.append(row)
            log(f"it {it:4d}  reward {row['reward']:.3f}  ep_len {row['episode_length'] or 0:5.1f}"
                f"  falls {row['falls']:3d}/{row['episodes']:3d}  failsafe "
                f"{row['ends']['failsafe']:3d}  lost {row['ends']['lost']:3d}"
                f"  v_loss {row['value_loss']:.4f}"
                f"  clip {row['clip_fraction']:.3f}  kl {row['approx_kl']:.4f}"
                f"  {row['samples_per_s']:.0f} samples/s"
                f"  {row['wall_minutes']:.1f} min")
            if it % cfg.checkpoint_every == 0:
                checkpoint()
                write_curves(history, out, names)
            if plateaued(history, cfg.plateau_iters, cfg.plateau_tol):
                log(f"the reward has stopped rising (the last {cfg.plateau_iters} iterations "
                    f"within {cfg.plateau_tol} of the {cfg.plateau_iters} before): stopping")
                stopped = "plateau"
                break
    finally:
        pool.close()
        if side is not None:
            side.shutdown()
    checkpoint()
    write_curves(history, out, names)
    Path(str(out.with_suffix("")) + ".train.json").write_text(json.dumps(
        {"config": asdict(cfg), "history": history, "wall_seconds": elapsed(),
         "stopped": stopped}, indent=1))
    return {"iterations": it, "wall_seconds": elapsed(), "history": history,
            "stopped": stopped}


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
