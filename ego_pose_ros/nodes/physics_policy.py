"""physics_policy_node: the simulated humanoid among the objects, driven by the policy.

Subscribes  [reliable]:
  /ego/kinematic/joint_states, /ego/kinematic/root (kinematic_node): the target pose q_bar_t
  /ego/kinematic/context (kinematic_node, 32FC1 1 x D): the visual context phi_t (mode policy)
  /ego/objects/<name>/pose (object_pose_node): where the objects are
  /ego/head/pose (camera_vio_node): the VIO camera pose of each frame, which the fail-safe
      checks the simulated head camera against
  /ego/kinematic/head_integrated (kinematic_node): the head camera of the regressor's own
      integrated pose, for the confidence
  /take/info (std_msgs/String, transient-local): the objects' shapes
Publishes, stamped with the kinematic pose's (= the image's) stamp  [reliable]:
  /ego/pose/joint_states (sensor_msgs/JointState: hinge angles, rad; velocities, rad/s)
  /ego/pose/root (geometry_msgs/PoseStamped: pelvis, world)
  /ego/pose/bodies (geometry_msgs/PoseArray: every humanoid body, world, humanoid order)
  /ego/pose/skeleton (visualization_msgs/MarkerArray: joints and bones, for RViz/Foxglove)
  /ego/sim/objects/<name>/pose (geometry_msgs/PoseStamped: the simulated objects)
  /ego/pose/confidence (geometry_msgs/Vector3Stamped, per frame: x = lambda_t in [0, 1],
      exp(-lambda_scale y), how far the regressor's motion agrees with VIO's (1: fully);
      y = its gap |h_lv_hat - h_lv|^2 ((m/s)^2: the integrated head camera's linear velocity
      against VIO's, camera frame, backward differences); z = the simulated head camera's
      distance from VIO (m))
  /diagnostics (mode, checkpoint, fall resets, fail-safe resets, the mean residual root force
      and torque per frame (ours_rfc checkpoints; 0 otherwise), step time, lambda_t; with
      adapt: windows handed over, rounds taken in, the worker's state)
Parameters:
  mode (string, "policy")  policy: the residual policy of ``checkpoint`` on the kinematic pose;
      zero_residual: plain PD tracking of the kinematic pose (the baseline)
  checkpoint (string, "")  policy checkpoint; empty: the shipped one
  objects_file (string, "")  the object catalog (YAML, scene/catalog.py), for live input
      without /take/info: the objects' shapes from the start
  lambda_scale (double, 17.0)  k_lambda of the confidence (dynamics/reward.py)
  adapt (bool, false)  online adaptation (dynamics/online.py): a worker process fine-tunes a
      copy of the policy on the last adapt_window_s seconds of frames (VIO and images only,
      no ground truth), a new window every adapt_every_s seconds, and the node swaps the new
      weights in between frames, never waiting on it
  adapt_window_s (double, 10.0), adapt_every_s (double, 2.0)
  adapt_config (string, "")  a fine-tuning YAML for each round (FinetuneConfig); empty: the
      worker's own (dynamics/adaptation.py, ONLINE)
Per kinematic frame: one control step of the simulation (dynamics/policy.py, PolicyRunner).
Objects enter the simulation when the estimator first sees them, by the rule of scoring and
fine-tuning (dynamics/objects.py, ObjectPlacer): a box where it was first seen, a chair or an
obstacle following its estimate until the kinematic root comes within REACH_M (1 m) of it
(an object's pose subscription is dropped once its estimates are no longer used). A fall (head below 0.6 m or pelvis below 0.3 m) or the
fail-safe (root tilt against the kinematic pose, head camera against VIO; the thresholds of
the checkpoint's environment) resets the humanoid to the kinematic pose; each is counted.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Vector3, Vector3Stamped
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from ego_pose_ros.dynamics.objects import ObjectPlacer
from ego_pose_ros.dynamics.online import (AdaptSettings, Confidence, Frame, OnlineAdaptation,
                                          Pairing)
from ego_pose_ros.dynamics.reward import MEASURED_LAMBDA_SCALE
from ego_pose_ros.dynamics.policy import DEFAULT_CHECKPOINT, PolicyRunner
from ego_pose_ros.geometry import object_yaw
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.ros import convert, qos
from ego_pose_ros.ros.diagnostics import Diagnostics
from ego_pose_ros.ros.node import PipelineNode
from ego_pose_ros.ros.params import declare
from ego_pose_ros.ros.spin import spin_node
from ego_pose_ros.scene.catalog import CatalogError, load_catalog, take_info_objects
from ego_pose_ros.scene.objects import SceneObject

MODES = ("policy", "zero_residual")
PENDING = 30


@dataclass(frozen=True)
class Params:
    mode: str = "policy"
    checkpoint: str = ""
    objects_file: str = ""
    lambda_scale: float = MEASURED_LAMBDA_SCALE
    adapt: bool = False
    adapt_window_s: float = 10.0
    adapt_every_s: float = 2.0
    adapt_config: str = ""

    def adapt_settings(self) -> AdaptSettings:
        return AdaptSettings(self.adapt_window_s, self.adapt_every_s, config=self.adapt_config)

    def validate(self) -> str | None:
        if self.mode not in MODES:
            return f"mode must be one of {MODES}, found {self.mode!r}"
        if self.lambda_scale < 0:
            return f"lambda_scale must be >= 0, found {self.lambda_scale}"
        if self.adapt and self.mode != "policy":
            return "adapt needs mode policy (a policy to fine-tune)"
        if self.adapt and (problem := self.adapt_settings().validate()):
            return problem
        if self.checkpoint and not Path(self.checkpoint).is_file():
            return f"no such policy checkpoint: checkpoint {self.checkpoint!r}"
        if self.objects_file and not Path(self.objects_file).is_file():
            return f"objects_file {self.objects_file!r} does not exist"
        return None


class PhysicsPolicyNode(PipelineNode):
    def __init__(self):
        super().__init__("physics_policy_node")
        self.params = declare(self, Params)
        humanoid = load_model()
        self.layout = JointLayout.from_model(humanoid)
        if self.params.mode == "policy":
            path = self.params.checkpoint or str(DEFAULT_CHECKPOINT)
            self.runner = PolicyRunner.from_checkpoint(path, self.layout)  # CheckpointError: exit 2
            self.checkpoint = path
        else:
            self.runner = PolicyRunner(None, self.layout)
            self.checkpoint = ""
        self.needs_phi = self.runner.mean is not None
        self.objects: list[SceneObject] = []
        self.placer = ObjectPlacer([])
        self.started = False
        self.joints: dict[int, tuple] = {}
        self.roots: dict[int, tuple] = {}
        self.contexts: dict[int, np.ndarray] = {}
        self.heads: dict[int, tuple] = {}  # stamp -> VIO camera pose
        self.integrated: dict[int, tuple] = {}  # stamp -> the integrated head camera pose
        self.awaiting: dict[int, tuple] = {}  # stamp -> a stepped frame without it yet
        self.pairing = Pairing(PENDING)
        self.confidence = Confidence(self.params.lambda_scale)
        self.estimates: dict[str, np.ndarray] = {}  # name -> latest (position, yaw)
        self.adaptation = (OnlineAdaptation(self.checkpoint, [], self.params.adapt_settings(),
                                            log=self.get_logger().warning)
                           if self.params.adapt else None)
        self.adapted_round = 0
        self.frames = 0
        self.step_ms: list[float] = []
        self.diag = Diagnostics(self)
        self.malformed = 0
        self.diag.values.update({"mode": self.params.mode, "checkpoint": self.checkpoint,
                                 "malformed": 0})
        self.joints_pub = self.create_publisher(JointState, "ego/pose/joint_states", qos.PIPELINE)
        self.root_pub = self.create_publisher(PoseStamped, "ego/pose/root", qos.PIPELINE)
        self.bodies_pub = self.create_publisher(PoseArray, "ego/pose/bodies", qos.PIPELINE)
        self.skeleton_pub = self.create_publisher(MarkerArray, "ego/pose/skeleton",
                                                  qos.PIPELINE)
        self.confidence_pub = self.create_publisher(Vector3Stamped, "ego/pose/confidence",
                                                    qos.PIPELINE)
        self.sim_object_pubs: dict[str, object] = {}
        self.object_subs: dict[str, object] = {}  # while each object's estimates are used
        self.create_subscription(JointState, "ego/kinematic/joint_states", self.on_joints,
                                 qos.PIPELINE)
        self.create_subscription(PoseStamped, "ego/kinematic/root", self.on_root, qos.PIPELINE)
        if self.needs_phi:
            self.create_subscription(Image, "ego/kinematic/context", self.on_context,
                                     qos.PIPELINE)
        self.create_subscription(PoseStamped, "ego/head/pose", self.on_head, qos.PIPELINE)
        self.create_subscription(PoseStamped, "ego/kinematic/head_integrated",
                                 self.on_integrated, qos.PIPELINE)
        self.create_subscription(String, "take/info", self.on_info, qos.LATCHED)
        if self.params.objects_file:  # a CatalogError stops the node (exit 2) naming why
            self.set_objects(load_catalog(self.params.objects_file))
        index = {int(b): i for i, b in enumerate(self.layout.body_ids)}
        # each body's parent among the published bodies (None for the root)
        self.bone_parents = [index.get(int(humanoid.body_parentid[b]))
                             for b in self.layout.body_ids]
        self.get_logger().info(f"physics_policy_node in mode {self.params.mode}"
                               + (f" ({self.checkpoint})" if self.checkpoint else ""))

    # -- inputs ------------------------------------------------------------------------
    def _malformed(self, what: str, exc: Exception) -> None:
        """A message that does not hold what it should: counted, logged, skipped."""
        self.malformed += 1
        self.diag.values["malformed"] = self.malformed
        self.diag.skipped(what, exc)

    def on_info(self, msg: String) -> None:
        if self.objects:
            return
        try:
            described = take_info_objects(msg.data)
        except CatalogError as exc:
            self._malformed("/take/info (simulating no objects)", exc)
            return
        self.set_objects(described)

    def set_objects(self, described: list[dict]) -> None:
        """The objects to simulate (from /take/info or the catalog), each entering the
        simulation when the estimator first sees it."""
        objects = [SceneObject.from_description({"position": [0.0, 0.0, 0.0], "yaw": 0.0,
                                                 **d}) for d in described]
        self.objects = objects
        self.placer = ObjectPlacer(objects)
        if self.adaptation is not None:
            self.adaptation.objects = [o.describe() for o in objects]
        for obj in self.objects:
            self.object_subs[obj.name] = self.create_subscription(
                PoseStamped, f"ego/objects/{obj.name}/pose",
                lambda m, n=obj.name: self.on_object(n, m), qos.PIPELINE)
            self.sim_object_pubs[obj.name] = self.create_publisher(
                PoseStamped, f"ego/sim/objects/{obj.name}/pose", qos.PIPELINE)

    def on_object(self, name: str, msg: PoseStamped) -> None:
        if not self.placer.wants(name):
            return
        try:
            pos, quat = convert.pose_to_arrays(msg.pose)
        except convert.ConversionError as exc:
            self._malformed(f"pose of {name}", exc)
            return
        yaw = object_yaw(quat)
        self.estimates[name] = np.r_[pos, yaw]
        self.placer.observe(name, pos, yaw)
        if not self.placer.wants(name) and name in self.object_subs:
            self.destroy_subscription(self.object_subs.pop(name))  # later ones are not used

    def _keep_pose(self, store: dict, msg: PoseStamped, what: str) -> bool:
        """A stamped pose kept by stamp (the newest PENDING); a malformed one is counted."""
        try:
            pose = convert.pose_to_arrays(msg.pose)
        except convert.ConversionError as exc:
            self._malformed(what, exc)
            return False
        store[convert.stamp_to_ns(msg.header.stamp)] = pose
        while len(store) > PENDING:
            store.pop(min(store))
        return True

    def on_head(self, msg: PoseStamped) -> None:
        self._keep_pose(self.heads, msg, "head pose")

    def on_integrated(self, msg: PoseStamped) -> None:
        if self._keep_pose(self.integrated, msg, "integrated head pose"):
            self.confide()

    def on_joints(self, msg: JointState) -> None:
        try:
            angles, velocities = convert.joint_state_to_arrays(msg, self.layout.joint_names)
        except convert.ConversionError as exc:
            self._malformed("kinematic joint state", exc)
            return
        if velocities is None or not np.all(np.isfinite(velocities)):
            velocities = np.zeros(self.layout.num_joints)
        self._pair(self.joints, convert.stamp_to_ns(msg.header.stamp), (angles, velocities))

    def on_root(self, msg: PoseStamped) -> None:
        try:
            pose = convert.pose_to_arrays(msg.pose)
        except convert.ConversionError as exc:
            self._malformed("kinematic root", exc)
            return
        self._pair(self.roots, convert.stamp_to_ns(msg.header.stamp), pose)

    def on_context(self, msg: Image) -> None:
        try:
            phi = convert.float_image_to_array(msg).ravel()
        except convert.ConversionError as exc:
            self._malformed("visual context", exc)
            return
        want = self.runner.obs_layout.phi_dim
        if phi.shape != (want,) or not np.all(np.isfinite(phi)):
            self._malformed("visual context", ValueError(
                f"expected {want} finite values, found {phi.size} (or not finite)"))
            return
        self._pair(self.contexts, convert.stamp_to_ns(msg.header.stamp), phi)

    def _pair(self, store: dict, stamp: int, value) -> None:
        store[stamp] = value
        ready = set(self.joints) & set(self.roots)
        if self.needs_phi:
            ready &= set(self.contexts)
        for s in sorted(ready):
            (angles, velocities), (pos, quat) = self.joints.pop(s), self.roots.pop(s)
            phi = self.contexts.pop(s) if self.needs_phi else None
            camera = self.heads.pop(s, None)
            for old in [h for h in self.heads if h < s]:
                del self.heads[old]
            q_bar = self.layout.compose_qpos(pos, quat, angles)
            self.step(s, q_bar, velocities, phi, camera)
            head = self.runner.sim.data.site_xpos[self.layout.head_camera_site].copy()
            self.awaiting[s] = (q_bar, velocities, phi, camera, head)
            self.confide()
        for d in (self.joints, self.roots, self.contexts):
            while len(d) > PENDING:
                d.pop(min(d))

    # -- simulation --------------------------------------------------------------------
    def step(self, stamp: int, q_bar: np.ndarray, joint_vel: np.ndarray, phi,
             camera=None) -> None:
        """One frame; ``camera``: the frame's VIO camera pose, None if it has not come."""
        t0 = time.perf_counter()
        if self.adaptation is not None:
            self.take_adapted()
        objects = self.placer.objects(q_bar[:2])
        if not self.started:
            # moving with the kinematic hinge velocities (the root's need a second frame)
            qvel = np.zeros(self.layout.nv)
            qvel[self.layout.joint_qvel] = joint_vel
            self.runner.reset(q_bar, objects, qvel, camera=camera)
            self.started = True
            pos, quat = self.runner.sim.body_pos(), self.runner.sim.body_quat()
        else:
            out = self.runner.step(q_bar, joint_vel, phi, objects, camera=camera)
            pos, quat = out.body_pos, out.body_quat
        self.step_ms.append((time.perf_counter() - t0) * 1000)
        self.frames += 1
        self.publish(stamp, pos, quat)
        self.diag.values.update({"frames": self.frames, "fall_resets": self.runner.fall_resets,
                                 "failsafe_resets": self.runner.failsafe_resets,
                                 "root_force_N_mean": round(self.runner.mean_force_N, 2),
                                 "root_torque_Nm_mean": round(self.runner.mean_torque_Nm, 2),
                                 "step_ms_p50": round(float(np.median(self.step_ms[-300:])), 3)})

    def confide(self) -> None:
        """The stepped frames whose integrated head pose has come (before or after the
        frame's kinematic pose): their confidence and records, in stamp order."""
        for s, frame, integrated in self.pairing.ready(self.awaiting, self.integrated):
            q_bar, joint_vel, phi, camera, head = frame
            value = self.confidence.update(stamp=s, camera=camera, integrated=integrated)
            if value is not None:
                lam, gap = value
                self.confidence_pub.publish(Vector3Stamped(
                    header=convert.header(s, "world"),
                    vector=Vector3(x=lam, y=gap, z=float(np.linalg.norm(head - camera[0])))))
                self.diag.values["lambda_t"] = round(lam, 3)
            if self.adaptation is not None and camera is not None and phi is not None:
                self.adaptation.record(Frame(s, q_bar, np.asarray(joint_vel, float).copy(),
                                             np.asarray(phi, float).copy(), camera,
                                             integrated, dict(self.estimates)))
                self.diag.values.update(self.adaptation.status)

    def take_adapted(self) -> None:
        """The worker's newest weights, if it has published any since the last frame."""
        new = self.adaptation.take(self.adapted_round)
        if new is not None:
            self.runner.use_weights(new.mean, new.norm)
            self.adapted_round = new.round
            self.get_logger().info(f"adaptation round {new.round} in use ({new.status})")

    def close(self) -> None:
        if self.adaptation is not None:
            tail = self.adaptation.close()
            if tail:
                self.get_logger().info(f"adaptation worker log:\n{tail}")
            self.adaptation = None

    # -- outputs -----------------------------------------------------------------------
    def publish(self, stamp: int, pos: np.ndarray, quat: np.ndarray) -> None:
        L, sim = self.layout, self.runner.sim
        q, v = sim.qpos(), sim.qvel()
        self.joints_pub.publish(convert.joint_state(L.joint_names, L.joint_angles(q),
                                                    L.joint_velocities(v), stamp))
        self.root_pub.publish(convert.pose_stamped(L.root_pos(q), L.root_quat(q), stamp, "world"))
        header = convert.header(stamp, "world")
        self.bodies_pub.publish(PoseArray(header=header, poses=[
            convert.arrays_to_pose(p, r) for p, r in zip(pos, quat)]))
        self.skeleton_pub.publish(self.skeleton(header, pos))
        for name, (p, r) in sim.object_poses().items():
            if name in self.sim_object_pubs:
                self.sim_object_pubs[name].publish(convert.pose_stamped(p, r, stamp, "world"))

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
        points = [Point(x=x, y=y, z=z) for x, y, z in np.asarray(pos, float).tolist()]
        joints.points = points
        bones.points = [q for i, parent in enumerate(self.bone_parents) if parent is not None
                        for q in (points[parent], points[i])]
        return MarkerArray(markers=[joints, bones])


def main(argv: list[str] | None = None) -> int:
    return spin_node(PhysicsPolicyNode, "physics_policy_node", argv,
                     on_stop=PhysicsPolicyNode.close)


if __name__ == "__main__":
    sys.exit(main())
