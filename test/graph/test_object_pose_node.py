"""bag_player -> camera_vio_node -> object_pose_node -> a subscriber here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402

from ego_pose_ros.ros import convert, qos  # noqa: E402
from ego_pose_ros.recording import read_recording  # noqa: E402
from processes import Listener, spin_until, start, stop, wait_exit  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0000"


@pytest.mark.parametrize("passthrough", [False, True])
def test_chair_pose_from_its_marker_or_passed_through(passthrough):
    truth = read_recording(SAMPLE, images=False)
    domain = 42 if passthrough else 41
    listener = Listener(domain)
    node, executor = listener.node, listener.executor
    poses = {}
    node.create_subscription(PoseStamped, "/ego/objects/chair/pose", lambda m: poses.setdefault(
        convert.stamp_to_ns(m.header.stamp), convert.pose_to_arrays(m.pose)), qos.RELIABLE)
    procs = {"object_pose_node": start("object_pose_node", domain, "-p",
                                       f"passthrough:={str(passthrough).lower()}")}
    if not passthrough:  # detection needs the head pose; passing through needs nothing else
        procs["camera_vio_node"] = start("camera_vio_node", domain)
    try:
        spin_until(executor, lambda: node.count_publishers("/ego/flow") > 0 if not passthrough
                   else node.count_subscribers("/take/info") > 0, 30, "the nodes to start")
        rate = "2.0" if passthrough else "0.7"  # detection needs every image it can get
        needed = "/gt/objects/chair/pose" if passthrough else "/camera/image_raw/compressed"
        player = start("bag_player", domain, "-p", f"bag:={SAMPLE}", "-p", f"rate:={rate}",
                       "-p", "start_delay:=1.5", "-p", f"wait_for_subscribers:={needed}")
        spin_until(executor, lambda: player.poll() is not None, 60, "bag_player to finish")
        assert wait_exit(player, 5)[0] == 0
        want = 0.95 * len(truth.image_stamps_ns) if passthrough else 5
        spin_until(executor, lambda: len(poses) >= want, 10,
                   f"{want:.0f} /ego/objects/chair/pose messages (got {len(poses)})")
    finally:
        results = {name: stop(p) for name, p in procs.items()}
        listener.close()
    for name, (code, err) in results.items():
        assert code == 0, f"{name} exited {code}: {err[-2000:]}"
    assert set(poses) <= set(truth.image_stamps_ns.tolist())
    last = max(poses)
    chair = truth.objects["chair"]["position"][0]
    assert np.linalg.norm(poses[last][0] - chair) < (1e-9 if passthrough else 0.2)
