"""Our PD law applied in Python (P term through the motors, D as implicit joint damping) and
the same law applied by MuJoCo's position servos (what the policy's scenes use) give the same
motion."""

from __future__ import annotations

import numpy as np

from ego_pose_ros.dynamics.reference import TakeReference
from ego_pose_ros.dynamics.sim import SceneSim
from ego_pose_ros.dynamics.tracking import PDTracker
from ego_pose_ros.scene.assemble import build_scene


def test_pd_in_python_matches_mujoco_position_servos(sample_refs, layout):
    ref = TakeReference.load(sample_refs[2])
    servo = SceneSim([], layout)
    assert servo.tracker.servo
    model, _ = build_scene([])  # a fresh scene model, its motors as built
    model.opt.timestep = servo.model.opt.timestep
    python = PDTracker(model, layout, servo.tracker.substeps)
    assert not python.servo and model.actuator_biastype[layout.actuator_of_joint[0]] == 0
    servo.reset(ref.gt_qpos[0], ref.gt_qvel[0])
    python.reset(ref.gt_qpos[0], ref.gt_qvel[0])
    worst = 0.0
    for t in range(1, 16):
        target = layout.joint_angles(ref.gt_qpos[t])
        servo.step(target)
        python.step(target)
        worst = max(worst, float(np.abs(layout.joint_angles(servo.qpos())
                                        - layout.joint_angles(python.humanoid_qpos())).max()))
    assert worst < 1e-6, worst
