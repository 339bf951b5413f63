"""camera_vio_node between a bag_player and a subscriber: flow and head pose per image."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from sensor_msgs.msg import Image  # noqa: E402

from ego_pose_ros.ros import convert, qos  # noqa: E402
from ego_pose_ros.recording import read_recording  # noqa: E402
from processes import Listener, spin_until, start, stop, wait_exit  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0002"


# the camera 5 cm left of and 10 cm above the VIO body frame, turned 30 deg about its z
TURN = np.radians(30.0)
EXTRINSIC = (0.0, 0.05, 0.1, float(np.cos(TURN / 2)), 0.0, 0.0, float(np.sin(TURN / 2)))


@pytest.mark.parametrize("extrinsic", [None, EXTRINSIC], ids=["vio_is_the_camera", "extrinsic"])
def test_flow_and_head_pose_for_every_image_at_its_stamp(extrinsic):
    from ego_pose_ros.geometry import compose

    truth = read_recording(SAMPLE, images=False)
    domain = 21 if extrinsic is None else 22
    listener = Listener(domain)
    node, executor = listener.node, listener.executor
    flows, heads = {}, {}
    node.create_subscription(Image, "/ego/flow", lambda m: flows.setdefault(
        convert.stamp_to_ns(m.header.stamp), convert.float_image_to_array(m)), qos.PIPELINE)
    node.create_subscription(PoseStamped, "/ego/head/pose", lambda m: heads.setdefault(
        convert.stamp_to_ns(m.header.stamp), convert.pose_to_arrays(m.pose)), qos.PIPELINE)
    # the replay link (as `ego_pose run` starts them): a best-effort one may drop frames on
    # a loaded machine, which a clean-clone CI run saw (170 of 180)
    params = ["-p", "reliable_input:=true"]
    if extrinsic is not None:
        params += ["-p", f"camera_from_vio:=[{', '.join(map(str, extrinsic))}]"]
    cam = start("camera_vio_node", domain, *params)
    player = None
    try:
        spin_until(executor, lambda: node.count_publishers("/ego/flow") > 0, 20,
                   "camera_vio_node to advertise /ego/flow")
        player = start("bag_player", domain, "-p", f"bag:={SAMPLE}", "-p", "rate:=1.5",
                       "-p", "reliable_sensors:=true",
                       "-p", "start_delay:=1.0", "-p",
                       "wait_for_subscribers:=/camera/image_raw/compressed,/vio/odometry")
        spin_until(executor, lambda: player.poll() is not None, 60, "bag_player to finish")
        code, err = wait_exit(player, 5)
        assert code == 0, err
        n = len(truth.image_stamps_ns)
        spin_until(executor, lambda: len(heads) >= 0.95 * n, 10,
                   f"/ego/head/pose for 95% of the {n} images (got {len(heads)})")
    finally:
        cam_code, cam_err = stop(cam)
        listener.close()
    assert cam_code == 0, cam_err
    assert len(flows) >= 0.95 * n, f"/ego/flow for {len(flows)} of {n} images"
    # discovery may cost the first frame or two; every stamp is an image's stamp
    assert set(heads) <= set(truth.image_stamps_ns.tolist())
    k = n // 2
    stamp = int(truth.image_stamps_ns[k])
    assert stamp in heads
    want = (truth.vio_position[k], truth.vio_quat_wxyz[k])
    if extrinsic is not None:  # VIO's pose composed with the camera's place in its frame
        want = compose(*want, extrinsic[:3], extrinsic[3:])
        assert np.linalg.norm(want[0] - truth.vio_position[k]) == pytest.approx(
            np.hypot(0.05, 0.1))
    np.testing.assert_allclose(heads[stamp][0], want[0], atol=1e-9)
    np.testing.assert_allclose(heads[stamp][1], want[1], atol=1e-9)
    grid = flows[max(flows)]
    assert grid.shape == (30, 40, 2) and np.isfinite(grid).all() and np.abs(grid).max() > 0
