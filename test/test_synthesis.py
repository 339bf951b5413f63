"""Walk steering, take synthesis, objects and the VIO model (no recordings here)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ego_pose_ros.dataset import takes as T
from ego_pose_ros.dataset.vio import VioNoise, simulate_vio
from ego_pose_ros.dataset.walks import WalkFeatures, chain, heading, integrate
from ego_pose_ros.humanoid.kinematics import forward_kinematics
from ego_pose_ros.scene.assemble import build_scene, deepest_penetration, marker_frame
from ego_pose_ros.scene.objects import make_chair, make_obstacle


@pytest.fixture(scope="module")
def walks07(retargeted, layout):
    return [WalkFeatures.from_motion(r.motion, layout) for name, r in sorted(retargeted.items())
            if name.startswith("07_") and name != "07_12"]


@pytest.fixture(scope="module")
def builder(model, layout, walks07):
    return T.TakeBuilder(model, layout, walks07, "07")


def build(builder, action, seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        try:
            return builder.build(action, rng)
        except T.TakeRejected:
            continue
    raise AssertionError(f"no valid {action} take in 20 draws")


def test_replaying_features_reproduces_the_clip(retargeted, layout):
    motion = retargeted["07_03"].motion
    f = WalkFeatures.from_motion(motion, layout)
    q0 = motion.qpos[0]
    traj = integrate(f, layout.root_pos(q0)[:2], float(heading(layout.root_quat(q0))),
                     np.ones(motion.num_frames))
    np.testing.assert_allclose(traj.position, layout.root_pos(motion.qpos), atol=1e-9)
    np.testing.assert_allclose(traj.angles, layout.joint_angles(motion.qpos), atol=1e-12)
    dots = np.abs(np.sum(traj.quat * layout.root_quat(motion.qpos), axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-9)


def test_added_yaw_rate_turns_the_walk_by_that_much(walks07):
    f = walks07[0]
    n = 60
    straight = integrate(f, [0, 0], 0.0, np.ones(n))
    turned = integrate(f, [0, 0], 0.0, np.ones(n), np.full(n, 0.5))
    assert turned.yaw[-1] - straight.yaw[-1] == pytest.approx(0.5 * (n - 1) / 30.0)
    np.testing.assert_array_equal(turned.angles, straight.angles)  # the legs are untouched


def test_chained_clips_stay_continuous(walks07):
    f = chain(walks07, 500, np.random.default_rng(0))
    assert f.num_frames >= 500 and len(f.source) > 3
    jump = np.abs(np.diff(f.angles, axis=0)).max()
    own = max(np.abs(np.diff(w.angles, axis=0)).max() for w in walks07)
    assert jump <= own * 1.05  # transitions are no rougher than the captured motion


@pytest.mark.parametrize("action", T.ACTIONS)
def test_every_action_builds_a_valid_take(builder, model, layout, action):
    take = build(builder, action, [5, T.ACTIONS.index(action)])
    assert take.action == action and take.subject == "07"
    assert 170 <= take.num_frames <= 220  # about 6 s at 30 fps
    assert take.qpos.shape == (take.num_frames, layout.nq) and np.isfinite(take.qpos).all()
    start = layout.root_pos(take.qpos[0])[:2]
    assert np.linalg.norm(start) <= T.START_RADIUS_M + 1e-9
    # every frame is free of body-object interpenetration beyond 1 cm
    if take.objects:
        scene, objects = build_scene(take.objects)
        data = mujoco.MjData(scene)
        for t in range(0, take.num_frames, 5):
            data.qpos[:layout.nq] = take.qpos[t]
            for name, adr in objects.free_qpos.items():
                data.qpos[adr:adr + 7] = take.object_poses[name][t]
            mujoco.mj_forward(scene, data)
            assert deepest_penetration(scene, data, objects)[0] <= T.MAX_PENETRATION_M
    if action in ("sit", "push"):
        assert take.synthetic.any() and not take.synthetic[:30].any()
        assert take.synthetic_ranges()[-1][1] == take.num_frames - 1
    else:
        assert not take.synthetic.any()


def test_sitting_rests_the_pelvis_on_the_seat(builder, model, layout):
    take = build(builder, "sit", [6, 1])
    chair = take.objects[0]
    first, last = take.info["sit_frames"]
    seated = take.qpos[(first + last) // 2]
    poses = forward_kinematics(model, seated)
    pelvis = poses.body_pos[0, model.body("pelvis").id]
    local = chair.quat_wxyz()
    from scipy.spatial.transform import Rotation
    R = Rotation.from_quat(local[[1, 2, 3, 0]])
    rel = R.inv().apply(pelvis - chair.position)
    assert abs(rel[0]) < chair.meta["seat_depth"] / 2 and abs(rel[1]) < chair.meta[
        "seat_width"] / 2
    assert chair.meta["seat_height"] < pelvis[2] < chair.meta["seat_height"] + 0.2
    sole = poses.site_pos[0, layout.foot_site_ids, 2].min()
    assert abs(sole) < 0.03  # the feet rest on the floor


def test_pushed_box_moves_along_the_push_with_the_hands(builder, model, layout):
    take = build(builder, "push", [7, 2])
    box = take.object_poses["box"]
    c = take.info["contact_frame"]
    direction = np.array(take.info["push_direction"])
    moved = (box[-1, :2] - box[c, :2]) @ direction
    assert moved > 0.1  # the seed's success criterion for push
    poses = forward_kinematics(model, take.qpos[c:])
    hands = poses.body_pos[:, [model.body("l_hand").id, model.body("r_hand").id]].mean(axis=1)
    gap = (box[c:, :2] - hands[:, :2]) @ direction
    assert np.ptp(gap) < 0.05  # the hands stay on the box while it moves


def test_avoid_path_misses_every_obstacle(builder, layout):
    take = build(builder, "avoid", [8, 3])
    assert T.AVOID_OBSTACLES[0] <= len(take.objects) <= T.AVOID_OBSTACLES[1]
    path = layout.root_pos(take.qpos)[:, :2]
    for o in take.objects:
        edge = np.linalg.norm(path - o.position[:2], axis=1).min() - o.meta["side"] / np.sqrt(2)
        assert edge >= T.AVOID_CLEARANCE_M - 1e-9


def test_interpenetration_is_rejected(builder, model, layout, walks07):
    take = build(builder, "walk", [9, 0])
    chair = make_chair(np.random.default_rng(0))
    chair.position = np.r_[layout.root_pos(take.qpos[50])[:2], 0.0]  # right where they walk
    take.objects = [chair]
    take.object_poses = {"chair": np.tile(np.r_[chair.position, chair.quat_wxyz()],
                                          (take.num_frames, 1))}
    with pytest.raises(T.TakeRejected, match="interpenetrate"):
        builder._check(take)


def test_marker_frames_are_rotations():
    for normal in ((1, 0, 0), (0, 0, 1), (0, 1, 0)):
        R = marker_frame(normal)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], normal)


def test_object_sizes_are_random_within_their_ranges():
    sizes = [make_obstacle(np.random.default_rng(s), 0).meta["side"] for s in range(50)]
    assert 0.25 <= min(sizes) < max(sizes) <= 0.45
    seats = [make_chair(np.random.default_rng(s)).meta["seat_height"] for s in range(50)]
    assert 0.42 <= min(seats) and max(seats) <= 0.50 and np.std(seats) > 0.01


def _camera_path(n: int):
    t = np.arange(n) / 30.0
    pos = np.c_[t * 1.0, np.zeros(n), np.full(n, 1.6)]  # 1 m/s along world x
    # optical frame looking along world x: z_cam = x_world, x_cam = -y_world, y_cam = -z_world
    R = np.tile(np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]), (n, 1, 1))
    return pos, R


def test_vio_without_noise_is_the_truth_with_velocity_in_the_camera_frame():
    pos, R = _camera_path(30)
    vio = simulate_vio(pos, R, 30.0, VioNoise(enabled=False), np.random.default_rng(0))
    np.testing.assert_allclose(vio.position, pos)
    np.testing.assert_allclose(vio.linear_velocity, [[0.0, 0.0, 1.0]] * 30, atol=1e-9)
    np.testing.assert_allclose(vio.angular_velocity, 0.0, atol=1e-12)


def test_vio_drift_grows_like_a_random_walk_and_spares_roll_and_pitch():
    n = 1800  # one minute
    pos, R = _camera_path(n)
    noise = VioNoise()
    ends, gravity = [], []
    for seed in range(60):
        vio = simulate_vio(pos, R, 30.0, noise, np.random.default_rng(seed))
        ends.append(vio.position[-1] - pos[-1])
        from scipy.spatial.transform import Rotation
        up_cam = Rotation.from_quat(vio.quat_wxyz[-1][[1, 2, 3, 0]]).inv().apply([0, 0, 1])
        gravity.append(np.degrees(np.arccos(np.clip(-up_cam[1], -1, 1))))
    spread = np.std(np.array(ends), axis=0)
    expected = noise.drift_pos_m_per_sqrt_s * np.sqrt(60.0)  # 3.1 cm after a minute
    np.testing.assert_allclose(spread, expected, rtol=0.35)
    assert np.mean(gravity) < 5 * noise.jitter_rot_deg  # tilt error stays at jitter level
