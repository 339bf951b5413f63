"""recorder: what it heard is in a readable recording after SIGTERM or SIGINT."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from ego_pose_ros.recording import read_recording
from processes import start, wait_exit

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"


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


def test_messages_are_recorded_as_the_middleware_sent_them(tmp_path):
    """Live JointStates without efforts (which Fast DDS sends with bytes past their end) and
    a type without a header are recorded; the stamps are the headers' (receive time for the
    MarkerArray), and every message reads back."""
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import Marker, MarkerArray

    from ego_pose_ros.ros import qos
    from ego_pose_ros import recording as rec
    from processes import Listener

    domain, out = 54, tmp_path / "rec"
    recorder = start("recorder", domain, "-p", f"output:={out}", "-p",
                     "topics:=/ego/*", "-p", "discovery_period_s:=0.1")
    n = 40
    with Listener(domain) as node:
        joints = node.node.create_publisher(JointState, "/ego/pose/joint_states", qos.PIPELINE)
        skeleton = node.node.create_publisher(MarkerArray, "/ego/pose/skeleton", qos.PIPELINE)
        node.spin_until(lambda: joints.get_subscription_count() > 0
                        and skeleton.get_subscription_count() > 0, 30,
                        "the recorder's subscriptions")
        t0 = time.time_ns()
        for k in range(n):
            msg = JointState(name=["hip", "knee"], position=[0.1 * k, -0.1 * k])
            msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + k, 7
            joints.publish(msg)
            skeleton.publish(MarkerArray(markers=[Marker(id=k)]))
            node.drain(lambda: False, 0.01)
        node.drain(lambda: False, 1.0)
    os.killpg(recorder.pid, signal.SIGINT)
    code, err = wait_exit(recorder, 30)
    assert code == 0, err
    got = list(rec.iter_messages(out, ["/ego/pose/joint_states"]))
    assert [s for _, s, _ in got] == [(100 + k) * 10**9 + 7 for k in range(n)]
    np.testing.assert_allclose(got[-1][2]["position"], [0.1 * (n - 1), -0.1 * (n - 1)])
    with rec.open_reader(out) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/ego/pose/skeleton"]
        rows = list(reader.messages(connections=[conn]))
    assert [rec.deserialize(d, conn.msgtype).markers[0].id for _, _, d in rows] == list(range(n))
    assert all(t0 <= log_ns <= time.time_ns() for _, log_ns, _ in rows)
