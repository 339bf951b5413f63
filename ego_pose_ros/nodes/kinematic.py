"""kinematic_node: optical flow -> the kinematic pose (PoseReg), frame by frame.

Subscribes:
  /ego/flow (sensor_msgs/Image 32FC2, from camera_vio_node)  [reliable]
  /ego/head/pose (geometry_msgs/PoseStamped, world)  [reliable]: the VIO camera pose of each
      image (camera_vio_node, the flow's stamp). With ``anchor`` vio every frame's pose is
      placed on it (humanoid/placement.py: turned about the vertical and moved so that its
      head camera is where VIO says); with none only the first one is used, to start the
      root (the mean training pose's head camera at the VIO camera pose), and the
      regressor integrates its own root velocities from there, as the seed's PoseReg does
Publishes, stamped with the flow's (= the image's) stamp  [reliable]:
  /ego/kinematic/joint_states (sensor_msgs/JointState: the 54 hinge angles, rad, and
      velocities, rad/s, in the humanoid's order)
  /ego/kinematic/root (geometry_msgs/PoseStamped: pelvis pose, world)
  /ego/kinematic/context (sensor_msgs/Image 32FC1, 1 x D: the visual context phi_t)
  /ego/kinematic/head_integrated (geometry_msgs/PoseStamped, world: the head camera of the
      pose on the regressor's own integrated root, before placement on VIO; its motion
      against VIO's is lambda_t, the confidence physics_policy_node publishes)
  /diagnostics
Parameters:
  checkpoint (string, "")  the regressor checkpoint; empty: the shipped one
  threads (int, 1)         torch CPU threads (the network is small: one is fastest)
  anchor (string, "vio")   vio: place every pose on its frame's VIO camera pose; none: the
                           seed's dead-reckoned PoseReg
Flow waits for the head pose it needs (its own stamp's with vio, the first one with none),
up to 90 frames; flow with a stamp not after the last one, or of the wrong shape, is
skipped with a warning.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Image, JointState

from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.humanoid.placement import head_camera_pose
from ego_pose_ros.kinematic.infer import ANCHORS, KinematicEstimator, MeanPoseReference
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
    anchor: str = "vio"

    def validate(self) -> str | None:
        if self.threads < 1:
            return f"threads must be >= 1, found {self.threads}"
        if self.anchor not in ANCHORS:
            return f"anchor must be one of {ANCHORS}, found {self.anchor!r}"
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
        self.waiting: dict[int, np.ndarray] = {}  # stamp -> flow waiting for its head pose
        self.heads: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # stamp -> VIO camera pose
        self.anchored = self.params.anchor == "vio"
        self.counts = {"flow": 0, "published": 0, "skipped": 0, "malformed": 0}
        self.diag = Diagnostics(self)
        self.joints_pub = self.create_publisher(JointState, "ego/kinematic/joint_states",
                                                qos.PIPELINE)
        self.root_pub = self.create_publisher(PoseStamped, "ego/kinematic/root", qos.PIPELINE)
        self.context_pub = self.create_publisher(Image, "ego/kinematic/context", qos.PIPELINE)
        self.head_pub = self.create_publisher(PoseStamped, "ego/kinematic/head_integrated",
                                              qos.PIPELINE)
        self.scratch = mujoco.MjData(model)
        self.model = model
        self.create_subscription(Image, "ego/flow", self.on_flow, qos.PIPELINE)
        # the head pose places every frame (vio), or only the start (none: the subscription
        # goes once it has one)
        self.head_sub = self.create_subscription(PoseStamped, "ego/head/pose", self.on_head,
                                                 qos.PIPELINE)
        self.get_logger().info("kinematic_node ready (PoseReg, "
                               f"{self.estimator.payload['step']} training steps)")

    def on_head(self, msg: PoseStamped) -> None:
        if self.started and not self.anchored:
            return
        try:
            pos, quat = convert.pose_to_arrays(msg.pose)
        except convert.ConversionError as exc:
            self.counts["malformed"] += 1
            self.get_logger().warning(f"skipping a malformed head pose: {exc}",
                                      throttle_duration_sec=2.0)
            return
        if not self.started:
            start = self.reference.estimate(pos[None], quat[None])[0]
            self.estimator.reset(start)
            self.started = True
            if not self.anchored:  # taking one a frame would cost CPU for nothing
                self.destroy_subscription(self.head_sub)
        if self.anchored:
            self.heads[convert.stamp_to_ns(msg.header.stamp)] = (pos, quat)
            while len(self.heads) > MAX_WAITING:
                self.heads.pop(min(self.heads))
        self.drain()

    def drain(self) -> None:
        """Process the waiting flows, in stamp order, that have what they need: with vio
        their own stamp's head pose (a flow older than the newest one ready waits no more;
        it will be skipped), with none the start (flows that came before the first head pose
        start from its root too: a few frames' head motion)."""
        if not self.started:
            return
        if not self.anchored:
            for s in sorted(self.waiting):
                self.process(s, self.waiting.pop(s))
            return
        ready = self.waiting.keys() & self.heads.keys()
        if not ready:
            return
        newest = max(ready)
        for s in sorted(s for s in self.waiting if s <= newest):
            grid = self.waiting.pop(s)
            if s in self.heads:
                self.process(s, grid, self.heads.pop(s))
            else:
                self.counts["skipped"] += 1
        for s in [s for s in self.heads if s <= newest]:
            del self.heads[s]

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
        if self.started and not self.anchored:
            self.process(stamp, grid)
            return
        self.waiting[stamp] = grid
        while len(self.waiting) > MAX_WAITING:
            self.waiting.pop(min(self.waiting))
        self.drain()

    def process(self, stamp: int, grid: np.ndarray, camera=None) -> None:
        if stamp <= self.last_ns:
            self.counts["skipped"] += 1
            self.get_logger().warning(f"flow stamp {stamp} not after the last: skipped",
                                      throttle_duration_sec=2.0)
            return
        try:
            out = self.estimator.step(grid, camera)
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
        head = head_camera_pose(L, self.model, self.scratch, out.integrated)
        self.head_pub.publish(convert.pose_stamped(*head, stamp, "world"))
        self.counts["published"] += 1
        self.diag.values.update(self.counts)


def main(argv: list[str] | None = None) -> int:
    return spin_node(KinematicNode, "kinematic_node", argv)


if __name__ == "__main__":
    sys.exit(main())
