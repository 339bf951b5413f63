"""recorder: what it heard is in a readable recording after SIGTERM or SIGINT."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros.ros.recording import read_recording
from graph import start, wait_exit

SAMPLE = Path(__file__).resolve().parents[1] / "bags" / "samples" / "take_0001"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_recording_survives_the_stop_signal(tmp_path, sig):
    domain = 51 if sig == signal.SIGTERM else 52
    out = tmp_path / "rec"
    recorder = start("recorder", domain, "-p", f"output:={out}", "-p",
                     "topics:=/gt/*,/camera/camera_info,/take/info")
    time.sleep(1.0)
    player = start("bag_player", domain, "-p", f"bag:={SAMPLE}", "-p", "rate:=2.0",
                   "-p", "start_delay:=0.5", "-p",
                   "wait_for_subscribers:=/gt/joint_states,/gt/root,/camera/camera_info")
    code, err = wait_exit(player, 60)
    assert code == 0, err
    time.sleep(1.0)
    os.killpg(recorder.pid, sig)
    code, err = wait_exit(recorder, 30)
    assert code == 0, err
    assert out.is_dir() and not (out.parent / "rec.partial").exists()
    truth, got = read_recording(SAMPLE, images=False), read_recording(out, images=False)
    n = len(truth.gt_stamps_ns)
    assert len(got.gt_stamps_ns) >= 0.95 * n, f"{len(got.gt_stamps_ns)} of {n} joint states"
    k = np.searchsorted(truth.gt_stamps_ns, got.gt_stamps_ns[-1])
    np.testing.assert_allclose(got.gt_joint_position[-1], truth.gt_joint_position[k])
    np.testing.assert_allclose(got.gt_root_position[-1], truth.gt_root_position[k])
    assert got.info["action"] == "push" and "box" in got.objects
    assert "wrote" in err


def test_an_existing_output_is_refused(tmp_path):
    code, err = wait_exit(start("recorder", 53, "-p", f"output:={tmp_path}"), 30)
    assert code == 2 and "exists already" in err
