"""The joint layout: named access to qpos / qvel, joints, bodies and end effectors.

No code outside this module slices qpos by numbers. The layout is read from a compiled
MjModel, so it stays right when the model (or a scene around it) changes.

qpos = [root position (3, world, m), root quaternion (4, w x y z, world), hinge angles (rad)]
qvel = [root linear velocity (3, world, m/s), root angular velocity (3, root frame, rad/s),
        hinge velocities (rad/s)]
These are MuJoCo's free-joint conventions.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ego_pose_ros.humanoid import spec


@dataclass(frozen=True)
class JointLayout:
    """Where each part of the humanoid's state lives in a model's qpos, qvel and ctrl."""

    nq: int
    nv: int
    root_qpos: int  # address of the root's 7 qpos (position 3, quaternion 4)
    root_qvel: int  # address of the root's 6 qvel (linear 3, angular 3)
    joint_names: tuple[str, ...]  # the non-root hinges, in model order
    joint_qpos: np.ndarray  # (J,) qpos address of each hinge
    joint_qvel: np.ndarray  # (J,) qvel address of each hinge
    joint_range: np.ndarray  # (J, 2) limits, rad
    actuator_of_joint: np.ndarray  # (J,) actuator index driving each hinge
    kp: np.ndarray  # (J,) PD gains, from the actuators' user data
    kd: np.ndarray
    torque_limit: np.ndarray  # (J,)
    body_names: tuple[str, ...]  # the humanoid's bodies (pelvis first)
    body_ids: np.ndarray  # (B,) model body ids
    end_effectors: tuple[str, ...]
    end_effector_ids: np.ndarray  # body ids of END_EFFECTORS
    mpjpe_ids: np.ndarray  # body ids of the 15 MPJPE joints
    foot_site_ids: np.ndarray  # (F,) site ids of the sole points
    head_camera_site: int
    head_camera: int

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @classmethod
    def from_model(cls, model: mujoco.MjModel, root_joint: str = "root") -> "JointLayout":
        def jid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if i < 0:
                raise ValueError(f"the model has no joint {name!r}: expected the ego_pose "
                                 "humanoid")
            return i

        def bid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
            if i < 0:
                raise ValueError(f"the model has no body {name!r}: expected the ego_pose humanoid")
            return i

        def sid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
            if i < 0:
                raise ValueError(f"the model has no site {name!r}: expected the ego_pose humanoid")
            return i

        root = jid(root_joint)
        if model.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"joint {root_joint!r} must be a free joint")
        names = []
        for body in spec.BODIES:
            names += [f"{body.name}_{axis}" for axis in body.hinge_order]
        ids = np.array([jid(n) for n in names])
        act_of_joint = np.full(len(names), -1)
        for a in range(model.nu):
            if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
                hits = np.flatnonzero(ids == model.actuator_trnid[a, 0])
                if hits.size:
                    act_of_joint[hits[0]] = a
        if np.any(act_of_joint < 0):
            missing = [n for n, a in zip(names, act_of_joint) if a < 0]
            raise ValueError(f"joints without an actuator: {missing}")
        if model.nuser_actuator < 2:
            raise ValueError("the actuators carry no kp/kd user data (nuser_actuator < 2)")
        user = model.actuator_user[act_of_joint]
        return cls(
            nq=model.nq,
            nv=model.nv,
            root_qpos=int(model.jnt_qposadr[root]),
            root_qvel=int(model.jnt_dofadr[root]),
            joint_names=tuple(names),
            joint_qpos=model.jnt_qposadr[ids].copy(),
            joint_qvel=model.jnt_dofadr[ids].copy(),
            joint_range=model.jnt_range[ids].copy(),
            actuator_of_joint=act_of_joint,
            kp=user[:, 0].copy(),
            kd=user[:, 1].copy(),
            torque_limit=model.actuator_ctrlrange[act_of_joint, 1].copy(),
            body_names=tuple(b.name for b in spec.BODIES),
            body_ids=np.array([bid(b.name) for b in spec.BODIES]),
            end_effectors=spec.END_EFFECTORS,
            end_effector_ids=np.array([bid(n) for n in spec.END_EFFECTORS]),
            mpjpe_ids=np.array([bid(n) for n in spec.MPJPE_BODIES]),
            foot_site_ids=np.array([sid(s) for pair in spec.FOOT_SITES.values() for s in pair]),
            head_camera_site=sid("head_camera"),
            head_camera=int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "head_camera")),
        )

    # qpos / qvel access; every method takes (..., nq) or (..., nv) arrays.
    def root_pos(self, qpos: np.ndarray) -> np.ndarray:
        return qpos[..., self.root_qpos:self.root_qpos + 3]

    def root_quat(self, qpos: np.ndarray) -> np.ndarray:
        return qpos[..., self.root_qpos + 3:self.root_qpos + 7]

    def joint_angles(self, qpos: np.ndarray) -> np.ndarray:
        return qpos[..., self.joint_qpos]

    def root_linvel(self, qvel: np.ndarray) -> np.ndarray:
        return qvel[..., self.root_qvel:self.root_qvel + 3]

    def root_angvel(self, qvel: np.ndarray) -> np.ndarray:
        return qvel[..., self.root_qvel + 3:self.root_qvel + 6]

    def joint_velocities(self, qvel: np.ndarray) -> np.ndarray:
        return qvel[..., self.joint_qvel]

    def compose_qpos(self, root_pos, root_quat, joint_angles) -> np.ndarray:
        root_pos = np.asarray(root_pos, float)
        qpos = np.zeros(root_pos.shape[:-1] + (self.nq,))
        qpos[..., self.root_qpos:self.root_qpos + 3] = root_pos
        qpos[..., self.root_qpos + 3:self.root_qpos + 7] = root_quat
        qpos[..., self.joint_qpos] = joint_angles
        return qpos

    def compose_qvel(self, root_linvel, root_angvel, joint_velocities) -> np.ndarray:
        root_linvel = np.asarray(root_linvel, float)
        qvel = np.zeros(root_linvel.shape[:-1] + (self.nv,))
        qvel[..., self.root_qvel:self.root_qvel + 3] = root_linvel
        qvel[..., self.root_qvel + 3:self.root_qvel + 6] = root_angvel
        qvel[..., self.joint_qvel] = joint_velocities
        return qvel

    def check_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """Return qpos as float array, raising ValueError if its last axis is not nq."""
        qpos = np.asarray(qpos, float)
        if qpos.shape[-1:] != (self.nq,):
            raise ValueError(f"expected qpos with last axis {self.nq}, found shape {qpos.shape}")
        return qpos
