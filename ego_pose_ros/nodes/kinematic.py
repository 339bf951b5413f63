"""kinematic_node: optical flow -> the kinematic pose (PoseReg), frame by frame.

Subscribes:
  /ego/flow (sensor_msgs/Image 32FC2, from camera_vio_node)  [sensor-data QoS]
  /ego/head/pose (geometry_msgs/PoseStamped, world)  [reliable]: the first one received
      places the root at the first frame (the mean training pose's head camera put at the
      VIO camera pose); later ones are not used by PoseReg, which integrates its own
      velocities, as in the seed, so the subscription is dropped once it has one
Publishes, stamped with the flow's (= the image's) stamp  [reliable]:
  /ego/kinematic/joint_states (sensor_msgs/JointState: the 54 hinge angles, rad, and
      velocities, rad/s, in the humanoid's order)
  /ego/kinematic/root (geometry_msgs/PoseStamped: pelvis pose, world)
  /ego/kinematic/context (sensor_msgs/Image 32FC1, 1 x D: the visual context phi_t)
  /diagnostics
Parameters:
  checkpoint (string, "")  the regressor checkpoint; empty: the shipped one
  threads (int, 1)         torch CPU threads (the network is small: one is fastest)
Flow that arrives before the first head pose waits for it (up to 90 frames); flow with a
stamp not after the last one, or of the wrong shape, is skipped with a warning.
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import dataclass

import numpy as np
import torch
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Image, JointState

from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.kinematic.evaluate import MeanPoseReference
from ego_pose_ros.kinematic.infer import KinematicEstimator
from ego_pose_ros.ros import convert, qos
from ego_pose_ros.ros.diagnostics import WARN, Diagnostics
from ego_pose_ros.ros.node import PipelineNode
from ego_pose_ros.ros.params import declare
from ego_pose_ros.ros.spin import spin_node

MAX_WAITING = 90  # flows kept while waiting for the first head pose (3 s)


@dataclass(frozen=True)
class Params:
    checkpoint: str = ""
    threads: int = 1

    def validate(self) -> str | None:
        if self.threads < 1:
            return f"threads must be >= 1, found {self.threads}"
        return None


class KinematicNode(PipelineNode):
    def __init__(self):
        super().__init__("kinematic_node")
        self.params = declare(self, Params)
        torch.set_num_threads(self.params.threads)
        model = load_model()
        self.layout = JointLayout.from_model(model)
        self.estimator = KinematicEstimator.from_checkpoint(self.params.checkpoint or None,
                                                            self.layout)
        self.reference = MeanPoseReference(model, self.layout, self.estimator)
        # the first call into torch is slow: make it now, not on the first frame
        self.estimator.reset_root(np.zeros(2), 0.0)
        self.estimator.step(np.zeros(self.estimator.cfg.flow_shape, np.float32))
        self.started = False
        self.last_ns = -1
        self.waiting: deque = deque(maxlen=MAX_WAITING)
        self.counts = {"flow": 0, "published": 0, "skipped": 0, "malformed": 0}
        self.diag = Diagnostics(self)
        self.joints_pub = self.create_publisher(JointState, "/ego/kinematic/joint_states",
                                                qos.PIPELINE)
        self.root_pub = self.create_publisher(PoseStamped, "/ego/kinematic/root", qos.PIPELINE)
        self.context_pub = self.create_publisher(Image, "/ego/kinematic/context", qos.PIPELINE)
        self.create_subscription(Image, "/ego/flow", self.on_flow, qos.PIPELINE)
        # the head pose places the start, once; the subscription goes when it has
        self.head_sub = self.create_subscription(PoseStamped, "/ego/head/pose", self.on_head,
                                                 qos.PIPELINE)
        self.get_logger().info("kinematic_node ready (PoseReg, "
                               f"{self.estimator.payload['step']} training steps)")

    def on_head(self, msg: PoseStamped) -> None:
        if self.started:
            return
        try:
            pos, quat = convert.pose_to_arrays(msg.pose)
        except convert.ConversionError as exc:
            self.counts["malformed"] += 1
            self.get_logger().warning(f"skipping a malformed head pose: {exc}",
                                      throttle_duration_sec=2.0)
            return
        start = self.reference.estimate(pos[None], quat[None])[0]
        self.estimator.reset(start)
        self.started = True
        self.destroy_subscription(self.head_sub)  # taking one a frame costs CPU for nothing
        # flows that came before it (its own message may have been published before this
        # subscription matched) start from this root too: a few frames' head motion
        while self.waiting:
            s, grid = self.waiting.popleft()
            self.process(s, grid)

    def on_flow(self, msg: Image) -> None:
        self.counts["flow"] += 1
        try:
            grid = convert.float_image_to_array(msg).transpose(2, 0, 1)
        except (convert.ConversionError, ValueError) as exc:
            self.counts["malformed"] += 1
            self.diag.level, self.diag.message = WARN, "malformed flow"
            self.get_logger().warning(f"skipping malformed flow: {exc}",
                                      throttle_duration_sec=2.0)
            return
        stamp = convert.stamp_to_ns(msg.header.stamp)
        if not self.started:
            self.waiting.append((stamp, grid))
            return
        self.process(stamp, grid)

    def process(self, stamp: int, grid: np.ndarray) -> None:
        if stamp <= self.last_ns:
            self.counts["skipped"] += 1
            self.get_logger().warning(f"flow stamp {stamp} not after the last: skipped",
                                      throttle_duration_sec=2.0)
            return
        try:
            out = self.estimator.step(grid)
        except ValueError as exc:
            self.counts["malformed"] += 1
            self.get_logger().warning(f"skipping flow the regressor refuses: {exc}",
                                      throttle_duration_sec=2.0)
            return
        self.last_ns = stamp
        L = self.layout
        self.joints_pub.publish(convert.joint_state(L.joint_names, L.joint_angles(out.qpos),
                                                    L.joint_velocities(out.qvel), stamp))
        self.root_pub.publish(convert.pose_stamped(L.root_pos(out.qpos), L.root_quat(out.qpos),
                                                   stamp, "world"))
        self.context_pub.publish(convert.array_to_float_image(out.phi[None], stamp, ""))
        self.counts["published"] += 1
        self.diag.values.update(self.counts)


def main(argv: list[str] | None = None) -> int:
    return spin_node(KinematicNode, "kinematic_node", argv)


if __name__ == "__main__":
    sys.exit(main())
