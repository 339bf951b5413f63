"""Interaction success: seated on the chair, the box pushed, the obstacles untouched."""

from __future__ import annotations

import dataclasses

import numpy as np

from ego_pose_ros.evaluation import interaction as I
from ego_pose_ros.scene.objects import make_box, make_chair, make_obstacle


def test_sit_needs_the_pelvis_over_the_seat_where_the_truth_sits():
    chair = make_chair(np.random.default_rng(0))
    seat = chair.meta["seat_height"]
    T = 40
    standing = np.tile([1.5, 0.0, 0.95], (T, 1))
    seated = standing.copy()
    seated[20:] = [0.0, 0.0, seat + 0.12]  # sits down halfway through
    assert I.sit_success(chair, seated, seated) is True
    assert I.sit_success(chair, standing, seated) is False
    hovering = seated.copy()
    hovering[20:, 2] = seat + I.SEAT_CLEARANCE_M + 0.1
    assert I.sit_success(chair, hovering, seated) is False
    assert I.sit_success(chair, standing, standing) is None  # the truth never sits


def test_push_counts_motion_along_the_true_direction():
    T = 30
    truth = np.zeros((T, 3))
    truth[:, 0] = np.linspace(0, 0.5, T)
    along, back = truth * 0.5, -truth
    assert I.push_success(along, truth) is True  # 0.25 m along
    assert I.push_success(back, truth) is False
    assert I.push_success(None, truth) is False  # no physics, no push
    assert I.push_success(truth, np.zeros((T, 3))) is None  # nothing was pushed


def test_push_counts_from_the_frame_the_box_entered_the_simulation():
    """A box the markers first show at frame 10 has NaN before it (dynamics/loop.py,
    run_take): its push is measured from frame 10, not judged a failure by NaN."""
    T = 30
    truth = np.zeros((T, 3))
    truth[:, 0] = np.linspace(0, 0.5, T)
    late = truth.copy()
    late[:10] = np.nan
    assert I.push_success(late, truth) is True  # 0.33 m along after frame 10
    still = np.tile(truth[10], (T, 1))
    still[:10] = np.nan
    assert I.push_success(still, truth) is False
    once = np.full((T, 3), np.nan)
    once[-1] = truth[-1]
    assert I.push_success(once, truth) is False  # in the simulation for one frame only


def test_a_box_the_markers_never_showed_was_not_pushed():
    """The method simulates only the objects the marker estimator saw: a push take whose box
    it never saw scores a failure (it crashed the benchmark on a held-out subject's take)."""
    box = make_box(np.random.default_rng(0))
    T = 30
    truth = np.zeros((T, 3))
    truth[:, 0] = np.linspace(0, 0.5, T)
    qpos = np.zeros((T, 7))
    args = ("push", [box], qpos, qpos)
    assert I.interaction_success(*args, {}, {box.name: truth}) is False
    assert I.interaction_success(*args, {box.name: truth}, {box.name: truth}) is True
    assert I.interaction_success(*args, None, {box.name: truth}) is False  # no physics


def test_avoid_fails_on_a_pose_inside_an_obstacle(model, layout):
    q = model.qpos0[:layout.nq].copy()
    q[:2] = 0.0
    obstacle = make_obstacle(np.random.default_rng(1), 0)
    far, near = (dataclasses.replace(obstacle, position=np.array(p))
                 for p in ([2.0, 2.0, 0.0], [0.0, 0.0, 0.0]))
    poses = np.tile(q, (3, 1))
    assert I.avoid_success([far], poses) is True
    assert I.avoid_success([near], poses) is False
    assert I.ObstacleContact([near], layout.nq).depth(q) > I.CONTACT_TOLERANCE_M
    assert I.avoid_success([], poses) is None
