"""A /diagnostics publisher that every node uses the same way."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


class Diagnostics:
    def __init__(self, node: Node, period_s: float = 1.0):
        self.node = node
        self.values: dict[str, object] = {}
        self.level = OK
        self.message = "ok"
        self.pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        node.create_timer(period_s, self.publish)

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
