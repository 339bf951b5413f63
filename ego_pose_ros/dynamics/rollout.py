"""PPO's rollout workers (dynamics/ppo.py): the training environment a worker builds, the
vector environment it steps, one worker's collection loop (:class:`RolloutWorker`) and the
local pool of worker processes that runs it each iteration.

Every backend runs the same :class:`RolloutWorker` with the same seeds: the process pool here
(the default: ``multiprocessing``, spawn), one thread in the trainer's own process
(``workers: 0``, for tiny runs), or Ray actors on this machine or a cluster
(ego_pose_ros/cluster.py, ``--ray``), so they give the same samples and the same checkpoint.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from threadpoolctl import threadpool_limits

from ego_pose_ros.cluster import LOCAL, ActorGroup  # Ray itself only for a run given --ray
from ego_pose_ros.dynamics import policy as pol
from ego_pose_ros.dynamics.config import EnvConfig
from ego_pose_ros.dynamics.env import EgoPoseEnv, EgoPoseVectorEnv
from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model


def imitation_env(ref_paths: list[str], variant: str, env_cfg: dict,
                  targets: str = "kinematic") -> EgoPoseEnv:
    """The training environment over the given take references (built in each worker),
    tracking their kinematic targets or (``targets="truth"``) their ground truth."""
    layout = JointLayout.from_model(load_model())
    refs = [TakeReference.load(Path(p)) for p in ref_paths]
    if targets == "truth":
        refs = [r.with_true_targets(layout) for r in refs]
    return EgoPoseEnv(refs, layout, variant, EnvConfig.from_dict(env_cfg))


def vectorised(env, num_envs: int):
    """``num_envs`` copies of the environment stepped in one batch: the training
    environment's EgoPoseVectorEnv, an environment's own ``vectorised`` (fine-tuning's), or
    any other alone, through gymnasium's SyncVectorEnv."""
    if isinstance(env, EgoPoseEnv):
        return EgoPoseVectorEnv(env, num_envs)
    if hasattr(env, "vectorised"):  # fine-tuning's copies of one take
        return env.vectorised(num_envs)
    return gym.vector.SyncVectorEnv([lambda: env],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


END_REASONS = ("window_end", "fall", "failsafe", "lost")  # why an episode ended


def _step_values(info: dict, done: np.ndarray, names) -> tuple[np.ndarray, np.ndarray]:
    """(reward terms (K, len(names)), end reasons (K,): an index into END_REASONS, which is
    only meaningful where an episode ended) of the step a vector environment just took.
    gymnasium's vector environments keep the step's info of an environment they reset in the
    same step under ``final_info``."""
    final = info.get("final_info") if done.any() else None

    def value(get):
        if final is None:
            return get(info)
        try:
            now = get(info)
        except KeyError:  # every environment was reset
            return get(final)
        return np.where(done, get(final), now)

    terms = np.stack([value(lambda d, t=t: d["reward_terms"][t]) for t in names], axis=-1)
    reason = np.zeros(len(done), int)
    for code, key in ((3, "lost"), (2, "failsafe"), (1, "fell")):  # a fall names the end
        flags = value(lambda d, k=key: np.asarray(d.get(k, np.zeros(len(done), bool))))
        reason = np.where(np.asarray(flags, bool), code, reason)
    return terms, reason


class RolloutWorker:
    """One rollout worker's environments and state (observations, episode returns, action
    noise) from one iteration to the next: a process of :class:`WorkerPool`, a thread, or a
    Ray actor (ego_pose_ros/cluster.py) runs the same one, so every backend collects the same
    samples from the same seed."""

    def __init__(self, make_env, seed: int, envs_per_worker: int = 1, own_process: bool = True):
        if own_process:
            # one thread each for torch and numpy's BLAS: the workers already fill the cores,
            # and the batched policy products on BLAS threads beside another worker halved the
            # rollout rate
            torch.set_num_threads(1)
            threadpool_limits(1)
        env = make_env()
        self.names = env.reward_term_names
        self.venv = vectorised(env, envs_per_worker)
        # an environment whose reward depends on the policy's mean (fine-tuning's action term)
        # is told the means (K, A) before each step
        self.observe = getattr(self.venv, "observe_policy_mean", None)
        self.K, self.A = self.venv.num_envs, env.action_space.shape[0]
        self.rng = np.random.default_rng(seed)
        self.obs, _ = self.venv.reset(seed=seed)
        self.ep_ret, self.ep_len = np.zeros(self.K), np.zeros(self.K, int)

    def collect(self, weights, mean, var, clip, log_std, n: int) -> dict:
        """About ``n`` control steps (a multiple of the environments) with the policy of
        ``weights`` and the observation statistics ``mean``, ``var`` and ``clip``: the
        samples, each environment's steps contiguous, the episodes that ended, and the
        seconds it took."""
        names, venv, observe, K, A, rng = (self.names, self.venv, self.observe, self.K,
                                           self.A, self.rng)
        obs, ep_ret, ep_len = self.obs, self.ep_ret, self.ep_len
        std = np.exp(np.asarray(log_std, float))
        # float32, the torch network's precision (NumpyMLP); the observations are float32
        mlp = pol.NumpyMLP(weights, np.float32)
        norm = pol.Normaliser(np.float32(mean), np.float32(var), clip)
        # time-major while collecting; each environment's steps are made contiguous at the end
        T, D = -(-n // K), obs.shape[1]
        buf = {"obs": np.empty((T, K, D), np.float32), "next_obs": np.empty((T, K, D), np.float32),
               "act": np.empty((T, K, A), np.float32), "rew": np.empty((T, K)),
               "term": np.zeros((T, K)), "end": np.zeros((T, K)),
               "terms": np.empty((T, K, len(names)))}
        episodes = []
        t0 = time.perf_counter()
        for k in range(T):
            mu = mlp(norm(obs)).astype(float)
            if observe is not None:
                observe(mu)
            a = mu + std * rng.standard_normal((K, A))
            nobs, r, term, trunc, info = venv.step(a)
            done = term | trunc
            buf["obs"][k], buf["act"][k], buf["rew"][k] = obs, a, r
            buf["next_obs"][k] = nobs
            buf["terms"][k], reason = _step_values(info, done, names)
            buf["term"][k], buf["end"][k] = term, done
            ep_ret += r
            ep_len += 1
            for i in np.flatnonzero(done):
                buf["next_obs"][k, i] = info["final_obs"][i]  # the episode's own last one
                episodes.append((float(ep_ret[i]), int(ep_len[i]), bool(reason[i] == 1),
                                 END_REASONS[int(reason[i]) if term[i] else 0]))
                ep_ret[i], ep_len[i] = 0.0, 0
            obs = nobs
        self.obs = obs
        buf["end"][-1] = 1.0
        out = {key: np.swapaxes(v, 0, 1).reshape(T * K, *v.shape[2:]) for key, v in buf.items()}
        out["episodes"] = episodes
        out["term_names"] = names
        out["seconds"] = time.perf_counter() - t0
        return out


def _worker(conn, make_env, seed: int, envs_per_worker: int = 1,
            own_process: bool = True) -> None:
    """A worker process (or thread) of :class:`WorkerPool`: collects on each message, until
    None."""
    worker = RolloutWorker(make_env, seed, envs_per_worker, own_process)
    while True:
        msg = conn.recv()
        if msg is None:
            break
        conn.send(worker.collect(*msg))


def worker_seed(seed: int, w: int) -> int:
    """The seed of worker ``w`` of a pool seeded ``seed`` (its environments and action noise),
    whatever runs it."""
    return seed * 1000 + w


class WorkerPool:
    """``make_env``: a picklable callable (a module-level function or a partial of one) that
    builds a worker's environment. ``workers`` 0: one rollout thread in this process (the
    same samples as one worker process, without the seconds a process takes to start: tiny
    runs, such as the tests' fine-tunings)."""

    def __init__(self, make_env, workers: int, seed: int, envs_per_worker: int = 1):
        ctx = mp.get_context("spawn")
        self.conns, self.procs = [], []
        if workers == 0:
            parent, child = ctx.Pipe()
            t = threading.Thread(target=_worker, args=(child, make_env, worker_seed(seed, 0),
                                                       envs_per_worker, False), daemon=True)
            t.start()
            self.conns.append(parent)
            self.procs.append(t)
        for w in range(workers):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker,
                            args=(child, make_env, worker_seed(seed, w), envs_per_worker),
                            daemon=True)
            p.start()
            self.conns.append(parent)
            self.procs.append(p)

    def collect(self, weights, mean, var, clip, log_std, total: int) -> list[dict]:
        n = int(np.ceil(total / len(self.conns)))
        for c in self.conns:
            c.send((weights, mean, var, clip, log_std, n))
        return [c.recv() for c in self.conns]

    def close(self) -> None:
        for c in self.conns:
            try:
                c.send(None)
            except (BrokenPipeError, OSError):
                pass
        for p in self.procs:
            p.join(timeout=5)
            if p.is_alive() and isinstance(p, mp.process.BaseProcess):
                p.kill()


class RayWorkerPool:
    """:class:`WorkerPool`'s interface (``collect``, ``close``) over Ray actors, one CPU each,
    on this machine (``address`` "local") or a cluster: the same :class:`RolloutWorker` with
    the same seeds, so the same samples (ego_pose_ros/cluster.py)."""

    def __init__(self, make_env, workers: int, seed: int, envs_per_worker: int = 1,
                 address: str = LOCAL):

        if workers < 1:
            raise ValueError(f"a Ray rollout needs workers >= 1, found {workers}")
        self.group = ActorGroup(RolloutWorker, [(make_env, worker_seed(seed, w),
                                                 envs_per_worker) for w in range(workers)],
                                cpus=1, address=address)

    def collect(self, weights, mean, var, clip, log_std, total: int) -> list[dict]:
        n = int(np.ceil(total / len(self.group.actors)))
        return self.group.call("collect", weights, mean, var, clip, log_std, n)

    def close(self) -> None:
        self.group.close()
