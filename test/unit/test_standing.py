"""The body stands under PD at its own pose, and PD tracking of a walk reports its falls."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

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


def _standing_sink_mm(layout, physics_hz: float, substeps: int, timeconst: float,
                      floor_margin: float = 0.0) -> float:
    """How deep (mm) the lowest sole point of the neutral pose sits below the floor, on
    average over its second and third second of standing under PD at its own pose."""
    from ego_pose_ros.dynamics.standing import standing_sim

    angles = stand_pose(layout, np.zeros((1, layout.num_joints)))
    sim = standing_sim(layout, angles, physics_hz, substeps, contact_timeconst=timeconst,
                       floor_margin=floor_margin)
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


def test_a_floor_margin_holds_the_soles_above_the_floor_by_less_than_the_margin(layout):
    import pytest

    from ego_pose_ros.dynamics.sim import SceneSim

    sink = _standing_sink_mm(layout, 210.0, 7, 0.0096)
    lifted = _standing_sink_mm(layout, 210.0, 7, 0.0096, floor_margin=0.002)
    assert sink > 0.0  # without a margin the loaded soles sit in the floor
    # with one they rest above it, by the margin less what the contact needs to sink
    assert -2.0 < lifted < 0.0 and lifted == pytest.approx(sink - 2.0, abs=0.1)
    with pytest.raises(ValueError,
                       match=r"floor_margin must be within \[0, 0.01\] m, found -0.001"):
        SceneSim([], layout, 210.0, 7, floor_margin=-0.001)
    margin = SceneSim([], layout, 210.0, 7, contact_timeconst=0.0096, floor_margin=0.002)
    with pytest.raises(ValueError, match="with the same contacts"):
        SceneSim([], layout, 210.0, 7, model_from=margin, contact_timeconst=0.0096)


def test_a_contact_stiffer_than_two_physics_steps_is_refused(layout):
    import pytest

    from ego_pose_ros.dynamics.sim import SceneSim

    with pytest.raises(ValueError, match=r"at least two physics steps \(0.01333 s at 150 Hz\)"):
        SceneSim([], layout, 150.0, 5, contact_timeconst=0.01)
    stiff = SceneSim([], layout, 210.0, 7, contact_timeconst=0.0096)
    assert np.all(stiff.model.geom_solref[:, 0] == 0.0096)
    with pytest.raises(ValueError, match="with the same contacts"):
        SceneSim([], layout, 210.0, 7, model_from=stiff, contact_timeconst=0.01)


def _seated_on_a_chair(model, layout):
    """A seated pose (dataset/poses.py) on a 0.47 m chair and the chair, as a sit take
    builds them: the pelvis 0.19 m in front of the backrest, facing away from it."""
    import mujoco

    from ego_pose_ros.dataset.poses import sit_pose
    from ego_pose_ros.scene.objects import make_chair

    chair = make_chair(np.random.default_rng(0))
    chair.position, chair.yaw = np.zeros(3), 0.0
    sit_xy = np.array([-chair.meta["seat_depth"] / 2 + 0.19, 0.0])
    stand = stand_pose(layout, np.zeros((1, layout.num_joints)))
    q = sit_pose(model, mujoco.MjData(model), layout, stand, chair.meta["seat_height"],
                 sit_xy, 0.0)
    return q, chair


def test_the_glutes_meet_the_seat_with_the_thighs(model, layout):
    import mujoco

    from ego_pose_ros.dataset.poses import lowest_geom_z

    q, chair = _seated_on_a_chair(model, layout)
    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    thighs = lowest_geom_z(model, data, [model.geom(f"{s}_thigh_geom").id for s in "lr"])
    glutes = lowest_geom_z(model, data, [model.geom("glutes_geom").id])
    assert thighs == pytest.approx(chair.meta["seat_height"] + 0.003, abs=1e-6)
    assert glutes == pytest.approx(thighs, abs=0.005)
    # massless: the pelvis weighs what its own capsule does, so the glutes add contacts only
    from ego_pose_ros.humanoid import spec

    pelvis = spec.body("pelvis").mass_fraction * spec.TOTAL_MASS_KG
    assert model.body_mass[model.body("pelvis").id] == pytest.approx(pelvis, abs=1e-3)


def test_a_seated_pose_stays_seated_under_pd(model, layout):
    from scipy.spatial.transform import Rotation

    from ego_pose_ros.dynamics.sim import SceneSim

    q, chair = _seated_on_a_chair(model, layout)
    sim = SceneSim([chair], layout, 210.0, 7, contact_timeconst=0.0096)
    sim.reset(q)
    for _ in range(60):  # 2 s under PD at the seated pose
        sim.step(layout.joint_angles(q))
    end = sim.qpos()
    # resting on the thighs' front ends alone, the body rocked back 5.8 deg and its root
    # sank 3.2 cm; on the glutes and thighs it settles into the contact by a few mm
    assert abs(end[2] - q[2]) < 0.01
    tilt = Rotation.from_quat(np.r_[q[4:7], q[3]]).inv() * Rotation.from_quat(
        np.r_[end[4:7], end[3]])
    assert np.degrees(tilt.magnitude()) < 2.0
