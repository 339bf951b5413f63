"""recorder: writes chosen topics to a rosbag2 recording (mcap storage).

Topics are found on the graph as they appear (every ``discovery_period_s``) and matched
against ``topics``: exact names, or prefixes ending in ``*``. Each subscription takes the
QoS its publishers offer (reliable when they all are, else best effort; transient-local
when they are). Messages are taken and written as the CDR bytes they came in, as
``ros2 bag record`` does (no deserialization in Python: the recorder's cost per message is
rclpy's take and the mcap write), at their header stamp (receive time for messages without
a header).

The recording is written under ``<output>.partial`` and moved to ``output`` when the node
stops: on SIGINT or SIGTERM (rclpy turns both into a shutdown) and when the graph around
it crashes, every message received so far is in the closed, readable recording.

Names: the recorder records the topics of its own namespace and writes them without it (in a
graph pushed into /wearer1, /wearer1/ego/flow is recorded as /ego/flow), so that a
recording reads the same whichever namespace it came from; ``topics`` names them so.

Parameters:
  output (string, required)          the recording folder to create (must not exist)
  topics (string, "/ego/*")          comma-separated names or name* prefixes (without the
                                     namespace)
  discovery_period_s (double, 0.5)   how often to look for new topics
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from ego_pose_ros.ros.node import PipelineNode, message_class, without_namespace
from ego_pose_ros.ros.params import declare
from ego_pose_ros.recording import RecordingWriter, cdr_header_stamp, has_header
from ego_pose_ros.ros.spin import spin_node


@dataclass(frozen=True)
class Params:
    output: str = ""
    topics: str = "/ego/*"
    discovery_period_s: float = 0.5

    def validate(self) -> str | None:
        if not self.output:
            return "parameter 'output' is required: the recording folder to create"
        if Path(self.output).exists():
            return f"output {self.output!r} exists already; expected a new path"
        if self.discovery_period_s <= 0.0:
            return f"discovery_period_s must be > 0, found {self.discovery_period_s}"
        return None


def _matches(topic: str, patterns: list[str]) -> bool:
    return any(topic.startswith(p[:-1]) if p.endswith("*") else topic == p for p in patterns)


class Recorder(PipelineNode):
    def __init__(self):
        super().__init__("recorder")
        self.params = declare(self, Params)
        self.patterns = [t.strip() for t in self.params.topics.split(",") if t.strip()]
        self.writer = RecordingWriter(self.params.output)
        self.subscribed: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.errors = 0
        self.create_timer(self.params.discovery_period_s, self.discover)
        self.discover()

    def _qos_for(self, topic: str) -> QoSProfile:
        infos = self.get_publishers_info_by_topic(topic)
        reliable = bool(infos) and all(
            i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = bool(infos) and all(
            i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        return QoSProfile(depth=100 if not latched else 1,
                          reliability=ReliabilityPolicy.RELIABLE if reliable
                          else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                          else DurabilityPolicy.VOLATILE)

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            name = without_namespace(topic, self.get_namespace())
            if topic in self.subscribed or name is None or not _matches(name, self.patterns) \
                    or not types:
                continue
            msgtype = types[0]
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError):
                self.get_logger().warning(f"cannot record {topic}: no Python type {msgtype}")
                self.subscribed[topic] = msgtype
                continue
            try:
                stamped = has_header(msgtype)
            except KeyError:
                self.get_logger().warning(f"cannot record {topic}: {msgtype} is not in the "
                                          f"ROS 2 Jazzy typestore")
                self.subscribed[topic] = msgtype
                continue
            self.create_subscription(cls, topic, lambda raw, t=name, mt=msgtype, h=stamped:
                                     self.on_message(t, mt, raw, h), self._qos_for(topic),
                                     raw=True)
            self.subscribed[topic] = msgtype
            self.get_logger().info(f"recording {topic} ({msgtype})")

    def on_message(self, topic: str, msgtype: str, raw: bytes, stamped: bool) -> None:
        try:
            stamp = cdr_header_stamp(raw) if stamped else self.get_clock().now().nanoseconds
            self.writer.write_serialized(topic, msgtype, raw, stamp)
            self.counts[topic] = self.counts.get(topic, 0) + 1
        except (ValueError, KeyError, TypeError) as exc:
            self.errors += 1
            self.get_logger().warning(f"could not record a message on {topic}: {exc}",
                                      throttle_duration_sec=2.0)

    def close(self) -> Path:
        return self.writer.close()


def _close(node: Recorder) -> None:
    path = node.close()
    total = sum(node.counts.values())
    print(f"recorder: wrote {total} messages on {len(node.counts)} topics to {path}",
          file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    return spin_node(Recorder, "recorder", argv, on_stop=_close)


if __name__ == "__main__":
    sys.exit(main())
