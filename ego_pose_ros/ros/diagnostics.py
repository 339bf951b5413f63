"""A /diagnostics publisher that every node uses the same way."""

from __future__ import annotations

import re
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
LOG_EVERY_S = 2.0  # the most often one kind of skipped message is logged
_NUMBER = re.compile(r"-?\d[\d.e+-]*")


class Diagnostics:
    def __init__(self, node: Node, period_s: float = 1.0):
        self.node = node
        self.values: dict[str, object] = {}
        self.level = OK
        self.message = "ok"
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._logged: dict[str, float] = {}  # kind of problem -> when it was last logged
        node.create_timer(period_s, self.publish)

    def skipped(self, what: str, reason: Exception | str) -> None:
        """A message the node skips because it does not hold what it should (the node
        counts it): the report goes to WARN, and the reason is logged, once per kind of
        problem (the reason with its numbers left out) every LOG_EVERY_S, so that a flood
        of one kind does not hide another."""
        self.level, self.message = WARN, f"skipped malformed {what}"
        kind = f"{what}: {_NUMBER.sub('#', str(reason))}"
        now = time.monotonic()
        if now - self._logged.get(kind, -LOG_EVERY_S) >= LOG_EVERY_S:
            if len(self._logged) > 256:  # bounded however varied the reasons
                self._logged.clear()
            self._logged[kind] = now
            self.node.get_logger().warning(f"skipping a malformed {what}: {reason}")

    def publish(self) -> None:
        # /diagnostics is the one global topic: the status names the node with its
        # namespace, so that two namespaced graphs' reports stay apart
        status = DiagnosticStatus(level=self.level, name=self.node.get_fully_qualified_name(),
                                  message=self.message, hardware_id="ego_pose_ros",
                                  values=[KeyValue(key=k, value=str(v))
                                          for k, v in self.values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)
