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
test/test_executor.py checks the semantics it keeps.
"""

from __future__ import annotations

import inspect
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
from rclpy.utilities import timeout_sec_to_nsec


class _Plan:
    """What one executor waits on, until an entity is added or removed."""

    def __init__(self, executor: "PipelineExecutor"):
        nodes = executor.get_nodes()
        self.subscriptions = [s for n in nodes for s in n.subscriptions]
        self.timers = [t for n in nodes for t in n.timers]
        self.services = [s for n in nodes for s in n.services]
        callbacks = ([s.callback for s in self.subscriptions] + [t.callback for t in self.timers]
                     + [s.callback for s in self.services])
        self.simple = not any(list(n.clients) or list(n.waitables) or list(n.guards)
                              for n in nodes) \
            and not any(inspect.iscoroutinefunction(c) for c in callbacks)
        self.guards = [executor._guard, executor._sigint_gc]
        self.wait_set = _rclpy.WaitSet(len(self.subscriptions), len(self.guards),
                                       len(self.timers), 0, len(self.services), 0,
                                       executor.context.handle)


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
            left = -1.0 if deadline is None else max(0.0, deadline - time.monotonic())
            self._wait(self._plan, left)
            if deadline is not None and time.monotonic() >= deadline:
                break
        if self._ready:
            self._ready.popleft()()

    def _wait(self, plan: _Plan, timeout: float) -> None:
        ws = plan.wait_set
        ws.clear_entities()
        try:
            for sub in plan.subscriptions:
                ws.add_subscription(sub.handle)
            for gc in plan.guards:
                ws.add_guard_condition(gc.handle)
            for tmr in plan.timers:
                ws.add_timer(tmr.handle)
            for srv in plan.services:
                ws.add_service(srv.handle)
        except InvalidHandle:  # destroyed since the plan was made
            self._plan = None
            return
        with self.context.handle:
            ws.wait(timeout_sec_to_nsec(timeout))
        if self._is_shutdown:
            return
        if not self.context.ok():
            raise ExternalShutdownException()
        timers = set(ws.get_ready_entities("timer"))
        subs = set(ws.get_ready_entities("subscription"))
        services = set(ws.get_ready_entities("service"))
        self._ready.extend(_timer(t) for t in plan.timers if t.handle.pointer in timers)
        self._ready.extend(_take(s) for s in plan.subscriptions if s.handle.pointer in subs)
        self._ready.extend(_serve(s) for s in plan.services if s.handle.pointer in services)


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


def spin_node(make: Callable[[], Node], name: str, argv: list[str] | None = None) -> int:
    """Create the node, spin it on a PipelineExecutor until SIGINT or SIGTERM, and shut
    down; 0 on a normal stop, 2 (with the reason on stderr) when it cannot start."""
    rclpy.init(args=argv)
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
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
