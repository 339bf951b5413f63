"""Metrics against hand-computed values on tiny sequences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ego_pose_ros.evaluation import metrics as M

DT = 1.0 / 30.0


def transforms(rotvecs, translations):
    q = Rotation.from_rotvec(rotvecs).as_quat()  # x y z w
    return M.root_transforms(np.asarray(translations, float), q[:, [3, 0, 1, 2]])


def test_identical_sequences_score_zero():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(20, 54))
    T = transforms(rng.normal(size=(20, 3)), rng.normal(size=(20, 3)))
    J = rng.normal(size=(20, 15, 3))
    assert M.e_root(T, T) == pytest.approx(0.0, abs=1e-12)
    assert M.e_joint(p, p) == 0.0 and M.e_vel(p, p, DT) == 0.0
    assert M.e_mpjpe_mm(J, J) == 0.0


def test_known_root_rotation_and_translation():
    gt = transforms(np.zeros((4, 3)), np.zeros((4, 3)))
    turned = transforms(np.tile([0.0, 0.0, np.pi / 2], (4, 1)), np.zeros((4, 3)))
    # || I - Rz(90 deg) ||_F = 2 sqrt(1 - cos 90) = 2
    assert M.e_root(turned, gt) == pytest.approx(2.0)
    shifted = transforms(np.zeros((4, 3)), np.tile([0.3, 0.0, 0.4], (4, 1)))
    assert M.e_root(shifted, gt) == pytest.approx(0.5)  # the translation's length


def test_root_errors_split_e_root_into_centimetres_and_degrees():
    gt = transforms(np.zeros((2, 3)), [[5.0, 0.0, 0.9], [5.0, 0.0, 0.9]])
    moved = transforms(np.zeros((2, 3)), [[5.0, 0.03, 0.9], [5.0, 0.03, 0.9]])
    assert M.root_errors(moved, gt) == pytest.approx(
        {"root_cm": 3.0, "tilt_deg": 0.0, "yaw_deg": 0.0})
    # one degree of yaw in place, 5 m from the origin: E_root about as large as 9 cm makes
    deg = np.radians(1.0)
    turned = transforms([[0.0, 0.0, deg], [0.0, 0.0, -deg]], [[5.0, 0.0, 0.9]] * 2)
    assert M.root_errors(turned, gt) == pytest.approx(
        {"root_cm": 0.0, "tilt_deg": 0.0, "yaw_deg": 1.0})
    # ||I - R||_F = 2 sqrt(2) sin(theta / 2); |(I - R) t| = 2 |t_xy| sin(theta / 2)
    assert M.e_root(turned, gt) == pytest.approx(np.sin(deg / 2) * np.sqrt(8 + 4 * 25), rel=1e-6)
    tilted = transforms([[np.radians(5.0), 0.0, 0.0]] * 2, [[5.0, 0.0, 0.9]] * 2)
    out = M.root_errors(tilted, gt)
    assert out["tilt_deg"] == pytest.approx(5.0) and out["yaw_deg"] == pytest.approx(0.0)
    # headings that wrap around +-180 degrees are 2 degrees apart, not 358
    a = transforms([[0.0, 0.0, np.radians(179.0)]], [[0.0, 0.0, 0.0]])
    b = transforms([[0.0, 0.0, np.radians(-179.0)]], [[0.0, 0.0, 0.0]])
    assert M.root_errors(a, b)["yaw_deg"] == pytest.approx(2.0)


def test_joint_angle_and_velocity_errors():
    gt = np.zeros((10, 8))
    est = gt.copy()
    est[:, :4] = 0.1  # four joints off by 0.1 rad: ||.|| = sqrt(4 * 0.01) = 0.2
    assert M.e_joint(est, gt) == pytest.approx(0.2)
    assert M.e_vel(est, gt, DT) == pytest.approx(0.0)
    moving = gt.copy()
    moving[:, 2] = np.arange(10) * DT * 1.5  # 1.5 rad/s on one joint
    assert M.e_vel(moving, gt, DT) == pytest.approx(1.5)


def test_constant_velocity_has_no_acceleration_and_parabola_has_known_one():
    t = np.arange(12) * DT
    p = np.zeros((12, 5))
    p[:, 0] = 3.0 * t
    assert M.a_accel(p, DT) == pytest.approx(0.0, abs=1e-9)
    p[:, 1] = 0.5 * 2.0 * t**2  # a = 2 rad/s^2 on one of 5 joints: mean over elements 0.4
    assert M.a_accel(p, DT) == pytest.approx(0.4)


def test_mpjpe_in_millimetres():
    J = np.zeros((5, 15, 3))
    assert M.e_mpjpe_mm(J + [0.0, 0.01, 0.0], J) == pytest.approx(10.0)


def test_foot_sliding_one_centimetre_per_frame_on_the_ground_skates_10mm():
    T = 6
    feet = np.zeros((T, 2, 3))
    feet[:, 0, 0] = 0.01 * np.arange(T)  # planted foot slides 1 cm / frame
    feet[:, 1, 2] = 0.2  # the other foot swings in the air, fast
    feet[:, 1, 0] = 0.3 * np.arange(T)
    assert M.foot_skate_mm(feet) == pytest.approx(10.0)
    feet[:, 0, 0] = 0.0  # planted and still
    assert M.foot_skate_mm(feet) == pytest.approx(0.0)


def test_penetration_depth():
    pts = np.zeros((4, 2, 3))
    pts[:2, 0, 2] = -0.005  # two of four frames 5 mm under
    assert M.penetration_mm(pts) == pytest.approx(2.5)
    assert M.penetration_mm(pts + [0, 0, 0.1]) == 0.0


def test_floating_height():
    pts = np.zeros((4, 2, 3))
    pts[:, 1, 2] = 0.3  # the other foot in the air
    pts[0, 0, 2] = 0.004  # 4 mm above the floor
    pts[1, 0, 2] = -0.003  # in it: 0
    pts[2, 0, 2] = 0.5  # both feet up (a flight or a seat): not counted
    assert M.float_mm(pts) == pytest.approx(4.0 / 3)
    assert M.float_mm(pts + [0, 0, 1.0]) == 0.0  # never near the floor


def test_shape_mismatch_is_a_clear_error():
    with pytest.raises(ValueError, match="differ in shape"):
        M.e_joint(np.zeros((3, 4)), np.zeros((4, 4)))
    with pytest.raises(ValueError, match="at least one frame"):
        M.e_mpjpe_mm(np.zeros((0, 15, 3)), np.zeros((0, 15, 3)))


def test_aggregate_means_per_action_and_overall():
    takes = [("sit", {"E_root": 1.0}), ("sit", {"E_root": 3.0}), ("push", {"E_root": 5.0})]
    out = M.aggregate(takes)
    assert out["sit"] == {"E_root": 2.0, "takes": 2}
    assert out["push"]["E_root"] == 5.0
    assert out["overall"]["E_root"] == pytest.approx(3.0) and out["overall"]["takes"] == 3
    with pytest.raises(ValueError, match="has keys"):
        M.aggregate([("sit", {"E_root": 1.0}), ("push", {"E_joint": 1.0})])


def test_evaluate_motion_on_the_humanoid(model, layout, retargeted):
    gt = retargeted["07_01"].motion.qpos
    same = M.evaluate_motion(model, layout, gt, gt, 30.0)
    assert same["E_root"] == pytest.approx(0.0, abs=1e-9)
    assert same["E_joint"] == 0.0 and same["E_mpjpe"] == 0.0 and same["E_vel"] == 0.0
    assert same["A_accel"] > 0.0  # a real walk accelerates its joints
    assert set(same) == set(M.METRIC_KEYS)
    lifted = gt.copy()
    lifted[:, layout.root_qpos + 2] += 0.02  # the whole body 2 cm higher
    out = M.evaluate_motion(model, layout, lifted, gt, 30.0)
    assert out["E_mpjpe"] == pytest.approx(20.0)
    assert out["E_root"] == pytest.approx(0.02)
    assert out["root_cm"] == pytest.approx(2.0) and out["tilt_deg"] == pytest.approx(0, abs=1e-5)
    assert out["E_joint"] == 0.0
    assert out["penetration_mm"] <= same["penetration_mm"]
    hover = gt.copy()
    hover[:, layout.root_qpos + 2] += 0.005  # 5 mm higher: the soles hover
    above = M.evaluate_motion(model, layout, hover, gt, 30.0)
    assert above["float_mm"] > same["float_mm"] + 2.0
