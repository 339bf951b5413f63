"""physics_policy_node: the simulated humanoid tracking the kinematic pose, among the objects.

Subscribes  [reliable]:
  /ego/kinematic/joint_states, /ego/kinematic/root (kinematic_node): the target pose q_bar_t
  /ego/objects/<name>/pose (object_pose_node): where the objects are
  /take/info (std_msgs/String, transient-local): the objects' shapes
Publishes, stamped with the kinematic pose's (= the image's) stamp  [reliable]:
  /ego/pose/joint_states (sensor_msgs/JointState: hinge angles, rad; velocities, rad/s)
  /ego/pose/root (geometry_msgs/PoseStamped: pelvis, world)
  /ego/pose/bodies (geometry_msgs/PoseArray: every humanoid body, world, humanoid order)
  /ego/pose/skeleton (visualization_msgs/MarkerArray: joints and bones, for RViz/Foxglove)
  /ego/sim/objects/<name>/pose (geometry_msgs/PoseStamped: the simulated objects)
  /diagnostics (mode, fall resets, step time)
Parameters:
  mode (string, "zero_residual")  zero_residual: PD tracking of the kinematic pose with no
      residual (the stand-in until a policy checkpoint exists; every output says so in
      /diagnostics); "policy" is refused until the policy exists
Per kinematic frame: 15 physics steps of 1/450 s with PD torques towards q_bar_t. A fall
(head below 0.6 m) resets the humanoid to the kinematic pose and is counted.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass

import mujoco
import numpy as np
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from ego_pose_ros.dynamics.tracking import PDTracker
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.ros import convert, qos
from ego_pose_ros.ros.diagnostics import Diagnostics
from ego_pose_ros.ros.params import declare
from ego_pose_ros.ros.spin import spin_node
from ego_pose_ros.scene.assemble import build_scene
from ego_pose_ros.scene.objects import SceneObject

MODES = ("zero_residual",)
PENDING = 30


@dataclass(frozen=True)
class Params:
    mode: str = "zero_residual"

    def validate(self) -> str | None:
        if self.mode not in MODES:
            return (f"mode must be one of {MODES} (no policy checkpoint exists yet), found "
                    f"{self.mode!r}")
        return None


class PhysicsPolicyNode(Node):
    def __init__(self):
        super().__init__("physics_policy_node")
        self.params = declare(self, Params)
        self.humanoid = load_model()
        self.layout = JointLayout.from_model(self.humanoid)
        self.objects: list[SceneObject] = []
        self.estimates: dict[str, tuple] = {}
        self.tracker: PDTracker | None = None
        self.scene_objects = None
        self.placed: set[str] = set()
        self.joints: dict[int, tuple] = {}
        self.roots: dict[int, tuple] = {}
        self.fall_resets = 0
        self.frames = 0
        self.step_ms: list[float] = []
        self.diag = Diagnostics(self)
        self.diag.values["mode"] = self.params.mode
        self.joints_pub = self.create_publisher(JointState, "/ego/pose/joint_states", qos.PIPELINE)
        self.root_pub = self.create_publisher(PoseStamped, "/ego/pose/root", qos.PIPELINE)
        self.bodies_pub = self.create_publisher(PoseArray, "/ego/pose/bodies", qos.PIPELINE)
        self.skeleton_pub = self.create_publisher(MarkerArray, "/ego/pose/skeleton",
                                                  qos.PIPELINE)
        self.sim_object_pubs: dict[str, object] = {}
        self.create_subscription(JointState, "/ego/kinematic/joint_states", self.on_joints,
                                 qos.PIPELINE)
        self.create_subscription(PoseStamped, "/ego/kinematic/root", self.on_root, qos.PIPELINE)
        self.create_subscription(String, "/take/info", self.on_info, qos.LATCHED)
        self.parents = [int(self.humanoid.body_parentid[b]) for b in self.layout.body_ids]
        self.get_logger().info(f"physics_policy_node in mode {self.params.mode}")

    # -- inputs ------------------------------------------------------------------------
    def on_info(self, msg: String) -> None:
        if self.objects:
            return
        try:
            described = json.loads(msg.data).get("objects", [])
            self.objects = [SceneObject.from_description(d) for d in described]
        except (ValueError, AttributeError) as exc:
            self.get_logger().warning(f"unreadable /take/info, simulating no objects: {exc}")
            return
        for obj in self.objects:
            self.create_subscription(PoseStamped, f"/ego/objects/{obj.name}/pose",
                                     lambda m, n=obj.name: self.on_object(n, m), qos.PIPELINE)
            self.sim_object_pubs[obj.name] = self.create_publisher(
                PoseStamped, f"/ego/sim/objects/{obj.name}/pose", qos.PIPELINE)
        self.tracker = None  # rebuild the scene with them at the next frame

    def on_object(self, name: str, msg: PoseStamped) -> None:
        try:
            self.estimates[name] = convert.pose_to_arrays(msg.pose)
        except convert.ConversionError as exc:
            self.get_logger().warning(f"malformed pose of {name}: {exc}",
                                      throttle_duration_sec=2.0)

    def on_joints(self, msg: JointState) -> None:
        try:
            angles, _ = convert.joint_state_to_arrays(msg, self.layout.joint_names)
        except convert.ConversionError as exc:
            self.get_logger().warning(f"malformed kinematic joint state: {exc}",
                                      throttle_duration_sec=2.0)
            return
        self._pair(self.joints, convert.stamp_to_ns(msg.header.stamp), angles)

    def on_root(self, msg: PoseStamped) -> None:
        try:
            pose = convert.pose_to_arrays(msg.pose)
        except convert.ConversionError as exc:
            self.get_logger().warning(f"malformed kinematic root: {exc}",
                                      throttle_duration_sec=2.0)
            return
        self._pair(self.roots, convert.stamp_to_ns(msg.header.stamp), pose)

    def _pair(self, store: dict, stamp: int, value) -> None:
        store[stamp] = value
        for s in sorted(set(self.joints) & set(self.roots)):
            angles, (pos, quat) = self.joints.pop(s), self.roots.pop(s)
            self.step(s, self.layout.compose_qpos(pos, quat, angles))
        for d in (self.joints, self.roots):
            while len(d) > PENDING:
                d.pop(min(d))

    # -- simulation --------------------------------------------------------------------
    def _build(self, q_bar: np.ndarray) -> None:
        placed = []
        for obj in self.objects:
            if obj.name in self.estimates:
                pos, quat = self.estimates[obj.name]
                obj.position = pos.copy()
                obj.yaw = float(2 * np.arctan2(quat[3], quat[0]))
                placed.append(obj)
        model, self.scene_objects = build_scene(placed) if placed else (self.humanoid, None)
        self.tracker = PDTracker(model, self.layout)
        self.placed = {o.name for o in placed}
        self.tracker.reset(q_bar)
        if self.scene_objects is not None:
            for obj in placed:
                if obj.name in self.scene_objects.free_qpos:
                    self.tracker.set_free_body(self.scene_objects.free_qpos[obj.name],
                                               obj.position, obj.quat_wxyz())
            mujoco.mj_forward(self.tracker.model, self.tracker.data)

    def step(self, stamp: int, q_bar: np.ndarray) -> None:
        t0 = time.perf_counter()
        if self.tracker is None or (set(self.estimates) - self.placed):
            self._build(q_bar)  # first frame, or an object seen for the first time
        elif self.tracker.step(self.layout.joint_angles(q_bar)):
            self.fall_resets += 1
            self.tracker.reset(q_bar)
        self.step_ms.append((time.perf_counter() - t0) * 1000)
        self.frames += 1
        self.publish(stamp)
        self.diag.values.update({"mode": self.params.mode, "frames": self.frames,
                                 "fall_resets": self.fall_resets,
                                 "step_ms_p50": round(float(np.median(self.step_ms[-300:])), 3)})

    # -- outputs -----------------------------------------------------------------------
    def publish(self, stamp: int) -> None:
        L, tr = self.layout, self.tracker
        q, v = tr.humanoid_qpos(), tr.humanoid_qvel()
        self.joints_pub.publish(convert.joint_state(L.joint_names, L.joint_angles(q),
                                                    L.joint_velocities(v), stamp))
        self.root_pub.publish(convert.pose_stamped(L.root_pos(q), L.root_quat(q), stamp, "world"))
        header = convert.header(stamp, "world")
        pos = tr.data.xpos[L.body_ids]
        quat = tr.data.xquat[L.body_ids]
        self.bodies_pub.publish(PoseArray(header=header, poses=[
            convert.arrays_to_pose(p, r) for p, r in zip(pos, quat)]))
        self.skeleton_pub.publish(self.skeleton(header, pos))
        if self.scene_objects is not None:
            for name, body in zip(self.scene_objects.names, self.scene_objects.body_ids):
                if name in self.sim_object_pubs:
                    self.sim_object_pubs[name].publish(convert.pose_stamped(
                        tr.data.xpos[body], tr.data.xquat[body], stamp, "world"))

    def skeleton(self, header, pos: np.ndarray) -> MarkerArray:
        joints = Marker(header=header, ns="ego_pose", id=0, type=Marker.SPHERE_LIST,
                        action=Marker.ADD, pose=Pose(), frame_locked=False)
        joints.pose.orientation.w = 1.0
        joints.scale.x = joints.scale.y = joints.scale.z = 0.05
        joints.color = ColorRGBA(r=0.9, g=0.5, b=0.2, a=1.0)
        bones = Marker(header=header, ns="ego_pose", id=1, type=Marker.LINE_LIST,
                       action=Marker.ADD, pose=Pose())
        bones.pose.orientation.w = 1.0
        bones.scale.x = 0.02
        bones.color = ColorRGBA(r=0.2, g=0.6, b=0.9, a=1.0)
        index = {int(b): i for i, b in enumerate(self.layout.body_ids)}
        for i, p in enumerate(pos):
            joints.points.append(convert.arrays_to_pose(p, [1, 0, 0, 0]).position)
            parent = index.get(self.parents[i])
            if parent is not None:
                bones.points.append(convert.arrays_to_pose(pos[parent], [1, 0, 0, 0]).position)
                bones.points.append(convert.arrays_to_pose(p, [1, 0, 0, 0]).position)
        return MarkerArray(markers=[joints, bones])


def main(argv: list[str] | None = None) -> int:
    return spin_node(PhysicsPolicyNode, "physics_policy_node", argv)


if __name__ == "__main__":
    sys.exit(main())
