"""PPO for the physics policy (ours, or the EgoPose baseline): `ego_pose train-policy`
(dynamics/train.py) and test-time fine-tuning (dynamics/finetune.py) run it.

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

import functools
import json
import os
import platform
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from ego_pose_ros import checkpoint as ckpt
from ego_pose_ros.configfile import from_yaml
from ego_pose_ros.dataset.reader import check_split_key
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.reference import TARGETS
from ego_pose_ros.dynamics.rollout import RayWorkerPool, WorkerPool
from ego_pose_ros.dynamics.run_state import (RunningStats, load_networks, log_line, log_row,
                                             make_payload, numpy_weights, widened, write_curves,
                                             write_log)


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
    env: EnvConfig = field(default_factory=EnvConfig)
    """The environment's settings (dynamics/config.py): episode windows, start states, what
    the state holds, the fail-safe; a nested mapping ``env:`` in a config file."""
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


# -- training --------------------------------------------------------------------------------
def plateaued(history: list[dict], window: int, tol: float) -> bool:
    """The stopping rule of ``plateau_iters``: the mean reward per step of the last
    ``window`` policy-training iterations at most ``tol`` above the ``window`` before."""
    rewards = [h["reward"] for h in history if h.get("policy_trained", True)]
    if window <= 0 or len(rewards) < 2 * window:
        return False
    return float(np.mean(rewards[-window:])) - float(np.mean(rewards[-2 * window:-window])) \
        <= tol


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


MACHINE = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


@dataclass
class Learner:
    """The networks, their optimisers and the observation statistics: what the updates change
    and a checkpoint keeps."""

    policy: pol.PolicyNet
    value: pol.ValueNet
    opt_pi: torch.optim.Adam
    opt_v: torch.optim.Adam
    stats: RunningStats

    @classmethod
    def new(cls, cfg: PPOConfig, obs_dim: int, action_dim: int) -> "Learner":
        policy_net = pol.PolicyNet(obs_dim, action_dim, tuple(cfg.hidden))
        value_net = pol.ValueNet(obs_dim, tuple(cfg.hidden))
        return cls(policy_net, value_net,
                   torch.optim.Adam(policy_net.parameters(), lr=cfg.policy_lr),
                   torch.optim.Adam(value_net.parameters(), lr=cfg.value_lr),
                   RunningStats(obs_dim))

    def load(self, payload: dict, optimisers: bool) -> None:
        """A payload's networks and statistics (and, to resume, its optimisers' states)."""
        load_networks(self.policy, self.value, payload)
        if optimisers:
            self.opt_pi.load_state_dict(payload["opt_policy"])
            self.opt_v.load_state_dict(payload["opt_value"])
        self.stats.mean = payload["obs_mean"].numpy().copy()
        self.stats.var = payload["obs_var"].numpy().copy()
        self.stats.count = float(payload["obs_count"])


def _samples(batches: list[dict], learner: Learner, cfg: PPOConfig) -> dict:
    """An iteration's samples for the updates: normalised observations (with the statistics
    the workers used), actions, values, and GAE advantages (normalised) and returns."""
    norm = pol.Normaliser(learner.stats.mean, learner.stats.var, cfg.obs_clip)
    obs_raw = np.concatenate([b["obs"] for b in batches])
    obs = torch.tensor(norm.apply_(obs_raw.astype(float)), dtype=torch.float32)
    nxt = torch.tensor(norm.apply_(np.concatenate([b["next_obs"] for b in batches])
                                   .astype(float)), dtype=torch.float32)
    act = torch.tensor(np.concatenate([b["act"] for b in batches]))
    with torch.no_grad():
        v, v_next = learner.value(obs).numpy(), learner.value(nxt).numpy()
        old_mean = learner.policy(obs)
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
    return {"obs_raw": obs_raw, "obs": obs, "act": act, "old_mean": old_mean,
            "adv": (adv - adv.mean()) / (adv.std() + 1e-8), "ret": ret}


def _update(learner: Learner, s: dict, cfg: PPOConfig, log_std: np.ndarray, train_pi: bool,
            side: ThreadPoolExecutor | None) -> dict:
    """``epochs`` passes over minibatches: the value loss always, the clipped surrogate
    unless ``train_pi`` is false; side by side on ``side`` where given. Mean losses, clip
    fraction and approximate KL per minibatch."""
    inv_var = torch.tensor(np.exp(-2 * log_std), dtype=torch.float32)
    old_logp = log_prob(s["act"], s["old_mean"], inv_var)
    N = len(s["adv"])
    # the same minibatches for both networks, drawn as the epochs would draw them
    perms = [torch.randperm(N) for _ in range(cfg.epochs)]
    minibatches = [idx for perm in perms for idx in perm.split(cfg.minibatch)]
    value_job = functools.partial(_value_update, learner.value, learner.opt_v, s["obs"],
                                  s["ret"], minibatches, cfg.max_grad_norm)
    policy_job = functools.partial(_policy_update, learner.policy, learner.opt_pi, s["obs"],
                                   s["act"], s["adv"], old_logp, minibatches, inv_var, cfg)
    if side is not None and train_pi:
        value_future = side.submit(value_job)
        pi_loss_sum, clip_frac, kl_sum = policy_job()
        v_loss_sum = value_future.result()
    else:
        v_loss_sum = value_job()
        pi_loss_sum, clip_frac, kl_sum = policy_job() if train_pi else (0.0, 0.0, 0.0)
    steps = len(minibatches)
    return {"value_loss": v_loss_sum / steps, "policy_loss": pi_loss_sum / steps,
            "clip_fraction": clip_frac / steps, "approx_kl": kl_sum / steps}


def _start(learner: Learner, out: Path, cfg: PPOConfig, probe, start_from: dict | None,
           resume: bool, log) -> tuple[list[dict], int, float, slice | None]:
    """Where a run starts: fresh; from another run's networks (``start_from``, widened to
    this run's observation, the slice of the values it did not have returned); or, with
    ``resume`` and a checkpoint at ``out``, where that checkpoint stopped (its history,
    iteration and wall time)."""
    fresh = None
    if start_from is not None and not (resume and out.is_file()):
        start_from, fresh = widened(start_from, probe.obs_layout)
        learner.load(start_from, optimisers=False)
    if not (resume and out.is_file()):
        return [], 0, 0.0, fresh
    payload = pol.load(out, probe.layout.joint_names)
    if payload["variant"] != cfg.variant:
        raise ValueError(f"{out}: a {payload['variant']} checkpoint cannot resume as "
                         f"{cfg.variant}")
    learner.load(payload, optimisers=True)
    it, elapsed_before = payload["iteration"], payload["wall_seconds"]
    log(f"resuming {out} at iteration {it} ({elapsed_before / 60:.1f} min spent)")
    torch.manual_seed(cfg.seed + it)
    return json.loads(payload["history"]), it, elapsed_before, fresh


def train_ppo(make_env, out: str | Path, cfg: PPOConfig, env_config: dict,
              resume: bool = False, log=print, meta: dict | None = None,
              start_from: dict | None = None, ray: str | None = None) -> dict:
    """PPO on the environments ``make_env`` builds. ``env_config``: the physics settings the
    checkpoint's users simulate with. ``start_from``: a policy payload to start from (as
    fine-tuning does). ``ray``: the rollout workers as Ray actors, on this machine ("local")
    or the cluster at this address (None: worker processes here)."""
    out = Path(out)
    torch.set_num_threads(1 if cfg.parallel_update else cfg.threads)
    # the value and the policy updates are independent given the iteration's samples
    side = ThreadPoolExecutor(1, thread_name_prefix="value") if cfg.parallel_update else None
    torch.manual_seed(cfg.seed)
    probe = make_env()
    layout, obs_layout, names = probe.layout, probe.obs_layout, probe.reward_term_names
    A = probe.action_space.shape[0]
    log_std = cfg.log_stds(A, layout.num_joints)
    learner = Learner.new(cfg, obs_layout.dim, A)
    history, it, elapsed_before, fresh = _start(learner, out, cfg, probe, start_from, resume,
                                                log)
    seed = cfg.seed + 7919 * it
    if ray is None:
        pool = WorkerPool(make_env, cfg.workers, seed, cfg.envs_per_worker)
    else:  # the same workers as Ray actors (ego_pose_ros/cluster.py)
        pool = RayWorkerPool(make_env, cfg.workers, seed, cfg.envs_per_worker, ray)
    t_start = time.perf_counter()
    stopped = "budget"

    def elapsed() -> float:
        return elapsed_before + time.perf_counter() - t_start

    def checkpoint() -> None:
        extra = {"iteration": it, "wall_seconds": elapsed(), "history": json.dumps(history),
                 "opt_policy": learner.opt_pi.state_dict(),
                 "opt_value": learner.opt_v.state_dict(),
                 "samples": int(sum(h["samples"] for h in history)),
                 "machine": MACHINE, **(meta or {})}
        ckpt.save(out, make_payload(cfg, obs_layout, layout.joint_names, learner.policy,
                                   learner.value, learner.stats, env_config, extra))

    try:
        while it < cfg.iterations and elapsed() < cfg.max_minutes * 60:
            # rollout: every worker's environments with the current policy
            t_iter = time.perf_counter()
            batches = pool.collect(numpy_weights(learner.policy), learner.stats.mean,
                                   learner.stats.var, cfg.obs_clip, log_std, cfg.samples_per_iter)
            t_collect = time.perf_counter() - t_iter
            # advantages and the updates
            samples = _samples(batches, learner, cfg)
            train_pi = it >= cfg.value_warmup_iters
            losses = _update(learner, samples, cfg, log_std, train_pi, side)
            obs_raw = samples["obs_raw"]
            learner.stats.update(obs_raw.astype(float))
            if fresh is not None:  # new values: their statistics from their first samples
                learner.stats.mean[fresh] = obs_raw[:, fresh].mean(0)
                learner.stats.var[fresh] = obs_raw[:, fresh].var(0)
                fresh = None
            # the log
            it += 1
            row = log_row(it, batches, names, losses, t_collect, time.perf_counter() - t_iter,
                           elapsed() / 60, train_pi)
            history.append(row)
            log(log_line(row))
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
    write_log(out, asdict(cfg), history, elapsed(), stopped)
    return {"iterations": it, "wall_seconds": elapsed(), "history": history,
            "stopped": stopped}
