"""bag_player: plays a rosbag2 recording (mcap or sqlite3 folder, or a bare .mcap file).

Messages are read with rosbags and published as the serialized bytes the bag holds (rclpy
``publish(bytes)``), so nothing is re-encoded. Each topic keeps its recorded type; its QoS is
the package's choice for that topic (ego_pose_ros.ros.qos).

Parameters:
  bag (string, required)        the recording
  rate (double, 1.0)            playback speed; 0.0 plays as fast as possible or, with
                                pace_topic, as fast as the graph keeps up
  pace_topic (string, "")       a topic of the graph's output (e.g. /ego/pose/joint_states):
                                an image is published only while fewer than max_in_flight
                                images are still without an output message
  pace_type (string, "sensor_msgs/msg/JointState")  its message type
  max_in_flight (int, 2)        images ahead of the graph's output
  pace_timeout_s (double, 2.0)  give up waiting for one output after this long (a frame the
                                graph dropped), with a warning
  loop (bool, false)            start again at the end, each pass's header stamps (and
                                /clock) moved on by the recording's length and one frame, so
                                that time keeps going forward for the nodes downstream
  passes (int, 1)               without loop: play this many passes so, then stop (a
                                60-second replay of a 6-second sample: 10)
  verify (bool, true)           read the whole recording once before playing: a damaged one
                                is refused (exit 2, where the damage starts) before anything
                                is published, instead of stopping half-way
  start_offset (double, 0.0)    seconds of the recording to skip
  topics (string, "")           comma-separated topics to play; empty plays all
  reliable_sensors (bool, false)  publish the sensor topics (/camera/*, /vio/*) reliable
                                (qos.REPLAY_SENSOR) instead of sensor-data QoS; best-effort
                                subscribers still match, reliable ones lose no frame
  publish_clock (bool, true)    publish /clock (rosgraph_msgs/Clock) with the bag time
  wait_for_subscribers (string, "")  comma-separated topics that must each have a
                                subscriber before playing (``topic:N``: N of them): the
                                player's own topics, or any other of the graph (the
                                estimator's, so that a graph started all at once, as a
                                launch file does, loses no frame to a node still starting)
  wait_timeout_s (double, 30.0) how long to wait for them; then play anyway, with a warning
  start_delay (double, 0.5)     seconds to wait after that, for every publisher downstream
                                to match its subscribers
Transient-local topics (/take/info) are published first, before waiting: nodes that learn
from them what to subscribe to (object names) can do so before the playback starts.

Names: a recording holds names without a namespace (/camera/image_raw); the player publishes
each, and subscribes to ``pace_topic``, relative to its own namespace (``--ros-args -r
__ns:=/wearer1`` plays into /wearer1/camera/image_raw), as every node of the package names its
topics, so that a graph pushed into a namespace stays whole. /clock stays global.

Publishes: the recording's topics; /clock. The node exits with code 0 when the recording has
played (its passes; never with loop), 2 when the recording cannot be read.
"""

from __future__ import annotations

import sys
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rosgraph_msgs.msg import Clock

from ego_pose_ros.recording import (cdr_header_stamp, check_complete, has_header, loop_period_ns,
                                    open_reader, with_header_stamp)
from ego_pose_ros.ros import convert, qos
from ego_pose_ros.ros.node import PipelineNode, message_class, relative
from ego_pose_ros.ros.params import declare
from ego_pose_ros.ros.spin import PipelineExecutor

IMAGE_TOPICS = ("/camera/image_raw", "/camera/image_raw/compressed")


@dataclass(frozen=True)
class Params:
    bag: str = ""
    rate: float = 1.0
    loop: bool = False
    passes: int = 1
    start_offset: float = 0.0
    topics: str = ""
    publish_clock: bool = True
    reliable_sensors: bool = False
    start_delay: float = 0.5
    wait_for_subscribers: str = ""
    wait_timeout_s: float = 30.0
    pace_topic: str = ""
    pace_type: str = "sensor_msgs/msg/JointState"
    max_in_flight: int = 2
    pace_timeout_s: float = 2.0
    verify: bool = True

    def validate(self) -> str | None:
        if not self.bag:
            return "parameter 'bag' is required: the recording to play"
        if self.rate < 0.0:
            return f"rate must be >= 0.0 (0.0: as fast as possible), found {self.rate}"
        if self.start_offset < 0.0:
            return f"start_offset must be >= 0.0 s, found {self.start_offset}"
        if self.max_in_flight < 1:
            return f"max_in_flight must be >= 1, found {self.max_in_flight}"
        if self.passes < 1:
            return f"passes must be >= 1, found {self.passes}"
        return None


class BagPlayer(PipelineNode):
    def __init__(self):
        super().__init__("bag_player")
        self.params = declare(self, Params)
        topics = {t.strip() for t in self.params.topics.split(",") if t.strip()}
        self.path = Path(self.params.bag)
        if self.params.verify:  # a damaged recording is refused before anything is played
            check_complete(self.path)
        self._stack = ExitStack()
        self.reader = self._stack.enter_context(open_reader(self.path))
        self.connections = [c for c in self.reader.connections if not topics or c.topic in topics]
        if not self.connections:
            raise RuntimeError(f"{self.path}: none of the topics {sorted(topics)} is recorded")
        self.publishers_ = {}
        for c in self.connections:
            if c.topic not in self.publishers_:
                self.publishers_[c.topic] = self.create_publisher(
                    message_class(c.msgtype), relative(c.topic),
                    qos.for_topic(c.topic, self.params.reliable_sensors))
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) \
            if self.params.publish_clock else None
        self.played = 0
        self.passes = 0
        self.stamped = {c.id: has_header(c.msgtype) for c in self.connections}
        self.images_sent = 0
        self.outputs_seen = 0
        self.pace_skips = 0
        if self.params.pace_topic:
            self.create_subscription(message_class(self.params.pace_type),  # counted only
                                     relative(self.params.pace_topic), self._on_output,
                                     qos.PIPELINE,
                                     raw=True)

    def _on_output(self, _msg) -> None:
        self.outputs_seen += 1

    def pace(self) -> None:
        """Hold the next image until the graph's output is at most max_in_flight behind."""
        deadline = time.monotonic() + self.params.pace_timeout_s
        while self.images_sent - self.outputs_seen - self.pace_skips >= self.params.max_in_flight:
            # spin_once returns as soon as an output arrives: a long timeout costs no latency,
            # and a short one would keep the player polling the wait set (a profile showed
            # half of the player's CPU there)
            self.executor.spin_once(timeout_sec=max(0.0, min(0.1, deadline - time.monotonic())))
            if time.monotonic() > deadline:
                self.pace_skips += 1  # the graph dropped one: do not wait for it again
                self.get_logger().warning("no output for an image within pace_timeout_s",
                                          throttle_duration_sec=2.0)
                deadline = time.monotonic() + self.params.pace_timeout_s

    def subscriber_count(self, topic: str) -> int:
        """Subscribers of a topic this player publishes (matched to its publisher), or of
        any other topic of its namespace (on the graph)."""
        if topic in self.publishers_:
            return self.publishers_[topic].get_subscription_count()
        return self.count_subscribers(relative(topic))

    def wait_for_subscribers(self) -> None:
        wanted = {}
        for item in (t.strip() for t in self.params.wait_for_subscribers.split(",")):
            if item:
                topic, _, count = item.partition(":")
                wanted[topic] = int(count) if count.isdigit() else 1
        deadline = time.monotonic() + self.params.wait_timeout_s
        while wanted and time.monotonic() < deadline:
            wanted = {t: n for t, n in wanted.items() if self.subscriber_count(t) < n}
            time.sleep(0.05)
        if wanted:
            self.get_logger().warning(f"too few subscribers on {sorted(wanted)} after "
                                      f"{self.params.wait_timeout_s} s: playing anyway")

    def publish_latched(self) -> None:
        """Publish the transient-local topics' messages now, ahead of the playback."""
        latched = [c for c in self.connections if c.topic in qos.LATCHED_TOPICS]
        self.latched_done = {c.topic for c in latched}
        if not latched:
            return  # (rosbags reads every connection when given none)
        for conn, stamp, raw in self.reader.messages(connections=latched):
            self.publishers_[conn.topic].publish(bytes(raw))
            self.played += 1

    def play_once(self) -> None:
        start_ns = self.reader.start_time + int(self.params.start_offset * 1e9)
        shift = self.passes * loop_period_ns(start_ns, self.reader.end_time)
        self.passes += 1
        wall0 = time.perf_counter()
        skip = getattr(self, "latched_done", set())
        self.latched_done = set()  # a loop plays them again
        for conn, stamp, raw in self.reader.messages(connections=self.connections,
                                                     start=start_ns):
            if conn.topic in skip:
                continue
            offset = stamp - start_ns  # into this pass
            if shift:
                if self.stamped[conn.id]:
                    raw = with_header_stamp(raw, cdr_header_stamp(raw) + shift)
                stamp += shift
            if self.params.rate > 0.0:
                due = wall0 + offset / 1e9 / self.params.rate
                wait = due - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            is_image = conn.topic in IMAGE_TOPICS
            if is_image and self.params.pace_topic:
                self.pace()
            if self.clock_pub is not None:
                self.clock_pub.publish(Clock(clock=convert.ns_to_stamp(stamp)))
            self.publishers_[conn.topic].publish(bytes(raw))
            self.played += 1
            self.images_sent += is_image

    def flush(self, timeout_s: float = 2.0) -> None:
        """Wait until reliable subscribers have every message, before the process ends."""
        for pub in self.publishers_.values():
            pub.wait_for_all_acked(Duration(seconds=timeout_s))

    def close(self) -> None:
        self._stack.close()


def main(argv: list[str] | None = None) -> int:
    rclpy.init(args=argv)
    node = None
    code = 0
    try:
        node = BagPlayer()
        executor = PipelineExecutor()  # spun only while pacing (BagPlayer.pace)
        executor.add_node(node)
        node.publish_latched()
        node.wait_for_subscribers()
        time.sleep(node.params.start_delay)
        node.get_logger().info(f"playing {node.path} ({len(node.publishers_)} topics) at rate "
                               f"{node.params.rate or 'as fast as possible'}")
        while True:
            node.play_once()
            if not node.params.loop and node.passes >= node.params.passes:
                break
        node.flush()
        node.get_logger().info(f"played {node.played} messages")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:
        # A recording that cannot be read: say so and stop. Unless SIGINT or SIGTERM shut the
        # context down and a publish in flight failed for it: that is a stop, not an error.
        if rclpy.ok():
            print(f"bag_player: error: {exc}", file=sys.stderr)
            code = 2
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
