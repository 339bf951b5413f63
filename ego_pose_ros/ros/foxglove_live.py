"""The running estimate, live in Foxglove: ROS topics forwarded to a Foxglove WebSocket server.

``ego_pose run --foxglove [PORT]`` starts the foxglove-sdk WebSocket server (loopback by
default, ws://127.0.0.1:PORT) and forwards the estimator's outputs to it as they come: each
topic a channel of the same name, its messages the CDR bytes the graph carries (encoding
``cdr``) with their ROS 2 message definition (``ros2msg``, from the rosbags typestore), which
is how Foxglove reads ROS 2 natively (no conversion here). Open Foxglove, "Open connection",
"Foxglove WebSocket", that URL; docs/foxglove_layout.json lays out the panels.
"""

from __future__ import annotations

from rosbags.typesys import Stores, get_typestore

from ego_pose_ros.recording import cdr_header_stamp, has_header
from ego_pose_ros.ros import qos
from ego_pose_ros.ros.node import message_class, relative

LIVE_TOPICS = {
    "/ego/pose/skeleton": "visualization_msgs/msg/MarkerArray",
    "/ego/pose/bodies": "geometry_msgs/msg/PoseArray",
    "/ego/pose/root": "geometry_msgs/msg/PoseStamped",
    "/ego/pose/joint_states": "sensor_msgs/msg/JointState",
    "/ego/kinematic/root": "geometry_msgs/msg/PoseStamped",
    "/ego/head/pose": "geometry_msgs/msg/PoseStamped",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
DEFAULT_PORT = 8765


def ros2_schema(msgtype: str) -> bytes:
    """The ROS 2 message definition of a type with its dependencies (the ros2msg schema
    MCAP and Foxglove read)."""
    return get_typestore(Stores.ROS2_JAZZY).generate_msgdef(msgtype, ros_version=2)[0].encode()


class FoxgloveLive:
    """Forwards ``topics`` (name -> type) of ``node``'s namespace to a Foxglove WebSocket
    server on ``host``:``port`` (0: any free port; :attr:`port` says which)."""

    def __init__(self, node, port: int = DEFAULT_PORT, host: str = "127.0.0.1",
                 topics: dict[str, str] | None = None):
        import foxglove

        self.server = foxglove.start_server(name="ego_pose_ros", host=host, port=port)
        self.port = self.server.port
        self.forwarded: dict[str, int] = {}
        self.channels = {}
        self.stamped: dict[str, str | None] = {}
        for topic, msgtype in (topics or LIVE_TOPICS).items():
            self.stamped[topic] = "header" if has_header(msgtype) else (
                "first" if msgtype == "visualization_msgs/msg/MarkerArray" else None)
            channel = foxglove.Channel(topic, message_encoding="cdr", schema=foxglove.Schema(
                name=msgtype, encoding="ros2msg", data=ros2_schema(msgtype)))
            self.channels[topic] = channel
            self.forwarded[topic] = 0
            profile = qos.RELIABLE if topic != "/diagnostics" else 10
            node.create_subscription(message_class(msgtype),
                                     topic if topic == "/diagnostics" else relative(topic),
                                     lambda raw, t=topic: self._forward(t, raw), profile,
                                     raw=True)

    def _forward(self, topic: str, raw: bytes) -> None:
        # the image's stamp: the header's, or (a MarkerArray) its first marker's, which
        # follows the array's 4-byte length
        stamped = self.stamped[topic]
        raw = bytes(raw)
        if stamped == "header" and len(raw) >= 12:
            stamp = cdr_header_stamp(raw)
        elif stamped == "first" and len(raw) >= 16:
            stamp = cdr_header_stamp(raw[:4] + raw[8:])
        else:
            stamp = None
        self.channels[topic].log(raw, log_time=stamp or None)
        self.forwarded[topic] += 1

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def close(self) -> None:
        for channel in self.channels.values():
            channel.close()
        self.server.stop()
