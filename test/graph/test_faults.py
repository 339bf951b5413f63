"""Faults: the graph keeps going, skips what it cannot use, and `ego_pose run` says so."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import faults
from ego_pose_ros.evaluation import run as R
from ego_pose_ros.recording import RecordingError

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"


def run_on(bag: Path, out: Path, rate: float = 0.0) -> dict:
    # paced by the graph's output (rate 0) by default: these tests are about faults, and at a
    # fixed rate a loaded machine drops frames (161 of 180 at 2x beside a fine-tuning run) for
    # want of CPU. A recording that yields no output at all plays at a fixed rate instead: the
    # paced player would wait pace_timeout_s for every image.
    return R.run(bag, out, rate=rate, render=False)


def assert_clean(summary: dict) -> None:
    assert all(c == 0 for c in summary["exit_codes"].values()), summary["exit_codes"]


def test_a_recording_without_objects(tmp_path):
    summary = run_on(faults.without_objects(SAMPLE, tmp_path / "bag"), tmp_path / "out")
    assert_clean(summary)
    assert summary["frames_out"] >= 0.9 * summary["frames_in"]


def test_nan_and_inf_in_vio_are_skipped_and_interpolated_over(tmp_path):
    summary = run_on(faults.nan_vio(SAMPLE, tmp_path / "bag"), tmp_path / "out")
    assert_clean(summary)
    assert summary["frames_out"] >= 0.9 * summary["frames_in"]
    log = (tmp_path / "out" / "camera_vio_node.log").read_text()
    assert "skipping a malformed VIO odometry" in log and "NaN or inf" in log


def test_dropped_frames(tmp_path):
    summary = run_on(faults.dropped_frames(SAMPLE, tmp_path / "bag"), tmp_path / "out")
    assert_clean(summary)
    assert 0.8 * 180 <= summary["frames_out"] <= 0.9 * 180 + 1  # one image in ten is gone


def test_duplicate_and_out_of_order_stamps(tmp_path):
    summary = run_on(faults.bad_stamps(SAMPLE, tmp_path / "bag"), tmp_path / "out")
    assert_clean(summary)
    assert summary["frames_out"] >= 0.9 * 180
    log = (tmp_path / "out" / "camera_vio_node.log").read_text()
    assert "not after the last one: skipped" in log


def test_an_unsupported_image_encoding_produces_nothing_and_says_why(tmp_path):
    with pytest.raises(R.RunError, match="only 0 of 180 frames were estimated"):
        run_on(faults.mono16_images(SAMPLE, tmp_path / "bag"), tmp_path / "out", rate=2.0)
    log = (tmp_path / "out" / "camera_vio_node.log").read_text()
    assert "found 'mono16'" in log


def test_a_truncated_recording_is_refused_before_anything_starts(tmp_path):
    with pytest.raises(RecordingError, match="cannot read the recording"):
        run_on(faults.truncated(SAMPLE, tmp_path / "bag"), tmp_path / "out")


def test_a_node_killed_mid_run(tmp_path):
    exe = Path(sys.executable).parent / "ego_pose"
    out = tmp_path / "out"
    proc = subprocess.Popen([str(exe), "run", "--bag", str(SAMPLE), "--out", str(out),
                             "--no-video", "--record-features"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        pid = None
        while time.monotonic() < deadline and pid is None:  # wait for playback to start
            log = out / "bag_player.log"
            if log.exists() and " at rate " in log.read_text():
                time.sleep(2.0)
                found = subprocess.run(["pgrep", "-f", "lib/ego_pose_ros/kinematic_node"],
                                       capture_output=True, text=True).stdout.split()
                pid = int(found[0]) if found else None
            time.sleep(0.1)
        assert pid is not None, "kinematic_node never started"
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stderr  # frames before the kill are a useful estimate
    assert "nodes that did not exit cleanly" in stdout and "kinematic_node" in stdout
    from ego_pose_ros.recording import list_topics
    recorded = list_topics(out / "estimate.mcap")
    assert "/ego/pose/joint_states" in recorded
    assert "/ego/flow" in recorded  # --record-features; camera_vio_node outlived the kill
