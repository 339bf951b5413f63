"""Streaming kinematic estimation, for the node and for evaluation (no ROS inside).

    est = KinematicEstimator.from_checkpoint(path)
    est.reset(initial_qpos)            # or reset_root(xy, yaw)
    for flow, cam in zip(flows, cams): # (2, h, w) per frame, frame 0's flow is zeros
        out = est.step(flow, cam)      # out.qpos (nq,), out.qvel (nv,), out.phi (hidden,)

``estimate_sequence`` runs a whole take at once and gives the same result.

Anchoring (``anchor``). PoseReg as the seed defines it ("none") integrates its own root
velocities from a known start and drifts; with "vio" (the default everywhere but the seed's
PoseReg row) every frame's pose is placed on the camera's VIO pose of that frame
(humanoid/placement.py), which is what the kinematic node publishes and what the policy is
trained and scored on. :func:`take_targets` is the one place where a take's kinematic targets
are made offline.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import torch
from scipy.spatial.transform import Rotation

from ego_pose_ros.geometry import camera_heading, heading
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.humanoid.placement import at_camera, place_on_cameras
from ego_pose_ros.kinematic import checkpoint as ckpt
from ego_pose_ros.kinematic.state import StateLayout, integrate_state

DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "checkpoints" / "kinematic_posereg.pt"
ANCHORS = ("vio", "none")


def check_anchor(anchor: str) -> str:
    if anchor not in ANCHORS:
        raise ValueError(f"anchor must be one of {ANCHORS}, found {anchor!r}")
    return anchor


@dataclass
class KinematicOutput:
    qpos: np.ndarray  # (nq,) kinematic pose q_bar_t, world
    qvel: np.ndarray  # (nv,) velocities (root linear: world; root angular: heading frame)
    state: np.ndarray  # (D,) the kinematic state z_bar_t
    phi: np.ndarray  # (hidden,) visual context
    integrated: np.ndarray | None = None  # (nq,) the pose on the regressor's own integrated
    # root, before any placement on the camera (lambda_t's head velocity comes from it)


class KinematicEstimator:
    def __init__(self, payload: dict, layout: JointLayout):
        self.payload = payload
        self.layout = layout
        self.net = ckpt.build_net(payload)
        self.cfg = ckpt.net_config(payload)
        self.flow_scale = float(payload["flow_scale"])
        self.z_mean = payload["z_mean"].numpy()
        self.z_std = payload["z_std"].numpy()
        self.fps = float(payload["fps"])
        self.sl = StateLayout(layout.num_joints)
        self._lstm = None
        self._xy = np.zeros(2)
        self._yaw = 0.0
        self._model = None  # the humanoid model, loaded when a pose is first placed
        self._scratch = None

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None,
                        layout: JointLayout | None = None) -> "KinematicEstimator":
        layout = layout or JointLayout.from_model(load_model())
        return cls(ckpt.load(path or DEFAULT_CHECKPOINT, layout.joint_names), layout)

    def reset_root(self, xy, yaw: float) -> None:
        self._lstm = None
        self._xy = np.asarray(xy, float).copy()
        self._yaw = float(yaw)

    def reset(self, initial_qpos: np.ndarray) -> None:
        """Start a take: the LSTM from zero, the root from the initial pose's xy and heading."""
        q = self.layout.check_qpos(initial_qpos)
        self.reset_root(self.layout.root_pos(q)[:2], float(heading(self.layout.root_quat(q))))

    def _check_flow(self, flow: np.ndarray, batch: bool) -> np.ndarray:
        flow = np.asarray(flow, dtype=np.float32)
        want = (flow.shape[0],) + self.cfg.flow_shape if batch else self.cfg.flow_shape
        if flow.shape != tuple(want):
            raise ValueError(f"expected flow of shape {tuple(want)}, found {flow.shape}")
        if not np.all(np.isfinite(flow)):
            raise ValueError("flow holds NaN or inf values: expected finite pixel motions")
        return flow

    def _decode(self, z_norm: torch.Tensor) -> np.ndarray:
        return z_norm.numpy().astype(float) * self.z_std + self.z_mean

    @property
    def model(self):
        if self._model is None:
            self._model = load_model()
            self._scratch = mujoco.MjData(self._model)
        return self._model

    def step(self, flow: np.ndarray, camera: tuple[np.ndarray, np.ndarray] | None = None
             ) -> KinematicOutput:
        """One frame. ``camera``: the frame's VIO camera pose (position, quaternion w x y z,
        world, ROS optical axes): the pose is placed on it; None: the integrated root."""
        flow = self._check_flow(flow, batch=False)
        with torch.no_grad():
            z, phi, self._lstm = self.net(torch.from_numpy(flow[None, None] / self.flow_scale),
                                          self._lstm)
        state = self._decode(z[0, 0])
        qpos = integrate_state(self.layout, state[None], self.fps, self._xy, self._yaw)[0]
        # advance the root for the next frame
        c, s = np.cos(self._yaw), np.sin(self._yaw)
        v = state[self.sl.linvel]
        self._xy = self._xy + np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]]) / self.fps
        self._yaw += state[self.sl.angvel.start + 2] / self.fps
        qvel = self._qvel(state, qpos)
        integrated = qpos
        if camera is not None:
            qpos, qvel = at_camera(self.layout, self.model, self._scratch, qpos, qvel,
                                   np.asarray(camera[0], float), np.asarray(camera[1], float))
        return KinematicOutput(qpos, qvel, state, phi[0, 0].numpy(), integrated)

    def _qvel(self, state: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        yaw = float(heading(self.layout.root_quat(qpos)))
        c, s = np.cos(yaw), np.sin(yaw)
        v = state[self.sl.linvel]
        lin = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        return self.layout.compose_qvel(lin, state[self.sl.angvel], state[self.sl.joint_vel])

    def estimate_sequence(self, flows: np.ndarray, initial_qpos: np.ndarray):
        """(T, 2, h, w) flows -> (T, nq) qpos, (T, D) states, (T, hidden) phi."""
        flows = self._check_flow(flows, batch=True)
        self.reset(initial_qpos)
        with torch.no_grad():
            z, phi, _ = self.net(torch.from_numpy(flows[None] / self.flow_scale))
        states = self._decode(z[0])
        qpos = integrate_state(self.layout, states, self.fps, self._xy, self._yaw)
        return qpos, states, phi[0].numpy()


def take_targets(estimator: KinematicEstimator, flows: np.ndarray, start_qpos: np.ndarray,
                 cam_position: np.ndarray, cam_quat_wxyz: np.ndarray, anchor: str = "vio"):
    """A take's kinematic estimate as every consumer uses it: (T, nq) qpos, (T, D) states,
    (T, hidden) phi. The regressor runs from ``start_qpos`` (its root position and heading);
    with ``anchor`` "vio" each frame is then placed on its VIO camera pose ((T, 3), (T, 4)),
    as kinematic_node does online; with "none" the integrated root is kept (the seed's
    PoseReg)."""
    qpos, states, phi = estimator.estimate_sequence(flows, start_qpos)
    if check_anchor(anchor) == "vio":
        qpos = place_on_cameras(estimator.layout, estimator.model, qpos, cam_position,
                                cam_quat_wxyz)
    return qpos, states, phi


class MeanPoseReference:
    """The mean training pose, moved along the VIO head trajectory."""

    def __init__(self, model: mujoco.MjModel, layout: JointLayout, estimator: KinematicEstimator):
        sl = StateLayout(layout.num_joints)
        mean = estimator.z_mean
        tilt = mean[sl.tilt] / np.linalg.norm(mean[sl.tilt])
        self.layout = layout
        self.pose = layout.compose_qpos(np.array([0.0, 0.0, mean[sl.height][0]]), tilt,
                                        mean[sl.angles])
        data = mujoco.MjData(model)
        data.qpos[:] = self.pose
        mujoco.mj_kinematics(model, data)
        cam = data.site_xpos[layout.head_camera_site].copy()
        cam_quat = np.zeros(4)
        mujoco.mju_mat2Quat(cam_quat, data.site_xmat[layout.head_camera_site])
        self.cam_offset = cam  # root at the origin, heading 0
        self.cam_yaw = float(camera_heading(cam_quat))

    def estimate(self, vio_position: np.ndarray, vio_quat: np.ndarray) -> np.ndarray:
        yaw = camera_heading(vio_quat) - self.cam_yaw
        c, s = np.cos(yaw), np.sin(yaw)
        off = self.cam_offset
        root_xy = vio_position[:, :2] - np.stack([c * off[0] - s * off[1],
                                                   s * off[0] + c * off[1]], axis=1)
        tilt = Rotation.from_quat(self.layout.root_quat(self.pose)[[1, 2, 3, 0]])
        quat = (Rotation.from_euler("z", yaw[:, None]) * tilt).as_quat()[:, [3, 0, 1, 2]]
        T = len(vio_position)
        pos = np.c_[root_xy, np.full(T, self.layout.root_pos(self.pose)[2])]
        return self.layout.compose_qpos(pos, quat, np.tile(self.layout.joint_angles(self.pose),
                                                           (T, 1)))
