"""The one way every long-running node starts, spins and stops (the Jazzy idiom), and the
executor it spins on.

``PipelineExecutor`` is rclpy's ``SingleThreadedExecutor`` with a shorter path for the
nodes of this package. The stock executor, each time it wakes, gathers every entity of its
nodes again, enters each handle's context, counts them, builds a new wait set, and wraps the
one callback it then runs in a Task and a coroutine; for a small node taking a few hundred
messages a second that bookkeeping costs more CPU than the callbacks. This one keeps the
entity lists and the wait set until its nodes add or remove an entity (rclpy calls the
executor's ``wake()`` on every create_*/destroy_*), takes every entity the wait found ready,
and calls the callbacks directly, one per ``spin_once`` as rclpy does. Where a node has what
the short path does not handle (clients, waitables, guard conditions of its own, coroutine
callbacks, tasks), it spins on rclpy's own loop instead. It uses the executor's internals
and rclpy's wait set binding as rclpy 7.1 (Jazzy, pinned in requirements.txt) has them;
test/unit/test_executor.py checks the semantics it keeps.
"""

from __future__ import annotations

import inspect
import signal
import sys
import time
from collections import deque
from collections.abc import Callable

import rclpy
from rclpy.executors import (ExternalShutdownException, SingleThreadedExecutor,
                             TimeoutObject)
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import timeout_sec_to_nsec

MAX_WAIT_S = 0.5  # the longest one wait blocks before the context is checked again


class _Plan:
    """What one executor waits on, until an entity is added or removed: the handles in wait
    set order, and for each entity's handle pointer the callable that takes and runs it."""

    def __init__(self, executor: "PipelineExecutor"):
        nodes = executor.get_nodes()
        subscriptions = [s for n in nodes for s in n.subscriptions]
        timers = [t for n in nodes for t in n.timers]
        services = [s for n in nodes for s in n.services]
        callbacks = ([s.callback for s in subscriptions] + [t.callback for t in timers]
                     + [s.callback for s in services])
        self.simple = not any(list(n.clients) or list(n.waitables) or list(n.guards)
                              for n in nodes) \
            and not any(inspect.iscoroutinefunction(c) for c in callbacks)
        guards = [executor._guard, executor._sigint_gc]
        self.handles = {"subscription": [s.handle for s in subscriptions],
                        "guard_condition": [g.handle for g in guards],
                        "timer": [t.handle for t in timers],
                        "service": [s.handle for s in services]}
        # ready entities run timers first, then subscriptions, then services, as rclpy's
        self.runners = {kind: {e.handle.pointer: make(e) for e in entities}
                        for kind, entities, make in (("timer", timers, _timer),
                                                     ("subscription", subscriptions, _take),
                                                     ("service", services, _serve))}
        self.wait_set = _rclpy.WaitSet(len(subscriptions), len(guards), len(timers), 0,
                                       len(services), 0, executor.context.handle)


class PipelineExecutor(SingleThreadedExecutor):
    def __init__(self, *, context=None):
        super().__init__(context=context)
        self._plan: _Plan | None = None
        self._ready: deque[Callable[[], None]] = deque()
        self._general = False  # once rclpy's own loop is needed, it is kept

    # rclpy calls wake() on every create_*/destroy_* of a node's entities, and add_node and
    # remove_node change the nodes: each time the plan is made again before the next wait
    def wake(self) -> None:
        self._plan = None
        super().wake()

    def add_node(self, node: Node) -> bool:
        self._plan = None
        return super().add_node(node)

    def remove_node(self, node: Node) -> None:
        self._plan = None
        super().remove_node(node)

    def _spin_once_impl(self, timeout_sec=None, wait_condition=lambda: False) -> None:
        if self._general or self._tasks:
            self._general = True
            return super()._spin_once_impl(timeout_sec, wait_condition)
        timeout = timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) else timeout_sec
        deadline = None if timeout is None or timeout < 0 else time.monotonic() + timeout
        # wait until there is a callback to run, as rclpy does: a wake-up for an added or
        # removed entity, or a timer that was cancelled, is not one
        while not self._ready:
            if self._is_shutdown or wait_condition():
                return
            if self._plan is None:
                self._plan = _Plan(self)
                if not self._plan.simple:
                    self._general = True
                    return super()._spin_once_impl(timeout_sec, wait_condition)
            # never wait unbounded: a SIGINT that shuts the context down while the wait has
            # begun can leave rcl_wait with nothing to wake it (a node started, told to stop
            # at once, hung there in about half the tries); each return re-checks the context
            left = MAX_WAIT_S if deadline is None else min(MAX_WAIT_S,
                                                           max(0.0, deadline - time.monotonic()))
            self._wait(self._plan, left)
            if deadline is not None and time.monotonic() >= deadline:
                break
        if self._ready:
            self._ready.popleft()()

    def _wait(self, plan: _Plan, timeout: float) -> None:
        ws = plan.wait_set
        ws.clear_entities()
        h = plan.handles
        try:
            for handle in h["subscription"]:
                ws.add_subscription(handle)
            for handle in h["guard_condition"]:
                ws.add_guard_condition(handle)
            for handle in h["timer"]:
                ws.add_timer(handle)
            for handle in h["service"]:
                ws.add_service(handle)
        except InvalidHandle:  # destroyed since the plan was made
            self._plan = None
            return
        with self.context.handle:
            ws.wait(timeout_sec_to_nsec(timeout))
        if self._is_shutdown:
            return
        if not self.context.ok():
            raise ExternalShutdownException()
        for kind, runners in plan.runners.items():
            self._ready.extend(runners[p] for p in ws.get_ready_entities(kind))


def _timer(tmr) -> Callable[[], None]:
    def run():
        try:
            if not tmr.handle.is_timer_ready():
                return
            tmr.handle.call_timer()
        except InvalidHandle:
            return
        tmr.callback()
    return run


def _take(sub) -> Callable[[], None]:
    def run():
        try:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
        except InvalidHandle:
            return
        if taken is None:
            return
        if sub._callback_type is sub.CallbackType.MessageOnly:
            sub.callback(taken[0])
        else:
            sub.callback(*taken)
    return run


def _serve(srv) -> Callable[[], None]:
    def run():
        try:
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
        except InvalidHandle:
            return
        if header is not None:
            srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
    return run


def spin_node(make: Callable[[], Node], name: str, argv: list[str] | None = None,
              on_stop: Callable[[Node], None] | None = None) -> int:
    """Create the node, spin it on a PipelineExecutor until SIGINT or SIGTERM, and shut
    down; 0 on a normal stop, 2 (with the reason on stderr) when it cannot start or fails.
    ``on_stop(node)`` runs before the node is destroyed, however it stopped (the recorder
    closes its recording there).

    SIGINT and SIGTERM raise KeyboardInterrupt in the main thread (Python's own handlers;
    rclpy's are not installed): a node told to stop while idle in a wait hung in about half
    the tries under rclpy's handlers, in rcl_wait, where the wait's bounded timeout
    (MAX_WAIT_S) now brings the interrupt within half a second."""
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = make()
        executor = PipelineExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in previous.items():  # a second signal now stops the clean-up
            signal.signal(sig, handler)
        if node is not None:
            if on_stop is not None:
                on_stop(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")
