"""PD tracking of a target pose by the simulated humanoid (the zero-residual controller).

Per 30 Hz control step, SUBSTEPS physics steps of 1/450 s; at each, every hinge gets
tau = kp (q_d - q) + kd (qdot_d - qdot), clipped to its torque limit (gains and limits from the model's
actuators). The humanoid model carries kd as joint damping, which its implicitfast integrator
treats implicitly (an explicit D term at 450 Hz is unstable for the light feet and hands);
for those joints the actuator applies only the P term. A joint without model damping gets
the D term explicitly. The root is not actuated: the humanoid must balance on its own, which PD
tracking of a kinematic pose alone does not do for long. A fall (head below
FALL_HEAD_HEIGHT_M, or the pelvis below FALL_PELVIS_HEIGHT_M) is reported so that the caller
can reset, as the seed does.

The target velocity qdot_d (velocity feed-forward) is optional and zero by default; since the
D term lives in the joint damping, it enters as a shifted position target,
q_d + (kd / kp) qdot_d, which is the same torque. Over the 29 shipped walks under PD tracking
of their own poses it cut falls from 91 to 82 at the same gains.

The policy (a residual on q_d) builds on this; with a zero residual it is exactly this.

``servo=True`` makes MuJoCo apply the same law itself: the tracker turns the model's motors
into position servos (force kp (ctrl - q) within the torque limit, the damping staying
implicit), sets the target once per control step and runs the substeps in one ``mj_step``
call. It is the same motion (test_pd_equivalence: under 1e-6 rad over half a second) without a
Python round trip per substep; the tracker then owns (and changes) the model.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ego_pose_ros.humanoid import spec
from ego_pose_ros.humanoid.layout import JointLayout

FALL_HEAD_HEIGHT_M = 0.6
FALL_PELVIS_HEIGHT_M = 0.3


def to_position_servos(model: mujoco.MjModel, layout: JointLayout) -> None:
    """Turn the humanoid's motors into position servos with its gains, in place."""
    act = layout.actuator_of_joint
    model.actuator_gaintype[act] = mujoco.mjtGain.mjGAIN_FIXED
    model.actuator_gainprm[act, 0] = layout.kp
    model.actuator_biastype[act] = mujoco.mjtBias.mjBIAS_AFFINE
    model.actuator_biasprm[act, :3] = np.c_[np.zeros_like(layout.kp), -layout.kp,
                                            np.zeros_like(layout.kp)]
    model.actuator_ctrllimited[act] = 0
    model.actuator_forcelimited[act] = 1
    model.actuator_forcerange[act] = np.c_[-layout.torque_limit, layout.torque_limit]


class PDTracker:
    def __init__(self, model: mujoco.MjModel, layout: JointLayout,
                 substeps: int = spec.CONTROL_SUBSTEPS, servo: bool = False):
        self.model, self.layout, self.substeps = model, layout, substeps
        self.data = mujoco.MjData(model)
        self.head = model.body("head").id
        self.pelvis = model.body("pelvis").id
        self.act = layout.actuator_of_joint
        # the D term that the model's implicit joint damping does not already apply
        self.kd_explicit = np.where(model.dof_damping[layout.joint_qvel] > 0, 0.0, layout.kd)
        self.servo = servo
        if servo:
            if np.any(self.kd_explicit > 0):
                raise ValueError("position servos need the D term as joint damping")
            to_position_servos(model, layout)

    @property
    def dt(self) -> float:
        return self.model.opt.timestep * self.substeps

    def reset(self, qpos: np.ndarray, qvel: np.ndarray | None = None) -> None:
        """Set the humanoid's state (other bodies keep theirs) and recompute."""
        L = self.layout
        self.data.qpos[:L.nq] = qpos
        self.data.qvel[:L.nv] = 0.0 if qvel is None else qvel
        mujoco.mj_forward(self.model, self.data)

    def set_free_body(self, qpos_adr: int, position, quat_wxyz) -> None:
        self.data.qpos[qpos_adr:qpos_adr + 3] = position
        self.data.qpos[qpos_adr + 3:qpos_adr + 7] = quat_wxyz

    def step(self, target_angles: np.ndarray, target_velocities: np.ndarray | None = None
             ) -> bool:
        """Track ``target_angles`` (J,) for one control step, with ``target_velocities``
        (J,) as velocity feed-forward where given; returns True on a fall."""
        L, d = self.layout, self.data
        if target_velocities is not None:
            target_angles = target_angles + (L.kd / L.kp) * target_velocities
        if self.servo:
            d.ctrl[self.act] = target_angles
            mujoco.mj_step(self.model, d, nstep=self.substeps)
            return self.fallen()
        lo, hi = -L.torque_limit, L.torque_limit
        for _ in range(self.substeps):
            q = d.qpos[L.joint_qpos]
            qd = d.qvel[L.joint_qvel]
            d.ctrl[self.act] = np.clip(L.kp * (target_angles - q) - self.kd_explicit * qd, lo, hi)
            mujoco.mj_step(self.model, d)
        return self.fallen()

    def step_balanced(self, target_angles: np.ndarray, target_velocities: np.ndarray | None,
                      feedback, ref_qpos: np.ndarray, ref_qvel: np.ndarray) -> bool:
        """:meth:`step` with a :class:`~ego_pose_ros.dynamics.balance.BalanceFeedback` toward
        the target state (``ref_qpos``, ``ref_qvel``): the swing foot placed once per control
        step, the stance legs' torques recomputed every physics step and added to the PD
        torque before the limit (a servo gets the target that makes its force that sum)."""
        L, d = self.layout, self.data
        if target_velocities is not None:
            target_angles = target_angles + (L.kd / L.kp) * target_velocities
        shares = feedback.stance_shares(d)
        target_angles = target_angles + feedback.step_offsets(d, ref_qpos, ref_qvel, shares)
        lim = L.torque_limit
        for k in range(self.substeps):
            if k:
                shares = feedback.stance_shares(d)
            q = d.qpos[L.joint_qpos]
            u = L.kp * (target_angles - q) + feedback.leg_torques(d, ref_qpos, ref_qvel, shares)
            if self.servo:
                d.ctrl[self.act] = q + np.clip(u, -lim, lim) / L.kp
            else:
                d.ctrl[self.act] = np.clip(u - self.kd_explicit * d.qvel[L.joint_qvel], -lim, lim)
            mujoco.mj_step(self.model, d)
        return self.fallen()

    def fallen(self) -> bool:
        return bool(self.data.xpos[self.head, 2] < FALL_HEAD_HEIGHT_M
                    or self.data.xpos[self.pelvis, 2] < FALL_PELVIS_HEIGHT_M)

    def humanoid_qpos(self) -> np.ndarray:
        return self.data.qpos[:self.layout.nq].copy()

    def humanoid_qvel(self) -> np.ndarray:
        return self.data.qvel[:self.layout.nv].copy()
