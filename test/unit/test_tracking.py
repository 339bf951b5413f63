"""PD tracking: it reaches its targets without gravity, respects torque limits, sees falls."""

from __future__ import annotations

import numpy as np

from ego_pose_ros.dynamics.tracking import PDTracker
from ego_pose_ros.humanoid.model import load_model
from ego_pose_ros.humanoid.layout import JointLayout


def test_pd_reaches_its_targets_in_zero_gravity():
    model = load_model()
    model.opt.gravity[:] = 0.0
    layout = JointLayout.from_model(model)
    tracker = PDTracker(model, layout)
    q0 = model.qpos0.copy()
    q0[2] = 2.0  # floating, away from the floor
    tracker.reset(q0)
    rng = np.random.default_rng(0)
    lo, hi = layout.joint_range[:, 0], layout.joint_range[:, 1]
    target = np.clip(rng.normal(0.0, 0.3, layout.num_joints), lo + 0.05, hi - 0.05)
    for _ in range(60):  # 2 s
        tracker.step(target)
    error = np.abs(layout.joint_angles(tracker.humanoid_qpos()) - target)
    assert np.median(error) < 0.02 and error.max() < 0.15
    ctrl = tracker.data.ctrl[layout.actuator_of_joint]
    assert np.all(np.abs(ctrl) <= layout.torque_limit + 1e-9)


def test_a_fall_is_reported_and_reset_restores_the_pose():
    model = load_model()
    layout = JointLayout.from_model(model)
    tracker = PDTracker(model, layout)
    lying = model.qpos0.copy()
    lying[2] = 0.15
    lying[3:7] = [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]  # pitched onto its face
    tracker.reset(lying)
    assert tracker.fallen()
    standing = model.qpos0.copy()
    tracker.reset(standing)
    assert not tracker.fallen()
    np.testing.assert_array_equal(tracker.humanoid_qpos(), standing)
    assert tracker.dt == np.float64(model.opt.timestep * 15)
