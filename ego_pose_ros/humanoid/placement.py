"""Placing a humanoid pose in the world: moved and turned about the vertical, and put where a
camera's VIO pose says its head camera is.

The regressor's root is integrated from its own velocities and drifts (0.3-0.7 m and 10-25 deg
of yaw in 6 s on the samples) while VIO is off by about 2 cm and 3 deg; so every kinematic
pose that the estimator hands on is placed on the camera's VIO pose of its frame
(:func:`place_on_cameras`): the kinematic node online, the policy's training references,
evaluation and fine-tuning, all through these functions. Placement turns the pose about the
vertical until its head camera's optical axis has the VIO camera's heading, then shifts it
horizontally until its head camera sits over the VIO camera; root height, tilt and the joint
angles stay the regressor's.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ego_pose_ros.geometry import heading
from ego_pose_ros.humanoid.layout import JointLayout


def kinematic_state(layout: JointLayout, kin_qpos: np.ndarray, kin_prev: np.ndarray | None,
                    kin_joint_vel: np.ndarray | None, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """(qpos, qvel) of a kinematic pose moving with its velocities: root velocities by finite
    difference from the previous frame (none: zero), hinge velocities as given."""
    q, v = np.array(kin_qpos, float), np.zeros(layout.nv)
    if kin_prev is not None:
        v[layout.root_qvel:layout.root_qvel + 3] = (layout.root_pos(q)
                                                    - layout.root_pos(kin_prev)) * fps
        w = np.zeros(3)
        mujoco.mju_subQuat(w, layout.root_quat(q), layout.root_quat(kin_prev))
        v[layout.root_qvel + 3:layout.root_qvel + 6] = w * fps
    if kin_joint_vel is not None:
        v[layout.joint_qvel] = kin_joint_vel
    return q, v


def root_yaw(layout: JointLayout, q: np.ndarray) -> float:
    """Heading of the root's x axis."""
    return float(heading(layout.root_quat(q)))


def anchored(layout: JointLayout, q: np.ndarray, v: np.ndarray, root_pos: np.ndarray,
             yaw_to: float) -> tuple[np.ndarray, np.ndarray]:
    """The same state moved to another root position (x, y) and turned to the heading
    ``yaw_to`` about the vertical (velocities turned with it)."""
    q, v = q.copy(), v.copy()
    quat = layout.root_quat(q)
    d = yaw_to - root_yaw(layout, q)
    turn = np.array([np.cos(d / 2), 0.0, 0.0, np.sin(d / 2)])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, turn, quat)
    q[layout.root_qpos + 3:layout.root_qpos + 7] = out
    q[layout.root_qpos:layout.root_qpos + 2] = root_pos[:2]
    c, s = np.cos(d), np.sin(d)
    lin = v[layout.root_qvel:layout.root_qvel + 2].copy()
    v[layout.root_qvel:layout.root_qvel + 2] = [c * lin[0] - s * lin[1], s * lin[0] + c * lin[1]]
    return q, v


def _camera(layout: JointLayout, model: mujoco.MjModel, scratch: mujoco.MjData,
            q: np.ndarray) -> tuple[np.ndarray, float]:
    """Head camera position and optical-axis heading of a humanoid pose."""
    scratch.qpos[:layout.nq] = q
    mujoco.mj_kinematics(model, scratch)
    site = layout.head_camera_site
    axis = scratch.site_xmat[site].reshape(3, 3)[:, 2]
    return scratch.site_xpos[site].copy(), float(np.arctan2(axis[1], axis[0]))


def head_camera_pose(layout: JointLayout, model: mujoco.MjModel, scratch: mujoco.MjData,
                     q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Head camera position (3,) and orientation (4,: w x y z, world <- camera, ROS optical
    axes) of a humanoid pose, by forward kinematics in ``scratch``."""
    scratch.qpos[:layout.nq] = q
    mujoco.mj_kinematics(model, scratch)
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, scratch.site_xmat[layout.head_camera_site])
    return scratch.site_xpos[layout.head_camera_site].copy(), quat


def at_camera(layout: JointLayout, model: mujoco.MjModel, scratch: mujoco.MjData,
              q: np.ndarray, v: np.ndarray, cam_position: np.ndarray,
              cam_quat_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A humanoid state moved and turned about the vertical so that its head camera is where
    the camera's VIO pose says (horizontally) and looks the same way. The regressor's root is
    integrated and drifts; the camera's trajectory is measured. ``scratch``: an MjData of
    ``model`` to compute forward kinematics in."""
    _, yaw = _camera(layout, model, scratch, q)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.asarray(cam_quat_wxyz, float))
    axis = R.reshape(3, 3)[:, 2]
    q, v = anchored(layout, q, v, layout.root_pos(q),
                    root_yaw(layout, q) + float(np.arctan2(axis[1], axis[0])) - yaw)
    cam, _ = _camera(layout, model, scratch, q)
    root = layout.root_pos(q).copy()
    root[:2] += np.asarray(cam_position, float)[:2] - cam[:2]
    return anchored(layout, q, v, root, root_yaw(layout, q))


def place_on_cameras(layout: JointLayout, model: mujoco.MjModel, qpos: np.ndarray,
                     cam_position: np.ndarray, cam_quat_wxyz: np.ndarray) -> np.ndarray:
    """(T, nq) poses, each placed by :func:`at_camera` on its frame's camera pose ((T, 3)
    positions and (T, 4) quaternions w x y z, world <- camera, ROS optical axes)."""
    qpos = layout.check_qpos(qpos)
    cam_position, cam_quat_wxyz = np.asarray(cam_position, float), np.asarray(cam_quat_wxyz,
                                                                              float)
    if cam_position.shape != (len(qpos), 3) or cam_quat_wxyz.shape != (len(qpos), 4):
        raise ValueError(f"expected camera positions ({len(qpos)}, 3) and quaternions "
                         f"({len(qpos)}, 4) for {len(qpos)} poses, found "
                         f"{cam_position.shape} and {cam_quat_wxyz.shape}")
    scratch = mujoco.MjData(model)
    zero = np.zeros(layout.nv)
    return np.stack([at_camera(layout, model, scratch, q, zero, p, c)[0]
                     for q, p, c in zip(qpos, cam_position, cam_quat_wxyz)])
