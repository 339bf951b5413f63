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


def _standing_sink_mm(layout, physics_hz: float, substeps: int, timeconst: float) -> float:
    """How deep (mm) the lowest sole point of the neutral pose sits below the floor, on
    average over its second and third second of standing under PD at its own pose."""
    from ego_pose_ros.dynamics.standing import standing_sim

    angles = stand_pose(layout, np.zeros((1, layout.num_joints)))
    sim = standing_sim(layout, angles, physics_hz, substeps, contact_timeconst=timeconst)
    lows = []
    for t in range(90):
        assert not sim.step(angles)
        if t >= 30:
            lows.append(sim.data.site_xpos[layout.foot_site_ids, 2].min())
    return -1000.0 * float(np.mean(lows))


def test_a_stiffer_contact_lets_the_soles_sink_less(layout):
    default = _standing_sink_mm(layout, 150.0, 5, 0.02)
    stiff = _standing_sink_mm(layout, 210.0, 7, 0.0096)
    assert 0.0 < stiff < 0.6 * default  # resting on the floor, not bouncing off it


def test_a_contact_stiffer_than_two_physics_steps_is_refused(layout):
    import pytest

    from ego_pose_ros.dynamics.sim import SceneSim

    with pytest.raises(ValueError, match=r"at least two physics steps \(0.01333 s at 150 Hz\)"):
        SceneSim([], layout, 150.0, 5, contact_timeconst=0.01)
    stiff = SceneSim([], layout, 210.0, 7, contact_timeconst=0.0096)
    assert np.all(stiff.model.geom_solref[:, 0] == 0.0096)
    with pytest.raises(ValueError, match="with the same contacts"):
        SceneSim([], layout, 210.0, 7, model_from=stiff, contact_timeconst=0.01)
