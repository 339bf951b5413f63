"""`ego_pose` as a user runs it: installed executables, as subprocesses."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ego_pose_ros.humanoid.model import cmu_dir

BIN = Path(sys.executable).parent
EGO_POSE = BIN / "ego_pose"
ROS2_RUN_EXE = Path(sys.prefix) / "lib" / "ego_pose_ros" / "ego_pose"


def run(*args, exe=EGO_POSE, timeout=120):
    env = dict(os.environ, MUJOCO_GL="egl", PATH=f"{BIN}:{os.environ.get('PATH', '')}")
    return subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_help_lists_every_verb_with_one_line():
    out = run("--help")
    assert out.returncode == 0, out.stderr
    assert "inspect-motion" in out.stdout and "build-humanoid" in out.stdout
    assert "validate and retarget BVH mocap" in out.stdout


def test_inspect_motion_json_has_the_promised_keys():
    out = run("inspect-motion", cmu_dir() / "07_12.bvh", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert {"frames", "fps", "duration_s", "defects", "fk_error_cm", "posture"} <= set(report)
    assert report["fps"] == 30.0 and report["frames"] > 60
    assert report["duration_s"] == pytest.approx(report["frames"] / 30.0, abs=1e-3)
    assert "root_jump" in [d["kind"] for d in report["defects"]]
    assert report["fk_error_cm"] < 2.0


def test_inspect_motion_text_on_several_clips():
    out = run("inspect-motion", cmu_dir() / "02_01.bvh", cmu_dir() / "03_01.bvh")
    assert out.returncode == 0, out.stderr
    assert "02_01.bvh: " in out.stdout and "uneven_floor" in out.stdout
    assert "2 clips, FK error mean" in out.stdout
    # each subject's posture convention (motion/posture.py), one line per subject
    assert "posture: pelvis pitched -3.5 deg forward" in out.stdout
    assert "subject 02 (1 clip): pelvis pitched -3.5 deg forward" in out.stdout
    assert "subject 03 (1 clip): pelvis pitched" in out.stdout


def test_bad_file_fails_with_the_file_and_line(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT hip\n{\n  OFFSET 0 0\n")
    out = run("inspect-motion", bad)
    assert out.returncode == 2
    assert f"{bad}:4" in out.stderr and "expected 3 numbers" in out.stderr
    assert "Traceback" not in out.stderr


def test_render_writes_a_playable_h264_video(tmp_path):
    import imageio_ffmpeg

    video = tmp_path / "walk.mp4"
    out = run("inspect-motion", cmu_dir() / "08_01.bvh", "--render", video)
    assert out.returncode == 0, out.stderr
    frames = int(out.stdout.split("video: ")[1].split("(")[1].split()[0])
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    assert meta["size"] == (320, 240) and meta["fps"] == 30.0
    assert "h264" in meta["codec"]
    images = [f for f in reader]
    assert len(images) == frames
    import numpy as np
    first = np.frombuffer(images[0], np.uint8)
    assert first.std() > 10  # a scene, not a blank frame


def test_build_humanoid_check_says_up_to_date():
    out = run("build-humanoid", "--check")
    assert out.returncode == 0, out.stderr
    assert "up to date" in out.stdout


def test_build_humanoid_check_json_measures_standing_and_walk_falls():
    out = run("build-humanoid", "--check", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["up_to_date"] and report["stands_s"] == 10.0
    assert len(report["gt_walk_falls_per_clip"]) == len(list(cmu_dir().glob("*.bvh")))
    assert report["gt_walk_falls"] == sum(report["gt_walk_falls_per_clip"].values())
    assert 0 <= report["gt_walk_falls_balanced"] < report["gt_walk_falls"] / 2
    assert 80.0 < report["gt_walk_seconds"] < 95.0


def test_ros2_run_location_holds_a_working_executable():
    assert ROS2_RUN_EXE.is_file() and os.access(ROS2_RUN_EXE, os.X_OK)
    out = run("--help", exe=ROS2_RUN_EXE)
    assert out.returncode == 0, out.stderr
    assert "inspect-motion" in out.stdout
