"""Walk steering, take synthesis, objects and the VIO model (no recordings here)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from ego_pose_ros.dataset import paths as P
from ego_pose_ros.dataset import stepping as S
from ego_pose_ros.dataset import takes as T
from ego_pose_ros.dataset.turns import load_turns, smoothed_heading
from ego_pose_ros.dataset.vio import VioNoise, simulate_vio
from ego_pose_ros.dataset.walks import WalkFeatures, chain, integrate, mirror, splice
from ego_pose_ros.geometry import heading
from ego_pose_ros.humanoid.kinematics import forward_kinematics
from ego_pose_ros.scene.assemble import build_scene, deepest_penetration, marker_frame
from ego_pose_ros.scene.objects import make_chair, make_obstacle

TAKE_LENGTHS = {"walk": (180, 180), "avoid": (180, 180), "push": (180, 180),
                "sit": (190, 300)}  # a sit take turns round and sits: 6.5-10 s


@pytest.fixture(scope="module")
def walks07(retargeted, layout, model):
    return [WalkFeatures.from_motion(r.motion, layout, model)
            for name, r in sorted(retargeted.items())
            if name.startswith("07_") and name != "07_12"]


@pytest.fixture(scope="module")
def turns(model, layout):
    return load_turns(None, model, layout)


@pytest.fixture(scope="module")
def builder(model, layout, walks07, turns):
    return T.TakeBuilder(model, layout, walks07, "07", turns)


def build(builder, action, seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        try:
            return builder.build(action, rng)
        except T.TakeRejected:
            continue
    raise AssertionError(f"no valid {action} take in 20 draws")


def planted_slip_mm(model, layout, qpos, planted):
    """Mean horizontal motion (mm/frame) of each foot's sole centre over the frame pairs
    where ``planted`` (T, 2; walks.FEET order) says it is planted in both."""
    sites = forward_kinematics(model, qpos).site_pos[:, layout.foot_site_ids]
    soles = sites.reshape(len(qpos), 2, -1, 3).mean(axis=2)
    both = planted[1:] & planted[:-1]
    slide = np.linalg.norm(np.diff(soles[..., :2], axis=0), axis=-1)
    return float(slide[both].mean() * 1000)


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
    lo, hi = TAKE_LENGTHS[action]
    assert lo <= take.num_frames <= hi
    assert all(c.startswith("07_") for c in take.source_clips)  # the walker's own clips
    assert take.qpos.shape == (take.num_frames, layout.nq) and np.isfinite(take.qpos).all()
    start = layout.root_pos(take.qpos[0])[:2]
    assert np.linalg.norm(start) <= P.START_RADIUS_M + 1e-9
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


def test_pivoting_keeps_the_planted_foot_where_the_walk_puts_it(walks07, model, layout):
    """The same added yaw rate turned about the root drags the planted sole round the pelvis;
    turned about the planted sole it leaves it where the captured walk puts it."""
    f = chain(walks07, 320, np.random.default_rng(0))
    n = 300
    rate = np.full(n, 0.8)
    planted = f.planted[:n]
    straight = planted_slip_mm(model, layout, integrate(f, [0, 0], 0.0, np.ones(n)).qpos(layout),
                               planted)
    about_root = integrate(f, [0, 0], 0.0, np.ones(n), rate)
    pivoted = integrate(f, [0, 0], 0.0, np.ones(n), rate, pivot=True)
    root_slip = planted_slip_mm(model, layout, about_root.qpos(layout), planted)
    pivot_slip = planted_slip_mm(model, layout, pivoted.qpos(layout), planted)
    assert root_slip > straight + 1.0
    assert pivot_slip == pytest.approx(straight, abs=0.2)
    # the same turn in all, none of it in double support
    assert pivoted.yaw[-1] == pytest.approx(about_root.yaw[-1], abs=np.radians(3.0))
    assert np.all(pivoted.added_yaw[:-1][planted[1:].all(axis=1)] == 0.0)


def test_added_yaw_is_capped(walks07):
    f = walks07[0]
    n = 60
    capped = integrate(f, [0, 0], 0.0, np.ones(n), np.full(n, 3.0), pivot=True,
                       max_rate=T.SYNTH_MAX_RATE)
    assert np.abs(capped.added_yaw).max() * 30.0 == pytest.approx(T.SYNTH_MAX_RATE)


def test_mirroring_turns_left_into_right(turns, layout, model):
    turn = next(t for t in turns if t.name == "16_17")
    twin = mirror(turn.features, layout)
    np.testing.assert_allclose(smoothed_heading(twin), -smoothed_heading(turn.features))
    back = mirror(twin, layout)
    np.testing.assert_allclose(back.angles, turn.features.angles, atol=1e-12)
    # the mirrored clip's left foot does what the right one did, on the other side
    np.testing.assert_allclose(twin.feet[:, 1] * [1, -1], turn.features.feet[:, 0])
    np.testing.assert_array_equal(twin.planted[:, 1], turn.features.planted[:, 0])


def test_splicing_a_walk_into_a_real_turn_keeps_the_turn(walks07, turns):
    turn = next(t for t in turns if t.name == "16_20")
    out, i, j = splice(walks07[0], (40, 70), turn.features, (turn.start - 40, turn.start - 10))
    first, last = i + turn.start - j, i + turn.end - j
    assert 40 <= i < 70 and j < turn.start - 9
    np.testing.assert_array_equal(out.turn[first:last + 1], turn.features.turn[turn.start:
                                                                               turn.end + 1])
    np.testing.assert_array_equal(out.angles[first:], turn.features.angles[turn.start:])


@pytest.mark.parametrize("action", ["walk", "avoid"])
def test_real_turns_are_left_as_captured_and_synthesised_ones_capped(builder, layout, turns,
                                                                    action):
    take = build(builder, action, [11, 0])
    assert take.info["real_turns"]
    cap = T.SYNTH_MAX_RATE / T.FPS
    assert np.abs(take.added_yaw).max() <= cap + 1e-12
    yaw = np.unwrap(heading(layout.root_quat(take.qpos)))
    for turn in take.info["real_turns"]:
        first, last = turn["frames"]
        assert not take.steered[max(0, first - 1):last + 1].any()
        if last == take.num_frames - 1:
            continue  # a turn the take ends in
        clip = next(t for t in turns if t.name == turn["clip"])
        captured = np.sum(clip.features.turn[clip.start:clip.end])
        assert yaw[last] - yaw[first] == pytest.approx(captured, abs=1e-6)


def test_takes_are_deterministic_in_their_seed(builder, model, layout, walks07, turns):
    """Take i comes from its own random stream: the same stream gives the same take whatever
    was built before, in this builder or a fresh one."""
    for action in ("avoid", "sit"):  # real turns, the stepping turn and IK
        first = build(builder, action, [21, 4])
        build(builder, "walk", [99, 1])  # something else in between
        again = build(T.TakeBuilder(model, layout, walks07, "07", turns), action, [21, 4])
        np.testing.assert_array_equal(first.qpos, again.qpos)
        np.testing.assert_array_equal(first.added_yaw, again.added_yaw)
        assert first.info == again.info


def test_sit_turns_round_for_real_then_steps_round_on_planted_feet(builder, model, layout):
    take = build(builder, "sit", [6, 2])
    (turn,) = take.info["real_turns"]
    assert turn["clip"].startswith("47_01")
    assert T.SIT_REAL_TURN_DEG[0] <= abs(turn["turned_deg"]) <= T.SIT_REAL_TURN_DEG[1] + 10
    start = take.synthetic_ranges()[0][0]
    steps = int(np.ceil(abs(take.info["stepping_turn_deg"]) / S.STEP_TURN_MAX_DEG))
    assert abs(take.info["stepping_turn_deg"]) / max(2, steps) <= S.STEP_TURN_MAX_DEG
    # in each step one ankle stays put (to the IK's tolerance) while the other steps
    poses = forward_kinematics(model, take.qpos[start - 1:start + max(2, steps) * S.STEP_FRAMES])
    ankles = poses.body_pos[:, [model.body("l_foot").id, model.body("r_foot").id]]
    for k in range(max(2, steps)):
        a = ankles[k * S.STEP_FRAMES:(k + 1) * S.STEP_FRAMES + 1]
        moved = np.linalg.norm(a - a[0], axis=2).max(axis=0)
        assert moved.min() < 0.01 and moved.max() > 0.05


def test_sit_takes_turn_round_without_turn_data(model, layout, walks07):
    take = build(T.TakeBuilder(model, layout, walks07, "07"), "sit", [6, 3])
    assert take.info["real_turns"] == [] and abs(take.info["stepping_turn_deg"]) > 170
    assert TAKE_LENGTHS["sit"][0] <= take.num_frames <= TAKE_LENGTHS["sit"][1]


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
