"""The body stands under PD at its own pose, and PD tracking of a walk reports its falls."""

from __future__ import annotations

import dataclasses

import numpy as np

from ego_pose_ros.dataset.poses import stand_pose
from ego_pose_ros.dynamics.standing import stand_seconds, walk_falls
from ego_pose_ros.humanoid.model import cmu_dir
from ego_pose_ros.motion.retarget import load_motion


def test_a_neutral_pose_stands_ten_seconds(layout):
    assert stand_seconds(layout, stand_pose(layout, np.zeros((1, layout.num_joints)))) == 10.0


def test_the_anchors_half_gains_cannot_stand(layout):
    # EgoPose's x0.5 multiplier is a quarter of ours: the ankles are too weak to hold 70 kg.
    weak = dataclasses.replace(layout, kp=layout.kp / 4, kd=layout.kd / 4,
                               torque_limit=layout.torque_limit / 4)
    assert stand_seconds(weak, stand_pose(layout, np.zeros((1, layout.num_joints)))) < 3.0


def test_walk_falls_counts_and_resets(model, layout):
    m = load_motion(cmu_dir() / "07_01.bvh", model).motion
    still = np.repeat(m.qpos[:1], 31, axis=0)  # the first frame held for a second
    out = walk_falls(layout, [("walk", m.qpos, m.qvel), ("still", still, np.zeros((31, layout.nv)))])
    assert out.seconds == (m.num_frames + 31) / 30.0
    assert set(out.per_motion) == {"walk", "still"}
    assert out.falls == sum(out.per_motion.values()) and out.per_motion["walk"] >= 1
