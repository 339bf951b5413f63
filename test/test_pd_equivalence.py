"""Our PD (P term from the motor actuators, D as implicit joint damping) behaves like MuJoCo's
own position actuators with the same gains and the same damping."""

from __future__ import annotations

import mujoco
import numpy as np

from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.dynamics.sim import SceneSim


def test_pd_tracking_matches_mujoco_position_actuators(sample_refs, layout):
    ref = TakeReference.load(sample_refs[2])
    ours = SceneSim([], layout)
    theirs = SceneSim([], layout)
    m = theirs.model
    act = layout.actuator_of_joint
    # position servo: force = kp (ctrl - q), within the torque limit; damping stays implicit
    m.actuator_gaintype[act] = mujoco.mjtGain.mjGAIN_FIXED
    m.actuator_gainprm[act, 0] = layout.kp
    m.actuator_biastype[act] = mujoco.mjtBias.mjBIAS_AFFINE
    m.actuator_biasprm[act, :3] = np.c_[np.zeros_like(layout.kp), -layout.kp,
                                        np.zeros_like(layout.kp)]
    m.actuator_ctrllimited[act] = 0
    m.actuator_forcelimited[act] = 1
    m.actuator_forcerange[act] = np.c_[-layout.torque_limit, layout.torque_limit]
    for sim in (ours, theirs):
        sim.reset(ref.gt_qpos[0], ref.gt_qvel[0])
    worst = 0.0
    for t in range(1, 16):
        target = layout.joint_angles(ref.gt_qpos[t])
        ours.step(target)
        theirs.data.ctrl[act] = target
        for _ in range(theirs.tracker.substeps):
            mujoco.mj_step(m, theirs.data)
        worst = max(worst, float(np.abs(layout.joint_angles(ours.qpos())
                                        - layout.joint_angles(theirs.qpos())).max()))
    assert worst < 1e-6, worst
