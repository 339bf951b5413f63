"""Ray as an optional backend, for a user who outgrows one machine (docs/SCALING.md):
PPO's rollout workers as Ray actors (``ego_pose train-policy --ray``), and the independent
per-take jobs of ``ego_pose evaluate --ray`` and ``ego_pose generate --ray`` on a pool of
actors, each holding what its jobs share (the models, the motion clips).

Every backend runs the same code with the same seeds: a Ray actor runs the rollout worker of
the process pool (dynamics/rollout.py, RolloutWorker), an evaluate or generate actor the
function a local run calls, so the results are the same (tests/test_cluster.py).

``--ray`` alone starts a Ray instance on this machine (on loopback, without the dashboard);
``--ray auto`` joins the cluster this machine is part of (``ray start`` was run on it),
``--ray ray://HOST:10001`` a remote cluster through Ray Client. A cluster's machines must see
the data set, the references and OUT at the same paths (shared storage).

Ray is imported only here, and only when a command is given ``--ray``: it takes about a second
to import and five to start a local instance, and the local default does not need it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator

import numpy as np

LOCAL = "local"  # the address that starts a Ray on this machine


class RayError(RuntimeError):
    """Ray is missing, or the cluster cannot be reached."""


def _ray():
    try:
        import ray
    except ImportError as exc:  # an install without the optional dependency
        raise RayError("--ray needs the ray package (pip install 'ray==2.40.0'), which is not "
                       "installed in this environment") from exc
    return ray


def connect(address: str = LOCAL, num_cpus: int | None = None) -> None:
    """Join (or start) Ray once per process: ``address`` "local" starts one on this machine
    with ``num_cpus`` CPUs (default: all); "auto" or "ray://host:port" joins a cluster."""
    ray = _ray()
    if ray.is_initialized():
        return
    env = {"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}}
    try:
        if address == LOCAL:
            ray.init(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False,
                     _node_ip_address="127.0.0.1", log_to_driver=False,
                     configure_logging=False, runtime_env=env)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False,
                     runtime_env=env)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise RayError(f"--ray {address}: cannot start or reach Ray: {exc}") from exc


def shutdown() -> None:
    ray = _ray()
    if ray.is_initialized():
        ray.shutdown()


def cluster_cpus() -> int:
    """CPUs the joined Ray offers."""
    return int(_ray().cluster_resources().get("CPU", 0))


def _writable(out: dict) -> dict:
    """A worker's arrays as the process pool gives them: Ray hands numpy arrays out of its
    object store read-only."""
    return {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in out.items()}


def _rollout_actor_class():
    from ego_pose_ros.dynamics.rollout import RolloutWorker

    class RolloutActor(RolloutWorker):
        def collect_shared(self, params: tuple, n: int) -> dict:
            """:meth:`RolloutWorker.collect` with the iteration's policy from the store."""
            return self.collect(*params, n)

    return RolloutActor


class RayWorkerPool:
    """PPO's rollout workers as Ray actors, one CPU each: the interface of
    dynamics/rollout.py's WorkerPool (``collect``, ``close``), the same workers and seeds."""

    def __init__(self, make_env, workers: int, seed: int, envs_per_worker: int = 1,
                 address: str = LOCAL):
        from ego_pose_ros.dynamics.rollout import worker_seed

        if workers < 1:
            raise ValueError(f"a Ray rollout needs workers >= 1, found {workers}")
        connect(address)
        ray = _ray()
        if workers > cluster_cpus():  # the extra actors would wait for a CPU forever
            raise RayError(f"{workers} rollout workers need {workers} CPUs, the cluster has "
                           f"{cluster_cpus()}")
        actor = ray.remote(num_cpus=1)(_rollout_actor_class())
        self.actors = [actor.remote(make_env, worker_seed(seed, w), envs_per_worker)
                       for w in range(workers)]

    def collect(self, weights, mean, var, clip, log_std, total: int) -> list[dict]:
        ray = _ray()
        n = int(np.ceil(total / len(self.actors)))
        shared = ray.put((weights, mean, var, clip, log_std))  # sent once to the store
        futures = [a.collect_shared.remote(shared, n) for a in self.actors]
        return [_writable(out) for out in ray.get(futures)]

    def close(self) -> None:
        ray = _ray()
        for a in self.actors:
            ray.kill(a)
        self.actors = []


def actor_map(make_state: Callable, args: tuple, job: Callable, items: Iterable,
              workers: int | None = None, address: str = LOCAL, ordered: bool = True,
              cpus: int = 1) -> Iterator:
    """``job(state, item)`` for every item, on ``workers`` Ray actors of ``cpus`` CPUs each
    (default: as many as the cluster's CPUs hold), each holding ``make_state(*args)`` (built
    once per actor); the results in the items' order (``ordered``) or as they finish."""
    connect(address)
    ray = _ray()
    from ray.util import ActorPool

    items = list(items)
    if not items:
        return iter(())
    have = cluster_cpus()
    if cpus > have:  # the actors would wait for CPUs forever
        raise RayError(f"each Ray actor needs {cpus} CPUs, the cluster has {have}")
    n = max(1, min(workers or have // cpus, len(items)))

    @ray.remote(num_cpus=cpus)
    class _Actor:
        def __init__(self):
            self.state = make_state(*args)

        def run(self, item):
            return job(self.state, item)

    pool = ActorPool([_Actor.remote() for _ in range(n)])
    run = pool.map if ordered else pool.map_unordered
    return run(lambda a, item: a.run.remote(item), items)
