"""bag_player -> camera_vio_node -> kinematic_node -> a subscriber here."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402

from ego_pose_ros.humanoid.model import load_model  # noqa: E402
from ego_pose_ros.humanoid.layout import JointLayout  # noqa: E402
from ego_pose_ros.ros import convert, qos  # noqa: E402
from ego_pose_ros.dataset.reader import vio_at_images  # noqa: E402
from ego_pose_ros.recording import read_recording  # noqa: E402
from processes import Listener, spin_until, start, stop, wait_exit  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0000"
CAMERA_BOUND_M = 0.01  # anchor vio: each pose's head camera placed over the VIO camera


def test_kinematic_pose_for_the_images_with_their_stamps():
    truth = read_recording(SAMPLE, images=False)
    model = load_model()
    layout = JointLayout.from_model(model)
    domain = 31
    listener = Listener(domain)
    node, executor = listener.node, listener.executor
    joints, roots, contexts = {}, {}, {}
    node.create_subscription(
        JointState, "/ego/kinematic/joint_states", lambda m: joints.setdefault(
            convert.stamp_to_ns(m.header.stamp), convert.joint_state_to_arrays(
                m, layout.joint_names)), qos.RELIABLE)
    node.create_subscription(PoseStamped, "/ego/kinematic/root", lambda m: roots.setdefault(
        convert.stamp_to_ns(m.header.stamp), convert.pose_to_arrays(m.pose)), qos.RELIABLE)
    node.create_subscription(Image, "/ego/kinematic/context", lambda m: contexts.setdefault(
        convert.stamp_to_ns(m.header.stamp), convert.float_image_to_array(m)), qos.RELIABLE)
    procs = {"camera_vio_node": start("camera_vio_node", domain, "-p", "reliable_input:=true"),
             "kinematic_node": start("kinematic_node", domain)}
    try:
        spin_until(executor, lambda: node.count_publishers("/ego/kinematic/root") > 0
                   and node.count_publishers("/ego/flow") > 0, 30, "the nodes to advertise")
        player = start("bag_player", domain, "-p", f"bag:={SAMPLE}", "-p", "rate:=1.5",
                       "-p", "reliable_sensors:=true",  # the replay link, as in ego_pose run
                       "-p", "start_delay:=1.0", "-p",
                       "wait_for_subscribers:=/camera/image_raw/compressed,/vio/odometry")
        spin_until(executor, lambda: player.poll() is not None, 90, "bag_player to finish")
        code, err = wait_exit(player, 5)
        assert code == 0, err
        n = len(truth.image_stamps_ns)
        # the node drains the reliable link's queue after the player ends: 20 s was short on a
        # fresh clone's first run (175 of 202 in time; 12 s for the whole test when rerun)
        spin_until(executor, lambda: len(roots) >= 0.95 * n, 60,
                   f"/ego/kinematic/root for 95% of {n} images (got {len(roots)})")
    finally:
        results = {name: stop(p) for name, p in procs.items()}
        listener.close()
    for name, (code, err) in results.items():
        assert code == 0, f"{name} exited {code}: {err[-2000:]}"
    stamps = set(truth.image_stamps_ns.tolist())
    assert set(roots) <= stamps and set(joints) <= stamps and set(contexts) <= stamps
    assert len(joints) >= 0.95 * n and len(contexts) >= 0.95 * n
    vio = vio_at_images(truth)
    data = mujoco.MjData(model)
    for k in sorted(set(roots) & set(joints))[::20]:
        i = int(np.searchsorted(truth.image_stamps_ns, k))
        pos, quat = roots[k]
        assert np.isfinite(pos).all() and abs(np.linalg.norm(quat) - 1) < 1e-6
        angles, vel = joints[k]
        assert np.isfinite(angles).all() and np.isfinite(vel).all()
        # placed on VIO (anchor vio, the default): its head camera over the VIO camera
        data.qpos[:] = layout.compose_qpos(pos, quat, angles)
        mujoco.mj_kinematics(model, data)
        cam = data.site_xpos[layout.head_camera_site]
        assert np.linalg.norm(cam[:2] - truth.vio_position[vio[i], :2]) < CAMERA_BOUND_M
        assert contexts[k].shape == (1, 128)
