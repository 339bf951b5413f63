"""The humanoid model: tree, masses, limits, gains, camera, layout, and the shipped MJCF."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ego_pose_ros.humanoid import spec
from ego_pose_ros.humanoid.camera import CameraIntrinsics
from ego_pose_ros.humanoid.kinematics import finite_difference_qvel, forward_kinematics
from ego_pose_ros.humanoid.layout import JointLayout
from ego_pose_ros.humanoid.mjcf import build_mjcf
from ego_pose_ros.humanoid.model import humanoid_xml_path, reference_skeleton

REQUIRED = ["pelvis", "abdomen", "chest", "neck", "head"] + [
    f"{s}_{part}" for s in "lr" for part in
    ("collar", "upper_arm", "forearm", "hand", "thigh", "shin", "foot")]


def test_shipped_mjcf_is_the_generators_output():
    assert humanoid_xml_path().read_text() == build_mjcf(reference_skeleton()), (
        "assets/humanoid.xml is stale: run `ego_pose build-humanoid`")


def test_tree_follows_the_cmu_skeleton(model):
    names = [model.body(i).name for i in range(1, model.nbody)]
    assert sorted(names) == sorted(REQUIRED)
    parent = {model.body(i).name: model.body(model.body_parentid[i]).name
              for i in range(1, model.nbody)}
    assert parent["l_hand"] == "l_forearm" and parent["l_forearm"] == "l_upper_arm"
    assert parent["l_upper_arm"] == "l_collar" and parent["l_collar"] == "chest"
    assert parent["r_foot"] == "r_shin" and parent["r_shin"] == "r_thigh"
    assert parent["r_thigh"] == "pelvis" and parent["head"] == "neck"
    # bone lengths are the BVH's (README: upper arm 0.282 m, forearm 0.237, thigh 0.368,
    # shin 0.454)
    for body, length in [("r_forearm", 0.282), ("r_hand", 0.237), ("r_shin", 0.368),
                         ("r_foot", 0.454)]:
        assert np.linalg.norm(model.body(body).pos) == pytest.approx(length, abs=0.002)


def test_masses_are_human(model):
    mass = {model.body(i).name: model.body_mass[i] for i in range(1, model.nbody)}
    assert sum(mass.values()) == pytest.approx(70.0, abs=0.5)
    assert mass["l_thigh"] == pytest.approx(mass["r_thigh"])
    assert mass["r_thigh"] > mass["r_shin"] > mass["r_foot"]
    assert mass["r_upper_arm"] > mass["r_forearm"] > mass["r_hand"]
    trunk = mass["pelvis"] + mass["abdomen"] + mass["chest"] + mass["l_collar"] + mass["r_collar"]
    assert trunk / 70.0 == pytest.approx(0.4346, abs=0.01)


def test_every_hinge_is_limited_and_actuated_with_design_gains(model, layout):
    assert layout.num_joints == 3 * (len(spec.BODIES) - 1) == model.nu
    assert np.all(layout.joint_range[:, 0] < layout.joint_range[:, 1])
    assert np.all(model.jnt_limited[1:])
    gains = dict(zip(layout.joint_names, zip(layout.kp, layout.kd)))
    assert gains["r_thigh_y"] == (1000.0, 100.0)  # 500/50 x 2
    assert gains["abdomen_x"] == (2000.0, 200.0)
    assert gains["l_forearm_z"] == (600.0, 60.0)
    assert gains["head_z"] == (200.0, 20.0)
    np.testing.assert_allclose(layout.torque_limit, layout.kp * spec.TORQUE_LIMIT_RAD)
    # human limits: the knee bends one way, the hip flexes far forward, not far back
    rng = dict(zip(layout.joint_names, np.degrees(layout.joint_range)))
    assert rng["r_shin_y"][0] <= 0 < 140 <= rng["r_shin_y"][1]
    assert rng["l_thigh_y"][0] <= -110 and rng["l_thigh_y"][1] <= 40
    # left mirrors right about the sagittal plane
    np.testing.assert_allclose(rng["l_upper_arm_x"], -rng["r_upper_arm_x"][::-1])


def test_contacts_body_with_floor_not_with_itself(model):
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    body_geoms = [g for g in range(model.ngeom) if g != floor]
    for g in body_geoms:
        a, b = model.geom_contype[g], model.geom_conaffinity[g]
        assert (a & model.geom_conaffinity[floor]) or (model.geom_contype[floor] & b)
        assert not (a & b)  # body-body pairs never collide


def test_standing_rest_pose_stands_on_its_soles(model, layout):
    qpos = model.qpos0.copy()
    poses = forward_kinematics(model, qpos)
    sole = poses.site_pos[0, layout.foot_site_ids, 2]
    np.testing.assert_allclose(sole, sole[0], atol=1e-9)  # level feet in the rest pose
    head = poses.body_pos[0, model.body("head").id, 2] - sole[0]
    assert 1.45 < head < 1.65  # head joint height of an adult


def test_head_camera_looks_forward_and_down(model, layout):
    poses = forward_kinematics(model, model.qpos0)
    R = poses.site_mat[0, layout.head_camera_site]  # columns: optical x right, y down, z fwd
    forward, right, down = R[:, 2], R[:, 0], R[:, 1]
    pitch = np.degrees(np.arcsin(-forward[2]))
    assert pitch == pytest.approx(spec.HEAD_CAMERA_PITCH_DEG, abs=1e-5)
    assert forward[0] > 0.9 and right[1] == pytest.approx(-1.0) and down[2] < -0.9
    # the MuJoCo camera looks along its -z: the same direction as the optical z
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    cam = data.cam_xmat[layout.head_camera].reshape(3, 3)
    np.testing.assert_allclose(-cam[:, 2], forward, atol=1e-6)
    np.testing.assert_allclose(data.cam_xpos[layout.head_camera],
                               poses.site_pos[0, layout.head_camera_site], atol=1e-9)
    # on the forehead: in front of and above the head joint (rest pose: head frame = world),
    # just outside the head sphere
    head = model.body("head").id
    offset = poses.site_pos[0, layout.head_camera_site] - poses.body_pos[0, head]
    assert offset[0] > 0.1 and offset[2] > 0.08 and abs(offset[1]) < 1e-9
    sphere = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "head_geom")
    gap = np.linalg.norm(offset - model.geom_pos[sphere]) - model.geom_size[sphere, 0]
    assert 0.0 < gap < 0.03


def test_intrinsics_default_matches_the_camera(model, layout):
    k = CameraIntrinsics.head_camera_default()
    assert (k.width, k.height) == spec.HEAD_CAMERA_SIZE
    assert model.cam_fovy[layout.head_camera] == pytest.approx(k.fovy_deg)
    # a ray at half the vertical field of view lands on the image's top edge
    half = np.radians(k.fovy_deg) / 2
    v = k.project(np.array([[0.0, -np.tan(half), 1.0]]))[0, 1]
    assert v == pytest.approx(-0.5)
    K = k.matrix()
    assert K[0, 0] == K[1, 1] and K[0, 2] == (k.width - 1) / 2


def test_layout_round_trips_qpos_and_qvel(layout):
    rng = np.random.default_rng(0)
    pos, quat = rng.normal(size=(5, 3)), rng.normal(size=(5, 4))
    angles = rng.normal(size=(5, layout.num_joints))
    q = layout.compose_qpos(pos, quat, angles)
    np.testing.assert_array_equal(layout.root_pos(q), pos)
    np.testing.assert_array_equal(layout.root_quat(q), quat)
    np.testing.assert_array_equal(layout.joint_angles(q), angles)
    lin, ang, jv = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)), rng.normal(
        size=(5, layout.num_joints))
    v = layout.compose_qvel(lin, ang, jv)
    np.testing.assert_array_equal(layout.root_linvel(v), lin)
    np.testing.assert_array_equal(layout.root_angvel(v), ang)
    np.testing.assert_array_equal(layout.joint_velocities(v), jv)
    with pytest.raises(ValueError, match="expected qpos with last axis"):
        layout.check_qpos(np.zeros(3))


def test_layout_rejects_a_model_that_is_not_the_humanoid():
    other = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint name='root'/><geom size='1'/></body>"
        "</worldbody></mujoco>")
    with pytest.raises(ValueError, match="expected the ego_pose humanoid"):
        JointLayout.from_model(other)


def test_finite_difference_qvel_of_a_known_motion(model, layout):
    t = np.arange(10) / 30.0
    angles = np.outer(t, np.full(layout.num_joints, 0.5))  # 0.5 rad/s everywhere
    pos = np.stack([t * 1.2, np.zeros_like(t), np.ones_like(t)], axis=1)  # 1.2 m/s along x
    yaw = 0.3 * t  # 0.3 rad/s about z
    quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], axis=1)
    qvel = finite_difference_qvel(model, layout.compose_qpos(pos, quat, angles), 1 / 30.0)
    np.testing.assert_allclose(layout.joint_velocities(qvel), 0.5, atol=1e-9)
    np.testing.assert_allclose(layout.root_linvel(qvel), [[1.2, 0, 0]] * 10, atol=1e-9)
    np.testing.assert_allclose(layout.root_angvel(qvel), [[0, 0, 0.3]] * 10, atol=1e-9)
