"""Balance feedback for PD tracking: what keeps a body with no learned controller up on a
performable truth (the benchmark's ``ground_truth`` row, ``gt_walk_falls_balanced``).

Plain PD tracking of the true hinge angles has no balance: the root is not actuated, nothing
turns a tilting body back, and it falls about 0.8 s after every reset. Two classic feedbacks
on top of it, both made of the humanoid's own joint torques (no external force on any body;
each hinge's PD and feedback torque together within its torque limit):

- **a virtual wrench on the pelvis, realised by the stance legs** (virtual model control,
  Pratt et al. 2001; the stance-hip torso control of SIMBICON, Yin et al. 2007): a torque
  ``torso_kp rotvec(R_d R^T) + torso_kd (w_d - w)`` turning the pelvis toward the target root
  orientation (its heading part scaled by ``yaw_share``) and a horizontal force
  ``pelvis_kp (p_d - p) + pelvis_kd (v_d - v)`` toward the target root position. With a sole on
  the floor, the leg's hinge torques ``tau = -J^T w`` (``J`` the foot's 6 x 9 Jacobian over the
  leg's hinges) push the pelvis with the wrench ``w``; each leg takes the share of the floor's
  normal force its foot carries, and a body in the air gets none.
- **swing-foot placement** (SIMBICON): in single support the swing hip's targets move the
  swing foot by ``step_cd (d - d_ref) + step_cv (v - v_ref)`` horizontally, ``d`` the centre
  of mass from the stance foot and ``v`` the root's velocity, so that a body falling forward
  steps further forward than the truth did.

The gains were chosen by a sweep over a third of the training split's sit, push and avoid
takes (README, "The humanoid"). The policies are trained and run without it: their PD tracking
is plain, and their balance is what they learn (and, for ours_rfc, the residual root force).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from ego_pose_ros.humanoid.layout import JointLayout

LEG_BODIES = ("thigh", "shin", "foot")  # each leg's hinges, hip to ankle


@dataclass(frozen=True)
class BalanceGains:
    torso_kp: float = 3000.0  # N m / rad
    torso_kd: float = 150.0  # N m s / rad
    yaw_share: float = 0.0  # of the torso gains, on the heading
    pelvis_kp: float = 300.0  # N / m, horizontal
    pelvis_kd: float = 100.0  # N s / m
    step_cd: float = 0.0  # swing foot m per m of centre-of-mass offset
    step_cv: float = 0.3  # swing foot m per m/s of root velocity error
    single_support: float = 0.8  # a foot carrying this share of the load is the stance foot

    def to_dict(self) -> dict:
        return asdict(self)


def _rotvec(R: np.ndarray) -> np.ndarray:
    """The rotation vector (axis times angle, rad) of a rotation matrix."""
    q, v = np.zeros(4), np.zeros(3)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


class BalanceFeedback:
    """The two feedbacks of one simulated scene (its model's body, geom and dof ids)."""

    def __init__(self, model: mujoco.MjModel, layout: JointLayout, gains: BalanceGains):
        self.model, self.layout, self.gains = model, layout, gains
        self.pelvis = model.body("pelvis").id
        self.feet, self.hinges, self.dofs, self.foot_geoms = [], [], [], []
        for side in ("l", "r"):
            foot = model.body(f"{side}_foot").id
            idx = np.array([i for i, n in enumerate(layout.joint_names)
                            if n.split("_")[0] == side and n.split("_")[1] in LEG_BODIES])
            if len(idx) != 9:
                raise ValueError(f"expected 9 hinges in the {side} leg, found {len(idx)}")
            self.feet.append(foot)
            self.hinges.append(idx)  # hip (3), knee (3), ankle (3), in model order
            self.dofs.append(layout.joint_qvel[idx])
            self.foot_geoms.append(set(np.flatnonzero(model.geom_bodyid == foot).tolist()))
        self._jacp, self._jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        self._force = np.zeros(6)
        self._ref = mujoco.MjData(model)

    def stance_shares(self, data: mujoco.MjData) -> np.ndarray:
        """(2,) the share of the floor's normal force on the left and right foot (zeros in
        the air)."""
        load = np.zeros(2)
        for i in range(data.ncon):
            c = data.contact[i]
            for k, geoms in enumerate(self.foot_geoms):
                if c.geom1 in geoms or c.geom2 in geoms:
                    mujoco.mj_contactForce(self.model, data, i, self._force)
                    load[k] += abs(self._force[0])
        total = load.sum()
        return load / total if total > 1.0 else np.zeros(2)

    def leg_torques(self, data: mujoco.MjData, ref_qpos: np.ndarray, ref_qvel: np.ndarray,
                    shares: np.ndarray) -> np.ndarray:
        """(J,) hinge torques of the stance legs realising the virtual pelvis wrench."""
        g, L = self.gains, self.layout
        out = np.zeros(L.num_joints)
        if not shares.any():
            return out
        R = data.xmat[self.pelvis].reshape(3, 3)
        R_d = np.zeros(9)
        mujoco.mju_quat2Mat(R_d, L.root_quat(ref_qpos))
        R_d = R_d.reshape(3, 3)
        # MuJoCo's free-joint angular velocity is in the body frame
        w = R @ L.root_angvel(data.qvel[:L.nv])
        w_d = R_d @ L.root_angvel(ref_qvel)
        torque = g.torso_kp * _rotvec(R_d @ R.T) + g.torso_kd * (w_d - w)
        torque[2] *= g.yaw_share
        force = (g.pelvis_kp * (L.root_pos(ref_qpos) - L.root_pos(data.qpos[:L.nq]))
                 + g.pelvis_kd * (L.root_linvel(ref_qvel) - L.root_linvel(data.qvel[:L.nv])))
        force[2] = 0.0
        wrench = np.concatenate([force, torque])
        for k in np.flatnonzero(shares):
            mujoco.mj_jacBody(self.model, data, self._jacp, self._jacr, self.feet[k])
            J = np.vstack([self._jacp[:, self.dofs[k]], self._jacr[:, self.dofs[k]]])
            out[self.hinges[k]] -= shares[k] * (J.T @ wrench)
        return out

    def step_offsets(self, data: mujoco.MjData, ref_qpos: np.ndarray, ref_qvel: np.ndarray,
                     shares: np.ndarray) -> np.ndarray:
        """(J,) offsets of the swing hip's target angles placing the swing foot (zero but in
        single support)."""
        g, L, m = self.gains, self.layout, self.model
        out = np.zeros(L.num_joints)
        stance = int(np.argmax(shares))
        if shares[stance] < g.single_support or not (g.step_cd or g.step_cv):
            return out
        r = self._ref
        r.qpos[:L.nq] = ref_qpos
        mujoco.mj_kinematics(m, r)
        mujoco.mj_comPos(m, r)
        foot = self.feet[stance]
        d_sim = data.subtree_com[self.pelvis] - data.xpos[foot]
        d_ref = r.subtree_com[self.pelvis] - r.xpos[foot]
        dv = L.root_linvel(data.qvel[:L.nv]) - L.root_linvel(ref_qvel)
        move = g.step_cd * (d_sim - d_ref) + g.step_cv * dv
        move[2] = 0.0
        swing = 1 - stance
        mujoco.mj_jacBody(m, data, self._jacp, self._jacr, self.feet[swing])
        hip = self.hinges[swing][:3]
        out[hip] = np.linalg.lstsq(self._jacp[:, L.joint_qvel[hip]], move, rcond=None)[0]
        return out
