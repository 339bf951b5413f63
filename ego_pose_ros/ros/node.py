"""The base of every node in the package: rclpy's Node without its per-endpoint QoS event
handlers.

rclpy gives every publisher and subscription two event handlers by default (callbacks that
log an incompatible QoS or an incompatible type once, when such an endpoint appears). Each
is a Python waitable, and rclpy's single-threaded executor walks every waitable of the node
each time it wakes for a message: in a node with 6 subscriptions and 8 publishers, taking
one PoseStamped cost 0.90-0.99 ms of CPU with them and 0.58-0.61 ms without
(docs/PERFORMANCE.md). Here endpoints are created without them, and
:meth:`PipelineNode.check_endpoints` looks for the same problems once a second from the graph
(``rclpy.qos.qos_check_compatible`` on the endpoints of a topic where fewer matched ours than
the graph has), logging a warning once per incompatible endpoint.
"""

from __future__ import annotations

import importlib

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import QoSCompatibility, qos_check_compatible

ENDPOINT_CHECK_PERIOD_S = 1.0


def type_name(msg_type) -> str:
    """sensor_msgs.msg.Image -> 'sensor_msgs/msg/Image' (the graph's spelling)."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def message_class(msgtype: str):
    """'sensor_msgs/msg/Image' -> the rclpy message class (ImportError or AttributeError
    when this Python has no such type)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def relative(topic: str) -> str:
    """A topic name as a node of the package uses it: relative, so that it resolves in the
    node's namespace ('/camera/image_raw' and 'camera/image_raw' both give the latter)."""
    return topic.lstrip("/")


def without_namespace(topic: str, namespace: str) -> str | None:
    """A fully qualified topic name as it is named outside ``namespace`` (a recording's
    name): '/wearer1/ego/flow' in '/wearer1' -> '/ego/flow'; None for a topic outside the
    namespace. The root namespace '/' holds every topic."""
    if namespace in ("", "/"):
        return topic
    prefix = namespace.rstrip("/") + "/"
    return "/" + topic[len(prefix):] if topic.startswith(prefix) else None


class PipelineNode(Node):
    def __init__(self, name: str, check_period_s: float | None = ENDPOINT_CHECK_PERIOD_S,
                 **kwargs):
        super().__init__(name, **kwargs)
        self.incompatible: dict[tuple, str] = {}  # (topic, other node, our side) -> reason
        self._reported: set[tuple] = set()  # endpoint gids already warned about
        self._unnamed: set[tuple] = set()  # endpoint gids seen once before their node's name
        if check_period_s is not None:
            self.create_timer(check_period_s, self.check_endpoints)

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        kwargs.setdefault("event_callbacks",
                          SubscriptionEventCallbacks(use_default_callbacks=False))
        return super().create_subscription(msg_type, topic, callback, qos_profile, **kwargs)

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        kwargs.setdefault("event_callbacks", PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(msg_type, topic, qos_profile, **kwargs)

    def check_endpoints(self) -> None:
        """Warn once about each endpoint of another node that cannot talk to one of ours: a
        QoS that does not match, or another message type on the same topic. Only a topic
        with more endpoints in the graph than have matched ours is looked at closely (a
        count is a few microseconds, the endpoints' QoS tens)."""
        ours = self.get_fully_qualified_name()
        sides = [("subscription", s, s.get_publisher_count, self.count_publishers,
                  self.get_publishers_info_by_topic) for s in self.subscriptions]
        sides += [("publisher", p, p.get_subscription_count, self.count_subscribers,
                   self.get_subscriptions_info_by_topic) for p in self.publishers]
        for side, endpoint, matched, present, infos in sides:
            topic = endpoint.topic_name
            if present(topic) <= matched():
                continue
            for info in infos(topic):
                gid = tuple(info.endpoint_gid)
                if gid in self._reported:
                    continue
                named = not info.node_name.startswith("_NODE_NAME_UNKNOWN")
                other = f"{info.node_namespace.rstrip('/')}/{info.node_name}" if named else \
                    "an endpoint without a ROS node name"
                if other == ours:
                    continue
                if not named and gid not in self._unnamed:
                    self._unnamed.add(gid)  # its node's name may arrive a little later
                    continue
                problem = self._problem(side, endpoint, info)
                if problem:
                    self._reported.add(gid)
                    self.incompatible[(topic, other, side)] = problem
                    self.get_logger().warning(f"{other} on topic '{topic}' cannot talk to our "
                                              f"{side}: {problem}")

    @staticmethod
    def _problem(side: str, endpoint, info) -> str | None:
        msg_type = getattr(endpoint, "msg_type", None)
        if msg_type is not None and info.topic_type != type_name(msg_type):
            return f"type {info.topic_type}, ours is {type_name(msg_type)}"
        pub_qos, sub_qos = ((info.qos_profile, endpoint.qos_profile) if side == "subscription"
                            else (endpoint.qos_profile, info.qos_profile))
        compatibility, reason = qos_check_compatible(pub_qos, sub_qos)
        if compatibility == QoSCompatibility.ERROR:
            reason = reason.strip().removeprefix("ERROR:").strip().rstrip(";")
            return f"incompatible QoS, no messages will pass ({reason})"
        return None
