"""Key poses on the real skeleton for the synthesised segments: standing, sitting, pushing.

Poses are humanoid qpos vectors. Hand and foot placement use damped least-squares inverse
kinematics on MuJoCo's body Jacobians (mj_jacBody), with every hinge kept in its limits.
Timing between key poses uses the quintic smoothstep (zero velocity and acceleration at
both ends, the minimum-jerk profile).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ego_pose_ros.humanoid.layout import JointLayout

IK_DAMPING = 0.05
IK_ITERATIONS = 100
IK_TOLERANCE_M = 0.003


def smoothstep(s: np.ndarray) -> np.ndarray:
    """10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (clipped)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def joint_index(layout: JointLayout, name: str) -> int:
    try:
        return layout.joint_names.index(name)
    except ValueError:
        raise KeyError(f"no joint {name!r} in the humanoid") from None


def set_joints(layout: JointLayout, qpos: np.ndarray, values: dict[str, float]) -> np.ndarray:
    q = qpos.copy()
    for name, value in values.items():
        q[layout.joint_qpos[joint_index(layout, name)]] = value
    return q


def lowest_sole_z(model: mujoco.MjModel, data: mujoco.MjData, layout: JointLayout,
                  qpos: np.ndarray) -> float:
    data.qpos[:layout.nq] = qpos
    mujoco.mj_kinematics(model, data)
    return float(data.site_xpos[layout.foot_site_ids, 2].min())


def lowest_geom_z(model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int]) -> float:
    """Lowest point of capsule, sphere and box geoms after mj_kinematics."""
    low = np.inf
    for g in geoms:
        pos, mat = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)
        size = model.geom_size[g]
        t = model.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            ends = [pos + mat[:, 2] * size[1], pos - mat[:, 2] * size[1]]
            low = min(low, min(e[2] for e in ends) - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_SPHERE:
            low = min(low, pos[2] - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            low = min(low, pos[2] - np.abs(mat[2]) @ size)
    return float(low)


def put_on_floor(model, data, layout: JointLayout, qpos: np.ndarray) -> np.ndarray:
    """qpos with the root height set so that the lowest sole point is at z = 0."""
    q = qpos.copy()
    q[layout.root_qpos + 2] -= lowest_sole_z(model, data, layout, q)
    return q


def solve_ik(model: mujoco.MjModel, data: mujoco.MjData, layout: JointLayout,
             qpos: np.ndarray, targets: dict[str, np.ndarray], joints: list[str]) -> np.ndarray:
    """Move ``joints`` so that each named body's origin reaches its world target."""
    q = qpos.copy()
    idx = [joint_index(layout, j) for j in joints]
    dofs = layout.joint_qvel[idx]
    adr = layout.joint_qpos[idx]
    lo, hi = layout.joint_range[idx, 0], layout.joint_range[idx, 1]
    jacp = np.zeros((3, model.nv))
    bodies = [model.body(b).id for b in targets]
    goal = np.concatenate([np.asarray(targets[b], float) for b in targets])
    for _ in range(IK_ITERATIONS):
        data.qpos[:layout.nq] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        err = goal - np.concatenate([data.xpos[b] for b in bodies])
        if np.abs(err).max() < IK_TOLERANCE_M:
            break
        rows = []
        for b in bodies:
            mujoco.mj_jacBody(model, data, jacp, None, b)
            rows.append(jacp[:, dofs].copy())
        J = np.vstack(rows)
        dq = J.T @ np.linalg.solve(J @ J.T + IK_DAMPING**2 * np.eye(len(J)), err)
        q[adr] = np.clip(q[adr] + dq, lo, hi)
    return q


def stand_pose(layout: JointLayout, walk_angles: np.ndarray) -> np.ndarray:
    """Joint angles of a relaxed stance: the walk's mean posture with straight legs."""
    angles = walk_angles.mean(axis=0)
    for side in "lr":
        for name, value in (("thigh_y", -0.05), ("shin_y", 0.08), ("foot_y", -0.03),
                            ("thigh_x", 0.0), ("thigh_z", 0.0), ("foot_x", 0.0)):
            angles[joint_index(layout, f"{side}_{name}")] = value
    return angles


SIT_HIP_FLEX = -1.45  # rad, thigh_y (about 83 deg of hip flexion)
SIT_TRUNK_LEAN = 0.12  # rad, abdomen_y
SIT_ELBOW_FLEX = 0.9  # rad, forearm flexion (hands towards the thighs)


def sit_pose(model, data, layout: JointLayout, stand: np.ndarray, seat_height: float,
             pelvis_xy: np.ndarray, yaw: float) -> np.ndarray:
    """qpos seated on a seat of ``seat_height`` with the pelvis origin at ``pelvis_xy``,
    facing ``yaw``: thighs on the seat (their lowest surface 3 mm above it), knees bent so
    that the feet rest on the floor, feet flat."""
    values = {"abdomen_y": SIT_TRUNK_LEAN}
    for side, sign in (("l", -1.0), ("r", 1.0)):
        values[f"{side}_thigh_y"] = SIT_HIP_FLEX
        values[f"{side}_forearm_z"] = sign * SIT_ELBOW_FLEX
    half = 0.5 * yaw
    quat = np.array([np.cos(half), 0.0, 0.0, np.sin(half)])
    base = layout.compose_qpos(np.array([*pelvis_xy, 1.0]), quat, stand)
    base = set_joints(layout, base, values)
    seat_geoms = [model.geom(n).id for n in ("pelvis_geom", "l_thigh_geom", "r_thigh_geom")]
    best = None
    for knee in np.radians(np.arange(60.0, 131.0, 1.0)):
        q = set_joints(layout, base, {f"{s}_{j}": v for s in "lr" for j, v in
                                      (("shin_y", knee), ("foot_y", -(SIT_HIP_FLEX + knee)))})
        data.qpos[:layout.nq] = q
        mujoco.mj_kinematics(model, data)
        q[layout.root_qpos + 2] += seat_height + 0.003 - lowest_geom_z(model, data, seat_geoms)
        sole = lowest_sole_z(model, data, layout, q)
        if best is None or abs(sole) < abs(best[0]):
            best = (sole, q)
    q = best[1]
    # hands resting on the thighs, half way to the knees
    data.qpos[:layout.nq] = q
    mujoco.mj_kinematics(model, data)
    targets = {}
    for side in "lr":
        hip, knee = data.xpos[model.body(f"{side}_thigh").id], data.xpos[model.body(
            f"{side}_shin").id]
        targets[f"{side}_hand"] = 0.4 * hip + 0.6 * knee + np.array([0.0, 0.0, 0.11])
    return solve_ik(model, data, layout, q, targets, ARM_JOINTS)


def pin_feet(model, data, layout: JointLayout, frames: np.ndarray, q0: np.ndarray,
             q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Re-solve the legs of blended frames so that each ankle moves on the straight line
    between its positions in q0 and q1 (at the blend weights s) instead of swinging."""
    ankles = {}
    for name, q in (("start", q0), ("end", q1)):
        data.qpos[:layout.nq] = q
        mujoco.mj_kinematics(model, data)
        ankles[name] = {side: data.xpos[model.body(f"{side}_foot").id].copy() for side in "lr"}
    legs = [f"{side}_{b}_{a}" for side in "lr" for b in ("thigh", "shin") for a in "xyz"]
    out = frames.copy()
    for t, w in enumerate(s):
        targets = {f"{side}_foot": (1 - w) * ankles["start"][side] + w * ankles["end"][side]
                   for side in "lr"}
        out[t] = solve_ik(model, data, layout, frames[t], targets, legs)
    return out


ARM_JOINTS = [f"{s}_{b}_{a}" for s in "lr" for b in ("upper_arm", "forearm") for a in "xyz"]


# Reaching: the shoulder's swing and lift and the elbow's flexion, three hinges for a 3D
# target per arm, so the solution is unique near a start pose; no twist.
REACH_JOINTS = [f"{s}_{j}" for s in "lr" for j in ("upper_arm_x", "upper_arm_z", "forearm_z")]
# Arms forward at chest height, elbows bent: where reaching starts from (right side; the left
# mirrors the x and z hinges).
REACH_START = {"upper_arm_z": 1.3, "upper_arm_x": 0.5, "forearm_z": 0.8}


def reach_start(layout: JointLayout, qpos: np.ndarray) -> np.ndarray:
    values = {}
    for side, sign in (("r", 1.0), ("l", -1.0)):
        for name, value in REACH_START.items():
            values[f"{side}_{name}"] = sign * value
        values[f"{side}_upper_arm_y"] = 0.0
        values[f"{side}_forearm_x"] = 0.0
        values[f"{side}_forearm_y"] = 0.0
    return set_joints(layout, qpos, values)


def push_pose(model, data, layout: JointLayout, qpos: np.ndarray, left: np.ndarray,
              right: np.ndarray) -> np.ndarray:
    """qpos with the arms moved so that the wrists reach ``left`` and ``right``, starting
    from the arm angles in ``qpos`` (pass the previous frame's solution for continuity)."""
    return solve_ik(model, data, layout, qpos, {"l_hand": left, "r_hand": right},
                    REACH_JOINTS)
