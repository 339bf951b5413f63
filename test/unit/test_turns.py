"""The real turning trials: the MotionBuilder-friendly skeleton mapped onto the humanoid, the
turns found in them, and the pace they set for synthesised turns."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ego_pose_ros.bvh import read_bvh
from ego_pose_ros.dataset.turns import (SYNTH_MAX_YAW_RATE_DEG_S, heading_change, load_turns,
                                        turns_dir)
from ego_pose_ros.dataset.walks import WalkFeatures
from ego_pose_ros.geometry import heading
from ego_pose_ros.humanoid.kinematics import forward_kinematics
from ego_pose_ros.humanoid.model import cmu_dir
from ego_pose_ros.motion.retarget import RetargetConfig, load_motion, retarget_clip
from ego_pose_ros.motion.skeletons import DAZ, MOTIONBUILDER, skeleton_map, source_bodies

TRIALS = ("16_11", "16_13", "16_17", "16_20", "47_01")
# data/cmu_turns/README.md's table (deg, + left). Its 82 for 16_20 is a reading from single
# frames (frame 1 to the last: 79.6 on the raw root); over a stride at each end, as here,
# the pelvis turns 93.5 and the direction of travel 88 (16_17, its mirror image, turns 92-94
# every way), hence the tolerance.
README_HEADING_DEG = {"16_17": 93.0, "16_20": -82.0, "16_11": 40.0, "16_13": -42.0,
                      "47_01": 405.0}
HEADING_TOLERANCE_DEG = 12.0
LEG_BODIES = ("l_thigh", "l_shin", "l_foot", "r_thigh", "r_shin", "r_foot")
# Each limb body's bone: the humanoid child body it points to, and the source joints.
LIMB_BONES = {"l_thigh": ("l_shin", "LeftUpLeg", "LeftLeg"),
              "l_shin": ("l_foot", "LeftLeg", "LeftFoot"),
              "r_thigh": ("r_shin", "RightUpLeg", "RightLeg"),
              "r_shin": ("r_foot", "RightLeg", "RightFoot"),
              "l_upper_arm": ("l_forearm", "LeftArm", "LeftForeArm"),
              "l_forearm": ("l_hand", "LeftForeArm", "LeftHand"),
              "r_upper_arm": ("r_forearm", "RightArm", "RightForeArm"),
              "r_forearm": ("r_hand", "RightForeArm", "RightHand")}


@pytest.fixture(scope="module")
def turning(model):
    """Every trial retargeted with the default config, by name."""
    return {name: load_motion(turns_dir() / f"{name}.bvh", model) for name in TRIALS}


@pytest.fixture(scope="module")
def turns(model, layout):
    return load_turns(None, model, layout)


def test_the_skeleton_is_told_apart_by_its_root():
    assert skeleton_map(read_bvh(turns_dir() / "16_17.bvh")) is MOTIONBUILDER
    assert skeleton_map(read_bvh(cmu_dir() / "07_01.bvh")) is DAZ


def test_the_daz_walks_take_the_same_path_as_before(model):
    """The Daz map changes nothing: no rest correction, no scale, and naming the map gives
    the result that choosing it by the root's name gives."""
    clip = read_bvh(cmu_dir() / "07_01.bvh")
    result = retarget_clip(clip, model)
    assert result.skeleton == DAZ.name and result.scale == 1.0 and not result.rest_correction_deg
    assert result.fk_error_cm < 1e-6  # the humanoid is this skeleton
    named = retarget_clip(clip, model, skeleton=DAZ).motion
    np.testing.assert_array_equal(named.qpos, result.motion.qpos)


@pytest.mark.parametrize("name", TRIALS)
def test_retargeted_legs_follow_the_captured_joints(turning, name):
    """Forward kinematics of the humanoid against the subject's joints, scaled by leg length:
    hips, knees and ankles within a few centimetres (the humanoid keeps its own thigh and
    shin lengths; its upper body is longer than the converted figure's, whose thorax bone
    the conversion drops, so only the legs are held to this)."""
    result = turning[name]
    assert result.skeleton == MOTIONBUILDER.name
    assert 0.9 < result.scale < 1.05  # the subjects' legs are 83-85 cm, the humanoid's 82
    for body in LEG_BODIES:
        assert result.fk_error_per_joint_cm[body] < 3.0, body
    kinds = [d.kind for d in result.motion.defects]
    assert "rest_frame" in kinds and result.motion.source_frames[0] >= 1
    assert "root_backtracking" not in kinds  # turning round is not walking backwards


def test_the_left_foot_is_the_subjects_left_foot(turning, model, layout):
    """The humanoid's left foot is on its left, and it is the subject's left foot: mapped to
    the right one instead it would sit 15-20 cm from where the humanoid's left hip puts it."""
    result = turning["16_17"]
    poses = forward_kinematics(model, result.motion.qpos)
    yaw = heading(layout.root_quat(result.motion.qpos))
    pelvis = poses.body_pos[:, model.body("pelvis").id]
    for side, sign in (("l", 1.0), ("r", -1.0)):
        rel = poses.body_pos[:, model.body(f"{side}_foot").id] - pelvis
        lateral = -np.sin(yaw) * rel[:, 0] + np.cos(yaw) * rel[:, 1]
        assert sign * lateral.mean() > 0.03
    assert result.fk_error_per_joint_cm["l_thigh"] < 1.5  # the hip joint itself


def test_limb_bones_point_where_the_captured_bones_point(model, layout):
    """At the source's own rate and without levelling, each limb bone of the humanoid (body
    origin to child body origin) points along the subject's bone within a degree, although
    the rest poses differ by up to 27 deg (splayed legs, straight forearms)."""
    clip = read_bvh(turns_dir() / "16_20.bvh")
    result = retarget_clip(clip, model, RetargetConfig(fps=120.0, level_floor=False))
    assert max(result.rest_correction_deg.values()) > 15.0
    poses = forward_kinematics(model, result.motion.qpos)
    _, pos = clip.global_transforms()
    index = {j.name: i for i, j in enumerate(clip.skeleton.joints)}
    frames = np.round(result.motion.source_frames).astype(int)  # within 0.002 of a frame
    for body, (child, joint, end) in LIMB_BONES.items():
        ours = (poses.body_pos[:, model.body(child).id] - poses.body_pos[:, model.body(body).id])
        theirs = np.einsum("ij,tj->ti", MOTIONBUILDER_AXES, pos[frames, index[end]]
                           - pos[frames, index[joint]])
        cos = np.sum(ours * theirs, axis=1) / (np.linalg.norm(ours, axis=1)
                                                * np.linalg.norm(theirs, axis=1))
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 1.0, body


MOTIONBUILDER_AXES = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # BVH -> world


def test_the_feet_stand_flat(turning, model, layout):
    """In stance the feet are level across (roll within a few degrees), as in the Daz walks:
    the converted figure's zero pose rolls its feet 20 deg with its splayed legs, which the
    T-pose reference removes."""
    poses = forward_kinematics(model, turning["16_17"].motion.qpos)
    for side in "lr":
        foot = model.body(f"{side}_foot").id
        R = Rotation.from_quat(poses.body_quat[:, foot][:, [1, 2, 3, 0]]).as_matrix()
        z = poses.body_pos[:, foot, 2]
        stance = z < np.percentile(z, 25)
        roll = np.degrees(np.arcsin(R[stance, 2, 1]))
        assert abs(roll.mean()) < 8.0, side


@pytest.mark.parametrize("name", TRIALS)
def test_heading_change_matches_the_readme(turning, layout, model, name):
    features = WalkFeatures.from_motion(turning[name].motion, layout, model)
    change = np.degrees(heading_change(features))
    assert np.sign(change) == np.sign(README_HEADING_DEG[name])
    assert change == pytest.approx(README_HEADING_DEG[name], abs=HEADING_TOLERANCE_DEG)


def test_the_turns_are_found_and_mirrored(turns):
    real = [t for t in turns if not t.name.endswith("(mirrored)")]
    assert sorted(t.name for t in real) == ["16_11", "16_13", "16_17", "16_20", "47_01", "47_01"]
    assert [t.is_turn_around for t in real].count(True) == 2  # 47_01 turns round twice
    for t in real:
        twin = [m for m in turns if m.name == f"{t.name} (mirrored)" and m.start == t.start]
        assert len(twin) == 1
        assert twin[0].heading_change == pytest.approx(-t.heading_change, abs=1e-9)
        assert 1.0 < t.duration_s < 4.5 and t.steps >= 2


def test_synthesised_turns_are_slower_than_every_real_turn(turns):
    """The cap on synthesised yaw rates is the pace of the gentlest real turn, and no real
    turn is faster per step than a walker can turn (under 50 deg a step)."""
    stats = [t.stats() for t in turns if not t.name.endswith("(mirrored)")]
    assert min(s["mean_rate_deg_s"] for s in stats) > SYNTH_MAX_YAW_RATE_DEG_S
    assert min(s["mean_rate_deg_s"] for s in stats) < SYNTH_MAX_YAW_RATE_DEG_S + 5.0
    assert all(15.0 < s["deg_per_step"] < 50.0 for s in stats)


def test_a_file_without_its_tpose_is_refused(tmp_path, model):
    lines = (turns_dir() / "16_11.bvh").read_text().splitlines()
    start = lines.index("MOTION") + 3
    del lines[start]  # the T-pose frame
    lines[start - 2] = f"Frames: {len(lines) - start}"
    path = tmp_path / "16_11.bvh"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="T-pose"):
        load_motion(path, model)


def test_source_bodies_place_the_hips_on_the_captured_hips(model):
    """The root is placed so that the humanoid's hip joints' midpoint lies on the subject's
    (scaled): the pelvis origin sits a few centimetres above it, as the humanoid's does."""
    clip = read_bvh(turns_dir() / "16_17.bvh")
    src = source_bodies(clip, MOTIONBUILDER, model)
    _, pos = clip.global_transforms()
    index = {j.name: i for i, j in enumerate(clip.skeleton.joints)}
    hips = (pos[:, index["LeftUpLeg"]] + pos[:, index["RightUpLeg"]]) / 2
    hips = np.einsum("ij,tj->ti", MOTIONBUILDER_AXES, hips) * MOTIONBUILDER.units_to_m * src.scale
    up = np.linalg.norm(src.root_pos - hips, axis=1)
    assert 0.01 < up.mean() < 0.05 and np.ptp(up) < 1e-9
