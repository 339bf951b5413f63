"""BVH reading: the real files, and small broken copies that must fail with file and line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ego_pose_ros.bvh import BvhError, read_bvh
from ego_pose_ros.humanoid.model import cmu_dir

REAL = cmu_dir() / "02_01.bvh"


def test_reads_a_real_cmu_file():
    clip = read_bvh(REAL)
    assert len(clip.skeleton.joints) == 43
    assert clip.skeleton.num_channels == 132
    assert clip.num_frames == 344
    assert clip.fps == pytest.approx(120.0, rel=1e-4)
    root = clip.skeleton.joints[0]
    assert root.channels[3:] == ("Zrotation", "Yrotation", "Xrotation")
    assert clip.skeleton.joints[clip.skeleton.index("rShldr")].rotation_order == "ZXY"


def test_bvh_rotations_compose_in_channel_order():
    clip = read_bvh(REAL)
    i = clip.skeleton.index("rShldr")
    j = clip.skeleton.joints[i]
    z, x, y = clip.frames[100, j.channel_start:j.channel_start + 3]
    expected = (Rotation.from_euler("z", z, degrees=True)
                * Rotation.from_euler("x", x, degrees=True)
                * Rotation.from_euler("y", y, degrees=True)).as_matrix()
    np.testing.assert_allclose(clip.local_rotations(i)[100].as_matrix(), expected, atol=1e-12)


def test_bvh_forward_kinematics_matches_bone_lengths():
    clip = read_bvh(REAL)
    _, pos = clip.global_transforms()
    sk = clip.skeleton
    upper = np.linalg.norm(pos[:, sk.index("rForeArm")] - pos[:, sk.index("rShldr")], axis=1)
    # the README's measured segment length: upper arm 0.282 m
    np.testing.assert_allclose(upper / 100.0, 0.282, atol=0.001)


def _broken(tmp_path, name: str, edit) -> Path:
    lines = REAL.read_text().splitlines()
    path = tmp_path / name
    path.write_text("\n".join(edit(lines)) + "\n")
    return path


def _motion_start(lines):
    return lines.index("MOTION")


def test_truncated_file_names_file_line_and_frame_count(tmp_path):
    path = _broken(tmp_path, "truncated.bvh", lambda ls: ls[:_motion_start(ls) + 3 + 100])
    with pytest.raises(BvhError) as err:
        read_bvh(path)
    msg = str(err.value)
    assert str(path) in msg and "after 100 of the 344 frames" in msg
    assert err.value.line == _motion_start(path.read_text().splitlines()) + 3 + 100 + 1


def test_wrong_channel_count(tmp_path):
    def drop_value(ls):
        k = _motion_start(ls) + 3 + 10
        ls[k] = " ".join(ls[k].split()[:-1])
        return ls

    path = _broken(tmp_path, "channels.bvh", drop_value)
    with pytest.raises(BvhError, match=r"expected 132 numbers for frame 10's channels, found 131"):
        read_bvh(path)


def test_non_numeric_value(tmp_path):
    def corrupt(ls):
        k = _motion_start(ls) + 3 + 5
        vals = ls[k].split()
        vals[7] = "abc"
        ls[k] = " ".join(vals)
        return ls

    path = _broken(tmp_path, "nonnumeric.bvh", corrupt)
    with pytest.raises(BvhError) as err:
        read_bvh(path)
    assert "expected numbers for frame 5's channels" in str(err.value)
    assert err.value.line == _motion_start(path.read_text().splitlines()) + 3 + 5 + 1
    assert f"{path}:{err.value.line}" in str(err.value)


def test_missing_motion_section(tmp_path):
    path = _broken(tmp_path, "nomotion.bvh", lambda ls: ls[:_motion_start(ls)])
    with pytest.raises(BvhError, match="expected MOTION"):
        read_bvh(path)


def test_declared_channel_count_disagrees_with_list(tmp_path):
    def bad(ls):
        k = next(i for i, line in enumerate(ls) if "CHANNELS 3" in line)
        ls[k] = ls[k].replace("CHANNELS 3", "CHANNELS 4")
        return ls

    path = _broken(tmp_path, "declared.bvh", bad)
    with pytest.raises(BvhError, match="declares 4 channels but lists 3"):
        read_bvh(path)


def test_non_finite_value(tmp_path):
    def nan(ls):
        k = _motion_start(ls) + 3
        vals = ls[k].split()
        vals[0] = "nan"
        ls[k] = " ".join(vals)
        return ls

    with pytest.raises(BvhError, match="non-finite"):
        read_bvh(_broken(tmp_path, "nan.bvh", nan))


def test_missing_file(tmp_path):
    with pytest.raises(BvhError, match="cannot read the file"):
        read_bvh(tmp_path / "absent.bvh")
