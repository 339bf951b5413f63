"""Hostile or broken input a live system can send: each is refused with one clear reason,
counted, and the node goes on with the next good message."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CompressedImage, Image, JointState

from ego_pose_ros.ros import convert, qos
from ego_pose_ros import recording as rec
from ego_pose_ros.scene.catalog import MAX_OBJECTS, CatalogError, take_info_objects
from processes import Listener, start, stop

SAMPLE = Path(__file__).resolve().parents[2] / "bags" / "samples" / "take_0000"
GONE = (25, 26)  # frames the camera stream of the camera_vio test never sends


def _jpeg(rgb: np.ndarray) -> bytes:
    ok, data = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]))
    assert ok
    return data.tobytes()


def _declaring(data: bytes, width: int, height: int) -> bytes:
    """A JPEG whose frame header declares another size (the pixels stay small)."""
    i = data.index(b"\xff\xc0")
    return (data[:i + 5] + height.to_bytes(2, "big") + width.to_bytes(2, "big")
            + data[i + 9:])


def test_images_that_are_not_what_they_declare():
    small = _jpeg(np.zeros((120, 160, 3), np.uint8))
    assert convert.compressed_size(small) == (160, 120)
    ok, png = cv2.imencode(".png", np.zeros((24, 32, 3), np.uint8))
    assert convert.compressed_size(png.tobytes()) == (32, 24)
    huge = CompressedImage(format="jpeg", data=_declaring(small, 8000, 8000))
    with pytest.raises(convert.ConversionError, match="1 to 4096 pixels a side, found a jpeg "
                                                      "image of 8000 x 8000"):
        convert.image_to_rgb(huge)  # refused from the header: nothing of that size made
    with pytest.raises(convert.ConversionError, match="neither"):
        convert.image_to_rgb(CompressedImage(format="jpeg", data=b"GIF89a" + bytes(100)))
    with pytest.raises(convert.ConversionError, match="could not decode"):
        convert.image_to_rgb(CompressedImage(format="jpeg", data=small[:200]))
    raw = Image(height=8000, width=8000, encoding="rgb8", step=24000, data=bytes(12))
    with pytest.raises(convert.ConversionError, match="8000 x 8000"):
        convert.image_to_rgb(raw)
    short = Image(height=120, width=160, encoding="rgb8", step=480, data=bytes(1000))
    with pytest.raises(convert.ConversionError, match="57600 bytes, found step 480 and 1000"):
        convert.image_to_rgb(short)


def test_joint_states_and_vio_that_do_not_add_up():
    msg = JointState(name=["a", "b", "c"], position=[0.1, 0.2])
    with pytest.raises(convert.ConversionError, match="3 names and 2 positions"):
        convert.joint_state_to_arrays(msg, ("a", "b", "c"))
    odo = Odometry()
    odo.pose.pose.orientation.w = 0.0  # a quaternion of zero norm
    with pytest.raises(convert.ConversionError, match="unit quaternion, found norm 0.000"):
        convert.odometry_to_arrays(odo)


def test_take_info_that_is_not_json_or_names_too_many_objects():
    info = rec.read_recording(SAMPLE, images=False).info
    objects = take_info_objects(json.dumps(info))
    assert [o["name"] for o in objects] == [o["name"] for o in info["objects"]]
    assert all("position" not in o for o in objects)  # the markers say where they are
    with pytest.raises(CatalogError, match="/take/info: expected JSON, found 'not json"):
        take_info_objects("not json {")
    with pytest.raises(CatalogError, match="expected a JSON object, found list"):
        take_info_objects("[1, 2]")
    many = {"objects": [dict(info["objects"][0], name=f"o{i}") for i in range(10_000)]}
    with pytest.raises(CatalogError, match=f"at most {MAX_OBJECTS} objects, found 10000"):
        take_info_objects(json.dumps(many))
    with pytest.raises(CatalogError, match="has kind None"):
        take_info_objects(json.dumps({"objects": [{"name": 3}]}))
    assert take_info_objects("{}") == []


def test_camera_vio_node_skips_hostile_input_and_goes_on():
    """A stream of the sample's camera and VIO with, after its first 15 frames, every kind
    of bad message a live system can send, and two frames that never come; the node
    publishes a head pose for every good frame after them, none for a bad one, and counts
    each bad one and the two missing."""
    r = rec.read_recording(SAMPLE, images=True)
    idx = np.searchsorted(r.vio_stamps_ns, r.image_stamps_ns)
    frames = 40
    domain = 69
    heads, diag = {}, {}
    from diagnostic_msgs.msg import DiagnosticArray

    def on_diag(m):
        for s in m.status:
            if s.name == "/camera_vio_node":
                diag.update({kv.key: kv.value for kv in s.values})

    with Listener(domain) as listener:
        node = listener.node
        node.create_subscription(PoseStamped, "/ego/head/pose", lambda m: heads.setdefault(
            convert.stamp_to_ns(m.header.stamp), m), qos.PIPELINE)
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        cam_pub = node.create_publisher(CompressedImage, "/camera/image_raw/compressed",
                                        qos.REPLAY_SENSOR)
        raw_pub = node.create_publisher(Image, "/camera/image_raw", qos.REPLAY_SENSOR)
        vio_pub = node.create_publisher(Odometry, "/vio/odometry", qos.REPLAY_SENSOR)
        proc = start("camera_vio_node", domain, "-p", "reliable_input:=true")
        try:
            listener.spin_until(lambda: cam_pub.get_subscription_count() > 0
                                and vio_pub.get_subscription_count() > 0
                                and raw_pub.get_subscription_count() > 0
                                or proc.poll() is not None, 90, "camera_vio_node's inputs")

            def vio(k, stamp=None, quat=None):
                odo = Odometry()
                odo.header = convert.header(int(r.vio_stamps_ns[k] if stamp is None
                                                else stamp), "world")
                odo.pose.pose = convert.arrays_to_pose(r.vio_position[k], r.vio_quat_wxyz[k])
                if quat is not None:
                    q = odo.pose.pose.orientation
                    q.w, q.x, q.y, q.z = quat
                vio_pub.publish(odo)

            def image(t, data=None, stamp=None):
                msg = CompressedImage(format="jpeg", data=data if data is not None
                                      else _jpeg(r.images[t]))
                msg.header = convert.header(int(r.image_stamps_ns[t] if stamp is None
                                                else stamp), "head_camera")
                cam_pub.publish(msg)

            def spin():
                listener.drain(lambda: False, 0.03)

            last_vio = -1
            bad_stamps = []
            for t in range(frames):
                for k in range(last_vio + 1, min(int(idx[t]) + 2, len(r.vio_stamps_ns))):
                    vio(k)
                    last_vio = k
                if t == 15:  # the hostile messages, between two good frames
                    s = int(r.image_stamps_ns[t])
                    small = _jpeg(r.images[t])
                    bad = [(b"\x00" * 500, s + 1), (_declaring(small, 8000, 8000), s + 2),
                           (_jpeg(cv2.resize(r.images[t], (320, 240))), s + 3),
                           (small, s + 10**17), (small, 1)]  # 3 years ahead, 1970
                    for data, stamp in bad:
                        image(t, data, stamp)
                        bad_stamps.append(stamp)
                    raw_pub.publish(Image(header=convert.header(s + 4, "head_camera"),
                                          height=8000, width=8000, encoding="rgb8",
                                          step=24000, data=bytes(64)))
                    bad_stamps.append(s + 4)
                    vio(last_vio, stamp=int(r.vio_stamps_ns[last_vio]) + 10**17)
                    vio(last_vio, stamp=int(r.vio_stamps_ns[last_vio]) + 1,
                        quat=(0.0, 0.0, 0.0, 0.0))
                if t not in GONE:
                    image(t)
                spin()
            want = [int(s) for t, s in enumerate(r.image_stamps_ns[:frames - 1])
                    if t >= 16 and t not in GONE]
            listener.spin_until(lambda: all(s in heads for s in want)
                                and int(diag.get("malformed", 0)) >= 7
                                and int(diag.get("missing", 0)) >= len(GONE)
                                or proc.poll() is not None, 30,
                                "head poses for the good frames after the bad ones")
            assert proc.poll() is None  # alive
        finally:
            code, err = stop(proc)
    assert code == 0, err
    assert not set(bad_stamps) & set(heads)
    # 5 images and 2 VIO messages malformed; the image from 1970 is older than the last one
    assert int(diag["malformed"]) == 7 and int(diag["skipped"]) >= 1, diag
    assert int(diag["missing"]) == len(GONE), diag
    for reason in ("neither", "8000 x 8000", "expected 160 x 120 (the stream's first image), "
                   "found 320 x 240", "after the latest VIO", "unit quaternion",
                   "after the previous VIO"):
        assert reason in err, (reason, err[-3000:])


@pytest.mark.parametrize("node_name", ["object_pose_node", "physics_policy_node"])
def test_take_info_and_joint_states_that_do_not_parse(node_name):
    """Garbage on /take/info (not JSON, 10,000 objects) and, for the physics node, a joint
    state whose names and positions disagree: counted, logged, and the node takes the good
    /take/info that follows (it then tracks or simulates the chair)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String

    r = rec.read_recording(SAMPLE, images=False)
    info, names = r.info, list(r.joint_names)
    many = {"objects": [dict(info["objects"][0], name=f"o{i}") for i in range(10_000)]}
    domain = 67 if node_name == "object_pose_node" else 68
    diag = {}

    def on_diag(m):
        for s in m.status:
            if s.name == f"/{node_name}":
                diag.update({kv.key: kv.value for kv in s.values})

    args = ["-p", "mode:=zero_residual"] if node_name == "physics_policy_node" else []
    with Listener(domain) as listener:
        node = listener.node
        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        info_pub = node.create_publisher(String, "/take/info", qos.LATCHED)
        joints_pub = node.create_publisher(JointState, "/ego/kinematic/joint_states",
                                           qos.PIPELINE)
        proc = start(node_name, domain, *args)
        try:
            listener.spin_until(lambda: info_pub.get_subscription_count() > 0
                                or proc.poll() is not None, 90, f"{node_name}'s /take/info")
            for text in ("not json {", json.dumps(many)):
                info_pub.publish(String(data=text))
                listener.drain(lambda: False, 0.5)
            bad = 2
            if node_name == "physics_policy_node":
                listener.spin_until(lambda: joints_pub.get_subscription_count() > 0, 30,
                                    "the joint-state subscription")
                joints_pub.publish(JointState(name=names, position=[0.0] * (len(names) - 1)))
                head_pub = node.create_publisher(PoseStamped, "/ego/kinematic/head_integrated",
                                                 qos.PIPELINE)
                listener.spin_until(lambda: head_pub.get_subscription_count() > 0, 30,
                                    "the integrated head subscription")
                zero = PoseStamped()
                zero.pose.orientation.w = 0.0  # a zero quaternion
                head_pub.publish(zero)
                bad += 2
            listener.spin_until(lambda: int(diag.get("malformed", 0)) >= bad
                                or proc.poll() is not None, 30, "the malformed count")
            info_pub.publish(String(data=json.dumps(info)))
            topic = "/ego/objects/chair/pose"
            count = (node.count_publishers if node_name == "object_pose_node"
                     else node.count_subscribers)
            listener.spin_until(lambda: count(topic) > 0 or proc.poll() is not None, 30,
                                f"{node_name} to take the chair from the good /take/info")
            assert proc.poll() is None
        finally:
            code, err = stop(proc)
    assert code == 0, err
    assert int(diag["malformed"]) == bad, diag
    assert "expected JSON, found 'not json {'" in err, err[-2000:]
    assert "expected at most 32 objects, found 10000" in err, err[-2000:]
    if node_name == "physics_policy_node":
        assert (f"JointState has {len(names)} names and {len(names) - 1} positions"
                in err), err[-2000:]
        assert ("skipping a malformed integrated head pose: expected a unit quaternion, "
                "found norm 0.000") in err, err[-2000:]


def test_a_recording_damaged_mid_file_is_refused_before_anything_plays(tmp_path):
    """4 KB of noise in the middle of a sample's mcap: every reader refuses it with where the
    damage starts, and bag_player exits 2 having published nothing."""
    import shutil

    bag = tmp_path / "damaged"
    shutil.copytree(SAMPLE, bag)
    mcap = next(bag.glob("*.mcap"))
    data = bytearray(mcap.read_bytes())
    middle = len(data) // 2
    data[middle:middle + 4096] = np.random.default_rng(0).integers(0, 256, 4096,
                                                                   np.uint8).tobytes()
    mcap.write_bytes(bytes(data))
    with pytest.raises(rec.RecordingError, match="damaged (before|after)"):
        rec.check_complete(bag)
    with pytest.raises(rec.RecordingError, match="cannot read the recording"):
        rec.read_recording(bag, images=False)
    assert rec.check_complete(SAMPLE) > 0
    from processes import wait_exit

    got = []
    with Listener(66) as listener:
        listener.subscribe(Odometry, "/vio/odometry", got.append, qos.SENSOR)
        player = start("bag_player", 66, "-p", f"bag:={bag}", "-p", "rate:=0.0",
                       "-p", "start_delay:=0.0")
        code, err = wait_exit(player, 60)
        listener.drain(lambda: False, 1.0)
    assert code == 2 and "damaged" in err, err[-2000:]
    assert not got


def test_a_recording_whose_topics_hold_other_types_is_refused(tmp_path):
    from faults import swapped_types
    from processes import wait_exit

    bag = swapped_types(SAMPLE, tmp_path / "swapped")
    with pytest.raises(rec.RecordingError, match="/vio/odometry holds "
                       "sensor_msgs/msg/CompressedImage, expected nav_msgs/msg/Odometry"):
        rec.check_complete(bag)
    player = start("bag_player", 65, "-p", f"bag:={bag}", "-p", "start_delay:=0.0")
    code, err = wait_exit(player, 60)
    assert code == 2 and "expected nav_msgs/msg/Odometry" in err, err[-2000:]
