"""Ray as an optional backend, for a user who outgrows one machine (docs/SCALING.md):
groups of actors called together (PPO's rollout workers, ``ego_pose train-policy --ray``:
dynamics/rollout.py), and pools of actors for the independent per-take jobs of ``ego_pose
evaluate --ray`` and ``ego_pose generate --ray``, each actor holding what its jobs share
(the models, the motion clips).

Every backend runs the same code with the same seeds: a Ray actor runs the rollout worker of
the process pool (dynamics/rollout.py, RolloutWorker), an evaluate or generate actor the
function a local run calls, so the results are the same (test/graph/test_cluster.py). This module
knows nothing of the package above it: the callers hand it their classes and functions.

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


def _writable(out):
    """A result as a local call gives it: Ray hands numpy arrays out of its object store
    read-only (a dict's arrays are copied)."""
    if isinstance(out, dict):
        return {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in out.items()}
    return out


def _check_cpus(actors: int, cpus: int) -> None:
    have = cluster_cpus()
    if actors * cpus > have:  # the actors beyond would wait for CPUs forever
        raise RayError(f"{actors} Ray actors of {cpus} CPUs need {actors * cpus} CPUs, the "
                       f"cluster has {have}")


class ActorGroup:
    """Actors of one class, each built with its own arguments and ``cpus`` CPUs, called all
    together (:meth:`call`): dynamics/rollout.py runs PPO's rollout workers as one."""

    def __init__(self, cls, args_per_actor: list[tuple], cpus: int = 1,
                 address: str = LOCAL):
        connect(address)
        ray = _ray()
        _check_cpus(len(args_per_actor), cpus)
        remote = ray.remote(num_cpus=cpus)(cls)
        self.actors = [remote.remote(*args) for args in args_per_actor]

    def call(self, method: str, *args) -> list:
        """``method(*args)`` on every actor at once; their results in the actors' order."""
        ray = _ray()
        futures = [getattr(a, method).remote(*args) for a in self.actors]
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
    n = max(1, min(workers or cluster_cpus() // cpus or 1, len(items)))
    _check_cpus(n, cpus)

    @ray.remote(num_cpus=cpus)
    class _Actor:
        def __init__(self):
            self.state = make_state(*args)

        def run(self, item):
            return job(self.state, item)

    pool = ActorPool([_Actor.remote() for _ in range(n)])
    run = pool.map if ordered else pool.map_unordered
    return run(lambda a, item: a.run.remote(item), items)
