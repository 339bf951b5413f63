"""bag_player as `ros2 run ego_pose_ros bag_player` would start it, with a subscriber here."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import CameraInfo  # noqa: E402
from std_msgs.msg import String  # noqa: E402

import processes as graph  # noqa: E402
from ego_pose_ros.ros import qos  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0001"
FRAMES = 180
# the player's reliable profile with room for the whole replay on this side: at 4x a listener
# that falls more than RELIABLE's 10 messages behind on a loaded machine drops the oldest of
# its own history (a CI run lost 11 of 180), which says nothing of the player
RELIABLE_ALL = QoSProfile(history=qos.RELIABLE.history, depth=FRAMES,
                          reliability=qos.RELIABLE.reliability,
                          durability=qos.RELIABLE.durability)


def start(domain: int, *ros_args: str):
    return graph.start("bag_player", domain, *ros_args)


def stop(proc) -> tuple[int, str]:
    return graph.wait_exit(proc, 30)


def test_plays_every_topic_with_its_qos_and_exits_0():
    domain = 11
    got = {"info": [], "root": [], "camera": [], "clock": []}
    with graph.Listener(domain) as listener:
        listener.subscribe(String, "/take/info", lambda m: got["info"].append(m.data),
                           qos.LATCHED)
        listener.subscribe(PoseStamped, "/gt/root", lambda m: got["root"].append(m),
                           RELIABLE_ALL)
        listener.subscribe(CameraInfo, "/camera/camera_info",
                           lambda m: got["camera"].append(m), qos.SENSOR)
        listener.subscribe(Clock, "/clock", lambda m: got["clock"].append(m), 10)
        proc = start(domain, "-p", f"bag:={SAMPLE}", "-p", "rate:=4.0", "-p",
                     "start_delay:=1.0", "-p",
                     "wait_for_subscribers:=/gt/root,/camera/camera_info")
        try:
            listener.spin_until(lambda: proc.poll() is not None, 60, "bag_player to finish")
            # what the player sent just before it exited
            listener.drain(lambda: len(got["root"]) >= FRAMES)
        finally:
            code, err = stop(proc)
    assert code == 0, err
    assert len(got["root"]) == FRAMES, f"/gt/root: {len(got['root'])} of {FRAMES} arrived"
    # best effort: it arrives, but a loaded machine may drop some
    assert len(got["camera"]) >= 0.8 * FRAMES, f"/camera/camera_info: {len(got['camera'])}"
    assert got["info"] and json.loads(got["info"][0])["action"] == "push"
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in got["clock"]]
    assert clock == sorted(clock) and len(clock) > FRAMES
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got["root"]]
    assert stamps == sorted(stamps) and stamps[1] - stamps[0] == 33_333_333


def test_a_missing_recording_exits_2_with_a_reason(tmp_path):
    proc = start(12, "-p", f"bag:={tmp_path / 'absent'}")
    code, err = stop(proc)
    assert code == 2
    assert "does not exist; expected a rosbag2 directory" in err and "Traceback" not in err


def test_a_bad_parameter_is_named():
    proc = start(13, "-p", f"bag:={SAMPLE}", "-p", "rate:=-1.0")
    code, err = stop(proc)
    assert code == 2 and "rate must be >= 0.0" in err


def test_plays_sqlite3_storage_and_a_bare_mcap_file(tmp_path):
    import faults

    sqlite = faults.as_sqlite3(SAMPLE, tmp_path / "sqlite_bag")
    assert list(sqlite.glob("*.db3"))
    (bare,) = SAMPLE.glob("*.mcap")
    for k, bag in enumerate((sqlite, bare)):
        domain = 14 + k
        got = []
        with graph.Listener(domain) as listener:
            listener.subscribe(PoseStamped, "/gt/root", got.append, qos.RELIABLE)
            proc = start(domain, "-p", f"bag:={bag}", "-p", "rate:=4.0", "-p",
                         "wait_for_subscribers:=/gt/root")
            try:
                listener.spin_until(lambda: proc.poll() is not None, 60,
                                    f"bag_player to finish {bag.name}")
                listener.drain(lambda: len(got) >= FRAMES)
            finally:
                code, err = stop(proc)
        assert code == 0, err
        assert len(got) >= 0.95 * FRAMES, f"{len(got)} /gt/root from {bag.name}: {err[-1500:]}"


def test_reliable_sensors_reach_a_reliable_subscriber_completely():
    """``ego_pose run`` replays over a reliable sensor link (camera_vio_node reliable_input):
    a reliable subscriber matches only a reliable publisher, and gets every message."""
    domain = 16
    got = []
    with graph.Listener(domain) as listener:
        listener.subscribe(CameraInfo, "/camera/camera_info", got.append, qos.REPLAY_SENSOR)
        proc = start(domain, "-p", f"bag:={SAMPLE}", "-p", "rate:=4.0", "-p",
                     "reliable_sensors:=true", "-p", "topics:=/camera/camera_info", "-p",
                     "wait_for_subscribers:=/camera/camera_info")
        try:
            listener.spin_until(lambda: proc.poll() is not None, 60, "bag_player to finish")
            listener.drain(lambda: len(got) >= FRAMES)
        finally:
            code, err = stop(proc)
    assert code == 0, err
    assert len(got) == FRAMES, f"/camera/camera_info: {len(got)} of {FRAMES} arrived"
    assert qos.for_topic("/camera/image_raw", reliable_sensors=True) is qos.REPLAY_SENSOR
    assert qos.for_topic("/camera/image_raw") is qos.SENSOR


def test_passes_plays_the_recording_that_many_times_and_stops():
    domain = 19
    got = []
    with graph.Listener(domain) as listener:
        listener.subscribe(PoseStamped, "/gt/root", got.append, qos.RELIABLE)
        proc = start(domain, "-p", f"bag:={SAMPLE}", "-p", "rate:=8.0", "-p", "passes:=2",
                     "-p", "topics:=/gt/root", "-p", "wait_for_subscribers:=/gt/root",
                     "-p", "reliable_sensors:=true")
        try:
            listener.spin_until(lambda: proc.poll() is not None, 60, "two passes, then exit")
            listener.spin_until(lambda: len(got) >= 2 * FRAMES, 5, "every message of both")
        finally:
            code, err = graph.stop(proc)
    assert code == 0, err
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got]
    assert len(stamps) == 2 * FRAMES and stamps == sorted(set(stamps))


def test_a_loop_moves_each_pass_on_in_time():
    """loop: every pass after the first has its header stamps and /clock moved on by the
    recording's length and one frame, so that the stamps keep rising across passes."""
    domain = 19
    got, clock = [], []
    with graph.Listener(domain) as listener:
        listener.subscribe(PoseStamped, "/gt/root", got.append, qos.RELIABLE)
        listener.subscribe(Clock, "/clock", clock.append, 10)
        proc = start(domain, "-p", f"bag:={SAMPLE}", "-p", "rate:=4.0", "-p", "loop:=true",
                     "-p", "topics:=/gt/root", "-p", "wait_for_subscribers:=/gt/root",
                     "-p", "reliable_sensors:=true")
        try:
            listener.spin_until(lambda: len(got) >= 2 * FRAMES + 10 or proc.poll() is not None,
                                60, "two passes and a bit of /gt/root")
        finally:
            code, err = graph.stop(proc)
    assert code == 0, err
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in got]
    assert stamps == sorted(set(stamps))  # rising, across the passes too
    # a pass later is the take's length and one frame later: 180 frames, 6 s (to a ns or two
    # of the recording's rounded stamps)
    period = FRAMES * 1_000_000_000 // 30
    first = {s: m.pose.position for s, m in zip(stamps, got) if s < stamps[0] + period - 10}
    again = [(s - period, m.pose.position) for s, m in zip(stamps, got)
             if stamps[0] + period - 10 <= s < stamps[0] + 2 * period - 10]
    assert len(again) > 0.9 * FRAMES, len(again)  # (a loaded machine may lose a few)
    keys = np.array(sorted(first))
    for s, b in again:  # the same poses again, a pass later
        k = keys[np.argmin(np.abs(keys - s))]
        if abs(int(k) - s) <= 2:
            a = first[int(k)]
            assert (a.x, a.y, a.z) == (b.x, b.y, b.z)
        else:  # a first-pass message the listener lost
            assert min(abs(keys - s)) > 1_000_000
    ticks = [c.clock.sec * 10**9 + c.clock.nanosec for c in clock]
    assert ticks == sorted(ticks)
