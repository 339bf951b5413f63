"""A small observer of a running graph, for the process that launches it (`ego_pose run`).

It waits until the graph's publishers and subscriptions are in place, counts what arrives on
chosen topics (and when, in wall-clock time), and reads the physics node's diagnostics.
"""

from __future__ import annotations

import time

import rclpy
from rclpy.signals import SignalHandlerOptions
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import CompressedImage, Image, JointState

from ego_pose_ros.ros import qos
from ego_pose_ros.ros.node import PipelineNode, without_namespace
from ego_pose_ros.recording import cdr_header_stamp
from ego_pose_ros.ros.spin import PipelineExecutor


class GraphWatch:
    def __init__(self, domain: int, namespace: str = "/", image_qos=qos.SENSOR):
        """``namespace``: the graph's; its topics are watched there, and the diagnostics of
        its nodes only, by node name. ``image_qos``: the images' subscription (best effort
        by default, as the camera node's; qos.REPLAY_SENSOR to count every image a reliable
        replay sends)."""
        self.context = rclpy.Context()
        # rclpy's signal handlers are not installed (as in the nodes, ros/spin.py): under them
        # a process told to stop while waiting could miss the interrupt
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = PipelineNode("ego_pose_run_watch", context=self.context,
                                 namespace=namespace)
        self.executor = PipelineExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.outputs: dict[int, float] = {}  # image stamp -> wall time of the estimate
        self.inputs: dict[int, float] = {}  # image stamp -> wall time the image arrived
        self.diagnostics: dict[str, dict] = {}
        # images and estimates only for their stamps: taken as CDR bytes, not deserialised
        self.node.create_subscription(JointState, "ego/pose/joint_states", self._on_pose,
                                      qos.RELIABLE, raw=True)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        for cls, topic in ((Image, "camera/image_raw"),
                           (CompressedImage, "camera/image_raw/compressed")):
            self.node.create_subscription(cls, topic, self._on_image, image_qos, raw=True)

    def _on_image(self, raw: bytes) -> None:
        self.inputs.setdefault(cdr_header_stamp(raw), time.monotonic())

    def latencies_ms(self) -> list[float]:
        """Image arrival to estimate arrival, here, for the frames seen at both ends."""
        return [(self.outputs[s] - self.inputs[s]) * 1000.0 for s in self.outputs
                if s in self.inputs]

    def _on_pose(self, raw: bytes) -> None:
        self.outputs.setdefault(cdr_header_stamp(raw), time.monotonic())

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            name = without_namespace(status.name, self.node.get_namespace())
            if name is not None and name.count("/") == 1:  # a node of this namespace
                self.diagnostics[name.lstrip("/")] = {kv.key: kv.value for kv in status.values}

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def wait_for(self, publishers: dict[str, int], subscribers: dict[str, int],
                 timeout: float, alive=lambda: True) -> list[str]:
        """Spin until each topic has its publishers and subscribers; returns what is still
        missing when ``timeout`` ran out or ``alive()`` turned False."""
        deadline = time.monotonic() + timeout
        missing = []
        while time.monotonic() < deadline and alive():
            missing = [f"{t}: {self.node.count_publishers(t)}/{n} publishers"
                       for t, n in publishers.items() if self.node.count_publishers(t) < n]
            missing += [f"{t}: {self.node.count_subscribers(t)}/{n} subscribers"
                        for t, n in subscribers.items() if self.node.count_subscribers(t) < n]
            if not missing:
                return []
            self.spin(0.1)
        return missing or ["a node exited"]

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# the per-frame output of the first two nodes (the physics node's: GraphWatch's estimates)
STAGES = {"camera_vio_node": ("ego/head/pose", PoseStamped),
          "kinematic_node": ("ego/kinematic/joint_states", JointState)}


class StageWatch(GraphWatch):
    """GraphWatch that also times each stage's per-frame output (``stages``: node name ->
    arrival time by image stamp), for `ego_pose soak`."""

    def __init__(self, domain: int, namespace: str = "/", image_qos=qos.SENSOR):
        super().__init__(domain, namespace, image_qos)
        self.stages: dict[str, dict[int, float]] = {n: {} for n in STAGES}
        for name, (topic, cls) in STAGES.items():
            self.node.create_subscription(
                cls, topic, lambda raw, n=name: self.stages[n].setdefault(
                    cdr_header_stamp(raw), time.monotonic()), qos.PIPELINE, raw=True)
