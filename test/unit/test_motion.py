"""Retargeting real CMU walks: defects found and handled, resampling, floor, FK accuracy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ego_pose_ros.bvh import read_bvh
from ego_pose_ros.humanoid.kinematics import forward_kinematics
from ego_pose_ros.humanoid.mjcf import build_mjcf
from ego_pose_ros.humanoid.model import cmu_dir, reference_skeleton
from ego_pose_ros.motion.motion import Motion
from ego_pose_ros.motion.retarget import RetargetConfig, load_motion, retarget_clip

from conftest import CLIPS

FK_LIMIT_CM = 2.0


def kinds(result):
    return [d.kind for d in result.motion.defects]


@pytest.mark.parametrize("clip", [p.stem for p in CLIPS])
def test_fk_reproduces_the_bvh_joints_on_every_clip(retargeted, clip):
    result = retargeted[clip]
    assert result.fk_error_cm < FK_LIMIT_CM
    assert set(result.fk_error_per_joint_cm) >= {"pelvis", "head", "l_foot", "r_hand"}
    m = result.motion
    assert m.fps == 30.0 and m.num_frames > 30
    assert np.all(np.isfinite(m.qpos)) and np.all(np.isfinite(m.qvel))
    assert "rest_frame" in kinds(result)  # every CMU file starts with the added T-pose
    assert m.source_frames[0] >= 1  # ... and it is not in the motion


def test_fk_error_is_measured_not_assumed(tmp_path, retargeted):
    """A humanoid whose shins are 5 cm too long must miss the BVH feet by about 5 cm."""
    import mujoco

    xml = build_mjcf(reference_skeleton())
    model = mujoco.MjModel.from_xml_string(xml)
    for side in "lr":
        foot = model.body(f"{side}_foot").id
        model.body_pos[foot] *= (0.454 + 0.05) / 0.454
    result = load_motion(cmu_dir() / "07_01.bvh", model)
    assert result.fk_error_per_joint_cm["l_foot"] == pytest.approx(5.0, abs=0.3)
    assert result.fk_error_cm > retargeted["07_01"].fk_error_cm + 0.5


def test_07_12_root_jump_is_found_and_cut(retargeted):
    result = retargeted["07_12"]
    jumps = [d for d in result.motion.defects if d.kind == "root_jump"]
    assert jumps and jumps[0].frames == (1, 2)
    assert "2.64 m" in jumps[0].detail and "kept frames" in jumps[0].action
    # the kept part starts after the jump and moves no more than a person can per frame
    assert result.source_frames_kept[0] >= 2
    step = np.linalg.norm(np.diff(result.motion.qpos[:, :3], axis=0), axis=1)
    assert step.max() * 30 < 10.0
    assert "root_backtracking" in kinds(result)


def test_uneven_terrain_trials_are_reported(retargeted):
    for clip in ("03_01", "03_02"):
        assert "uneven_floor" in kinds(retargeted[clip]), clip
    flat = [c for c in retargeted if not c.startswith("03_")]
    assert not [c for c in flat if "uneven_floor" in kinds(retargeted[c])]


def test_floor_tilt_is_levelled(retargeted, layout, model):
    result = retargeted["07_01"]
    assert "tilted_floor" in kinds(result)
    qpos = result.motion.qpos
    sole = forward_kinematics(model, qpos).site_pos[:, layout.foot_site_ids, 2].min(axis=1)
    along = qpos[:, 0] - qpos[0, 0]
    slope = np.polyfit(along, sole, 1)[0]
    assert abs(slope) < 0.005  # was 1.7 cm per metre before levelling


def test_lowest_foot_touches_the_floor(retargeted, layout, model):
    for clip, result in retargeted.items():
        poses = forward_kinematics(model, result.motion.qpos)
        sole = poses.site_pos[:, layout.foot_site_ids, 2].min(axis=1)
        assert np.percentile(sole, 2.0) == pytest.approx(0.0, abs=1e-6), clip
        if "uneven_floor" not in kinds(result):
            assert np.median(sole) < 0.05, clip  # on a flat floor a foot is down most of the time


def test_resampling_interpolates_rotations_on_the_sphere():
    clip = read_bvh(cmu_dir() / "05_01.bvh")
    at30 = retarget_clip(clip, config=RetargetConfig(fps=30.0)).motion
    at24 = retarget_clip(clip, config=RetargetConfig(fps=24.0)).motion
    assert at24.num_frames == pytest.approx(at30.num_frames * 24 / 30, abs=1)
    # 120 -> 30 lands on every 4th source frame (the files' frame time is 0.00833333 s)
    np.testing.assert_allclose(np.diff(at30.source_frames), 4.0, rtol=1e-5)
    # 120 -> 24 lands between source frames; root orientation stays unit and smooth
    q = at24.qpos[:, 3:7]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    turn = (Rotation.from_quat(q[:-1, [1, 2, 3, 0]]).inv()
            * Rotation.from_quat(q[1:, [1, 2, 3, 0]])).magnitude()
    assert np.degrees(turn).max() < 10.0
    # the same instant resampled at both rates gives the same pose (t = 1/6 s: frame 5 vs 4)
    np.testing.assert_allclose(at30.qpos[5, 7:], at24.qpos[4, 7:], atol=0.05)


def test_malformed_yaml_config_is_refused(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("fps: fast\n")
    with pytest.raises(ValueError, match="fps must be a float, found 'fast'"):
        RetargetConfig.from_yaml(path)
    path.write_text("fsp: 30.0\n")
    with pytest.raises(ValueError, match=r"unknown parameters \['fsp'\]"):
        RetargetConfig.from_yaml(path)
    shipped = RetargetConfig.from_yaml(
        __import__("pathlib").Path(__file__).parents[2] / "config" / "retarget.yaml")
    assert shipped == RetargetConfig()


def test_motion_saves_and_loads(tmp_path, retargeted):
    m = retargeted["02_01"].motion
    m.save(tmp_path / "m.npz")
    back = Motion.load(tmp_path / "m.npz")
    np.testing.assert_array_equal(back.qpos, m.qpos)
    np.testing.assert_array_equal(back.qvel, m.qvel)
    assert back.defects == m.defects and back.subject == "02" and back.fps == 30.0
    assert not list(tmp_path.glob("*.tmp*"))
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a saved Motion"):
        Motion.load(tmp_path / "other.npz")


def test_gimbal_flips_in_the_file_do_not_reach_the_motion(retargeted, layout):
    result = retargeted["03_01"]
    flips = [d for d in result.motion.defects if d.kind == "euler_flip"]
    assert flips and "rShin" in flips[0].detail
    knee = layout.joint_angles(result.motion.qpos)[:, list(layout.joint_names).index("r_shin_y")]
    assert np.degrees(np.abs(np.diff(knee))).max() < 20.0  # the file's Z channel jumps 89 deg
    assert np.degrees(knee.max()) > 80.0  # the deep knee bends of the terrain walk survive


def test_a_teleport_in_the_middle_splits_the_clip(tmp_path):
    src = (cmu_dir() / "05_01.bvh").read_text().splitlines()
    start = src.index("MOTION") + 3
    k = start + 400
    for i in range(k, len(src)):  # from frame 400 on, the root is 3 m to the side
        vals = src[i].split()
        vals[0] = str(float(vals[0]) + 300.0)
        src[i] = " ".join(vals)
    path = tmp_path / "teleport.bvh"
    path.write_text("\n".join(src) + "\n")
    result = load_motion(path)
    jump = [d for d in result.motion.defects if d.kind == "root_jump"]
    assert len(jump) == 1 and jump[0].frames == (399, 400)
    assert result.source_frames_kept == (4, 399)  # the longer part, before the jump


def _root_rotated(model, rotation: Rotation) -> np.ndarray:
    """The model's zero pose with its root turned by ``rotation``."""
    q = model.qpos0.copy()
    x, y, z, w = rotation.as_quat()
    q[3:7] = [w, x, y, z]
    return q[None]


def test_posture_reads_the_pelvis_pitch_and_the_head_turn(model):
    from ego_pose_ros.motion.posture import posture

    upright = posture(model, _root_rotated(model, Rotation.identity()))
    assert upright["pelvis_pitch_deg"] == pytest.approx(0.0, abs=1e-6)
    # a root pitched 10 deg nose-down (about +y) leans forward by 10 deg, at any heading
    for heading in (0.0, 70.0, -150.0):
        r = Rotation.from_euler("ZY", [heading, 10.0], degrees=True)  # intrinsic
        p = posture(model, _root_rotated(model, r))
        assert p["pelvis_pitch_deg"] == pytest.approx(10.0, abs=1e-6)
        assert p["head_pelvis_yaw_deg"] == pytest.approx(upright["head_pelvis_yaw_deg"],
                                                         abs=1e-6)
    # the head turned left by its neck hinges: positive yaw
    q = _root_rotated(model, Rotation.identity())
    neck = [j for j in range(model.njnt) if model.jnt_bodyid[j] == model.body("neck").id
            and model.jnt_axis[j][2] > 0.9]
    assert neck, "expected a neck hinge about the vertical axis"
    q[0, model.jnt_qposadr[neck[0]]] = np.radians(20.0)
    turned = posture(model, q)
    assert turned["head_pelvis_yaw_deg"] == pytest.approx(upright["head_pelvis_yaw_deg"] + 20.0,
                                                          abs=0.5)
    with pytest.raises(ValueError, match="at least one frame"):
        posture(model, np.zeros((0, model.nq)))


def test_subjects_differ_in_their_pelvis_convention(retargeted):
    """Measured on the shipped CMU walks: subject 07 is captured pelvis-forward, 02 and 06
    pelvis-back; the reports carry it and the per-subject means group by subject."""
    from ego_pose_ros.motion.posture import by_subject

    reports = [r.report() for r in retargeted.values()]
    assert all(set(r["posture"]) == {"pelvis_pitch_deg", "head_pelvis_yaw_deg"}
               for r in reports)
    subjects = by_subject(reports)
    assert subjects["07"]["clips"] == sum(r["subject"] == "07" for r in reports) > 1
    assert subjects["07"]["pelvis_pitch_deg"] > 5.0
    assert subjects["02"]["pelvis_pitch_deg"] < 0.0 and subjects["06"]["pelvis_pitch_deg"] < 0.0
    clip = [r for r in reports if r["file"] == "07_01.bvh"][0]
    assert subjects["07"]["pelvis_pitch_deg"] != clip["posture"]["pelvis_pitch_deg"]
