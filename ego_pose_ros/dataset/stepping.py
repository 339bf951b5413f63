"""Synthesised motion between captured frames: the stepping turn on the spot (a turn-around
finished in two or three steps, each pivoting on one planted foot) and the blends and arm
poses the sit and push takes need (dataset/takes.py)."""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ego_pose_ros.dataset import poses
from ego_pose_ros.geometry import yaw_quat
from ego_pose_ros.humanoid import spec
from ego_pose_ros.humanoid.layout import JointLayout

STEP_TURN_MAX_DEG = 40.0  # a stepping turn's turn per step (real turn-arounds: 33-39)
STEP_FRAMES = 18  # one step of it (real turn-arounds: 0.61-0.65 s per step)
STEP_LIFT_M = 0.05  # the stepping foot's lift
STEP_TURN_BACK_M = 0.2  # the stepping turn steps back this far, towards the chair


def _ankles(model, data, layout: JointLayout, qpos: np.ndarray) -> dict[str, np.ndarray]:
    """World position of each ankle (the foot body's origin), by side "l" / "r"."""
    data.qpos[:layout.nq] = qpos
    mujoco.mj_kinematics(model, data)
    return {side: data.xpos[model.body(f"{side}_foot").id].copy() for side in "lr"}


def _sole_heights(model, data, layout: JointLayout, qpos: np.ndarray) -> dict[str, float]:
    """Height of each foot's lowest sole point (m), by side "l" / "r"."""
    data.qpos[:layout.nq] = qpos
    mujoco.mj_kinematics(model, data)
    return {side[0]: float(min(data.site_xpos[model.site(n).id, 2] for n in sites))
            for side, sites in spec.FOOT_SITES.items()}


def step_turn(model, data, layout: JointLayout, q0: np.ndarray, yaw0: float, yaw1: float,
               stand_angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A turn on the spot from q0 (heading yaw0, rad) into a relaxed stance facing yaw1.

    Two or more steps of at most STEP_TURN_MAX_DEG each (the pace of the real turn-arounds),
    STEP_FRAMES frames each. A step pivots the body about one planted ankle (the lower foot
    first, then the feet alternate) while the other foot is lifted by up to STEP_LIFT_M and
    set down where the stance puts it relative to the turned body; the steps but the last
    also carry the body STEP_TURN_BACK_M in all backwards (against the final facing:
    towards where the chair will stand, away from the path that led here, which a walking
    turn leaves behind the walker). Joints blend into ``stand_angles``, the root's tilt into
    upright; inverse kinematics of the legs places the ankles. Returns the frames (the last
    is the stance) and the stance's qpos.
    """
    turn = yaw1 - yaw0
    n = max(2, int(np.ceil(abs(np.degrees(turn)) / STEP_TURN_MAX_DEG)))
    soles = _sole_heights(model, data, layout, q0)
    pivot = min("lr", key=lambda side: soles[side])
    stand = poses.put_on_floor(model, data, layout, layout.compose_qpos(
        np.r_[layout.root_pos(q0)[:2], 1.0], yaw_quat(0.0), stand_angles))
    # The stance's ankles relative to its root, in its heading frame (yaw 0 above).
    rel = {side: a - layout.root_pos(stand) for side, a in
           _ankles(model, data, layout, stand).items()}
    ankles = _ankles(model, data, layout, q0)
    xy, yaw = layout.root_pos(q0)[:2].copy(), yaw0
    z0, z1 = layout.root_pos(q0)[2], layout.root_pos(stand)[2]
    angles0 = layout.joint_angles(q0)
    tilt0 = (Rotation.from_euler("z", -yaw0)
             * Rotation.from_quat(layout.root_quat(q0)[[1, 2, 3, 0]]))
    tilt1 = Rotation.from_quat(layout.root_quat(stand)[[1, 2, 3, 0]])
    legs = [f"{side}_{b}_{a}" for side in "lr" for b in ("thigh", "shin") for a in "xyz"]
    frames = []
    for k in range(n):
        other = "r" if pivot == "l" else "l"
        d = turn / n
        c, s_ = np.cos(d), np.sin(d)
        v = xy - ankles[pivot][:2]
        advance = (-STEP_TURN_BACK_M / (n - 1) if k < n - 1 else 0.0) * np.array(
            [np.cos(yaw1), np.sin(yaw1)])
        xy_end = (ankles[pivot][:2] + np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1]])
                  + advance)
        yaw_end = yaw + d
        c, s_ = np.cos(yaw_end), np.sin(yaw_end)
        r = rel[other]
        land = np.array([xy_end[0] + c * r[0] - s_ * r[1], xy_end[1] + s_ * r[0] + c * r[1],
                         z1 + r[2]])
        for u in (np.arange(STEP_FRAMES) + 1) / STEP_FRAMES:
            w = float(poses.smoothstep(np.array([u]))[0])
            total = (k + w) / n
            c, s_ = np.cos(w * d), np.sin(w * d)
            root_xy = (ankles[pivot][:2] + np.array([c * v[0] - s_ * v[1], s_ * v[0] + c * v[1]])
                       + w * advance)
            tilt = Slerp([0.0, 1.0], Rotation.concatenate([tilt0, tilt1]))(total)
            quat = (Rotation.from_euler("z", yaw + w * d) * tilt).as_quat()[[3, 0, 1, 2]]
            q = layout.compose_qpos(np.r_[root_xy, (1 - total) * z0 + total * z1], quat,
                                    (1 - total) * angles0 + total * stand_angles)
            step = (1 - w) * ankles[other] + w * land
            step[2] += STEP_LIFT_M * np.sin(np.pi * w)
            frames.append(poses.solve_ik(model, data, layout, q, {
                f"{pivot}_foot": ankles[pivot], f"{other}_foot": step}, legs))
        xy, yaw = xy_end, yaw_end
        ankles[other] = land
        pivot = other
    out = np.array(frames)
    quat = out[:, layout.root_qpos + 3:layout.root_qpos + 7]
    quat[np.sum(quat * layout.root_quat(q0), axis=1) < 0] *= -1
    return out, out[-1].copy()


def arm_qpos(layout: JointLayout) -> np.ndarray:
    names = [f"{s}_{b}_{a}" for s in "lr" for b in ("upper_arm", "forearm") for a in "xyz"]
    return layout.joint_qpos[[poses.joint_index(layout, n) for n in names]]


def blend_qpos(layout: JointLayout, q0: np.ndarray, q1: np.ndarray, s: np.ndarray,
                yaw_from: float | None = None, yaw_to: float | None = None) -> np.ndarray:
    """Frames from q0 to q1 at the blend weights s: joints and root position linearly, the
    root orientation by slerp (or, given yaw_from/yaw_to, about z through that yaw range,
    so that a half turn goes the chosen way round)."""
    out = q0 + s[:, None] * (q1 - q0)
    r0 = Rotation.from_quat(layout.root_quat(q0)[[1, 2, 3, 0]])
    r1 = Rotation.from_quat(layout.root_quat(q1)[[1, 2, 3, 0]])
    if yaw_from is None:
        rot = Slerp([0.0, 1.0], Rotation.concatenate([r0, r1]))(s)
    else:
        yaw = yaw_from + s * (yaw_to - yaw_from)
        tilt0 = Rotation.from_euler("z", -yaw_from) * r0
        tilt1 = Rotation.from_euler("z", -yaw_to) * r1
        tilt = Slerp([0.0, 1.0], Rotation.concatenate([tilt0, tilt1]))(s)
        rot = Rotation.from_euler("z", yaw[:, None]) * tilt
    quat = rot.as_quat()[:, [3, 0, 1, 2]]
    quat[np.sum(quat * layout.root_quat(q0), axis=1) < 0] *= -1
    out[:, layout.root_qpos + 3:layout.root_qpos + 7] = quat
    return out
