"""Recordings: round trips through rosbag2/mcap, an independent reader, QoS, atomicity, errors."""

from __future__ import annotations

from collections import Counter

import cv2
import numpy as np
import pytest
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ego_pose_ros import recording as rec
from ego_pose_ros.recording import (CAMERA_INFO, GT_HEAD, GT_JOINTS, GT_ROOT, IMAGE,
                                    IMAGE_COMPRESSED, TAKE_INFO, VIO, RecordingError,
                                    RecordingWriter, gt_object_topic, iter_messages,
                                    list_topics, read_recording)

T, H, W = 5, 24, 32
JOINTS = ["lhip_x", "lhip_y", "lknee", "rhip_x", "rhip_y", "rknee"]
OBJECTS = ("box", "chair")
T0 = 1_700_000_000_123_456_789   # stamps past 2**53 ns must survive exactly


def make_take(seed: int = 0) -> dict:
    """A small take: smooth random images (JPEG-friendly), poses, joint states."""
    rng = np.random.default_rng(seed)
    coarse = rng.integers(0, 256, size=(T, 3, 4, 3)).astype(np.uint8)
    images = np.stack([cv2.resize(c, (W, H), interpolation=cv2.INTER_LINEAR) for c in coarse])

    def quats(n):
        q = rng.normal(size=(n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        q[0] = [0.9, 0.1, 0.2, 0.3] / np.linalg.norm([0.9, 0.1, 0.2, 0.3])   # non-symmetric
        return q

    return {
        "stamps": T0 + np.arange(T, dtype=np.int64) * 33_333_333,
        "images": images,
        "K": np.array([[71.5, 0.0, 15.5], [0.0, 71.5, 11.5], [0.0, 0.0, 1.0]]),
        "vio_p": rng.normal(size=(T, 3)), "vio_q": quats(T),
        "vio_v": rng.normal(size=(T, 3)), "vio_w": rng.normal(size=(T, 3)),
        "jp": rng.normal(size=(T, len(JOINTS))), "jv": rng.normal(size=(T, len(JOINTS))),
        "root_p": rng.normal(size=(T, 3)), "root_q": quats(T),
        "head_p": rng.normal(size=(T, 3)), "head_q": quats(T),
        "obj": {name: (rng.normal(size=(T, 3)), quats(T)) for name in OBJECTS},
        "info": {"take": "t001", "subject": 3, "fps": 30.0, "objects": list(OBJECTS)},
    }


def write_take(path, take, compressed=False):
    with RecordingWriter(path, compressed_images=compressed) as w:
        w.write_take_info(int(take["stamps"][0]), take["info"])
        w.write_camera_info(int(take["stamps"][0]), take["K"], W, H)
        for i, s in enumerate(take["stamps"].tolist()):
            w.write_image(s, take["images"][i])
            w.write_odometry(s, take["vio_p"][i], take["vio_q"][i], take["vio_v"][i],
                             take["vio_w"][i])
            w.write_joint_state(s, JOINTS, take["jp"][i], take["jv"][i])
            w.write_pose(GT_ROOT, s, take["root_p"][i], take["root_q"][i])
            w.write_pose(GT_HEAD, s, take["head_p"][i], take["head_q"][i])
            for name, (p, q) in take["obj"].items():
                w.write_pose(gt_object_topic(name), s, p[i], q[i])
    return path


@pytest.fixture
def take():
    return make_take()


@pytest.fixture
def bag(tmp_path, take):
    return write_take(tmp_path / "take", take)


def check_non_image_fields(r, take):
    np.testing.assert_array_equal(r.image_stamps_ns, take["stamps"])
    assert r.image_stamps_ns.dtype == np.int64
    assert r.info == take["info"]
    assert r.camera["width"] == W and r.camera["height"] == H
    assert r.camera["frame_id"] == "head_camera"
    np.testing.assert_array_equal(r.camera["K"], take["K"])
    np.testing.assert_array_equal(r.vio_stamps_ns, take["stamps"])
    np.testing.assert_array_equal(r.vio_position, take["vio_p"])
    np.testing.assert_array_equal(r.vio_quat_wxyz, take["vio_q"])
    np.testing.assert_array_equal(r.vio_linear_velocity, take["vio_v"])
    np.testing.assert_array_equal(r.vio_angular_velocity, take["vio_w"])
    assert r.joint_names == JOINTS
    np.testing.assert_array_equal(r.gt_stamps_ns, take["stamps"])
    np.testing.assert_array_equal(r.gt_joint_position, take["jp"])
    np.testing.assert_array_equal(r.gt_joint_velocity, take["jv"])
    np.testing.assert_array_equal(r.gt_root_position, take["root_p"])
    np.testing.assert_array_equal(r.gt_root_quat_wxyz, take["root_q"])
    np.testing.assert_array_equal(r.gt_head_position, take["head_p"])
    np.testing.assert_array_equal(r.gt_head_quat_wxyz, take["head_q"])
    assert sorted(r.objects) == sorted(OBJECTS)
    for name, (p, q) in take["obj"].items():
        np.testing.assert_array_equal(r.objects[name]["stamps_ns"], take["stamps"])
        np.testing.assert_array_equal(r.objects[name]["position"], p)
        np.testing.assert_array_equal(r.objects[name]["quat_wxyz"], q)


def test_round_trip_raw(bag, take):
    r = read_recording(bag)
    assert r.path == bag
    check_non_image_fields(r, take)
    assert r.images.dtype == np.uint8 and r.images.shape == (T, H, W, 3)
    np.testing.assert_array_equal(r.images, take["images"])
    # wxyz in, wxyz out: the first quaternion is (0.9, 0.1, 0.2, 0.3) normalised.
    assert r.gt_root_quat_wxyz[0, 0] == pytest.approx(0.9 / np.linalg.norm([.9, .1, .2, .3]))
    lean = read_recording(bag, images=False)
    assert lean.images is None
    np.testing.assert_array_equal(lean.image_stamps_ns, take["stamps"])


def test_round_trip_jpeg(tmp_path, take):
    bag = write_take(tmp_path / "take", take, compressed=True)
    assert IMAGE_COMPRESSED in list_topics(bag) and IMAGE not in list_topics(bag)
    r = read_recording(bag)
    check_non_image_fields(r, take)
    assert r.images.shape == (T, H, W, 3) and r.images.dtype == np.uint8
    diff = np.abs(r.images.astype(int) - take["images"].astype(int))
    assert diff.mean() < 8, diff.mean()
    # RGB stays RGB: the per-channel means agree, which a BGR/RGB swap would break.
    np.testing.assert_allclose(r.images.mean(axis=(0, 1, 2)),
                               take["images"].mean(axis=(0, 1, 2)), atol=4)


def test_bare_mcap_file_reads_like_the_directory(bag, take):
    (mcap,) = bag.glob("*.mcap")
    assert mcap.name == "take.mcap"
    r = read_recording(mcap)
    check_non_image_fields(r, take)
    np.testing.assert_array_equal(r.images, take["images"])


def test_independent_reader_mcap_ros2_support_agrees(bag, take):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap,) = bag.glob("*.mcap")
    counts, widths, root_x, info = Counter(), [], [], None
    with mcap.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == IMAGE:
                widths.append(msg.width)
                assert msg.encoding == "rgb8"
                assert message.log_time == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            elif channel.topic == GT_ROOT:
                root_x.append(msg.pose.position.x)
                assert msg.pose.orientation.w == pytest.approx(take["root_q"][len(root_x) - 1, 0])
            elif channel.topic == TAKE_INFO:
                info = msg.data
    ours = Counter(topic for topic, _, _ in iter_messages(bag))
    assert counts == ours
    assert set(counts) == set(list_topics(bag))
    assert counts[IMAGE] == T and counts[TAKE_INFO] == 1 and counts[CAMERA_INFO] == 1
    assert widths == [W] * T
    np.testing.assert_array_equal(root_x, take["root_p"][:, 0])
    assert info == '{"fps": 30.0, "objects": ["box", "chair"], "subject": 3, "take": "t001"}'


def test_qos_take_info_transient_local_sensors_best_effort(bag):
    (mcap,) = bag.glob("*.mcap")
    for source in (bag, mcap):   # metadata.yaml, and the mcap channel metadata
        with Reader(source) as reader:
            qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        (info,) = qos[TAKE_INFO]
        assert info.durability == QosDurability.TRANSIENT_LOCAL
        assert info.reliability == QosReliability.RELIABLE and info.depth == 1
        for topic in (IMAGE, CAMERA_INFO, VIO):
            assert qos[topic][0].reliability == QosReliability.BEST_EFFORT
            assert qos[topic][0].durability == QosDurability.VOLATILE
        for topic in (GT_JOINTS, GT_ROOT, GT_HEAD, gt_object_topic("box")):
            assert qos[topic][0].reliability == QosReliability.RELIABLE
            assert qos[topic][0].durability == QosDurability.VOLATILE


def test_exception_inside_writer_leaves_nothing(tmp_path):
    p = tmp_path / "take"
    with pytest.raises(KeyError), RecordingWriter(p) as w:
        w.write_take_info(1, {"a": 1})
        assert (tmp_path / "take.partial").is_dir() and not p.exists()
        raise KeyError("crash")
    assert not p.exists() and not (tmp_path / "take.partial").exists()


def test_stale_partial_is_removed_and_existing_path_refused(tmp_path):
    p = tmp_path / "take"
    stale = tmp_path / "take.partial"
    (stale / "take").mkdir(parents=True)
    (stale / "take" / "take.mcap").write_bytes(b"half a bag")
    (stale / "junk").write_bytes(b"left by a crash")
    w = RecordingWriter(p)
    assert not (stale / "junk").exists()
    w.write_take_info(5, {"ok": True})
    assert w.close() == p
    assert not stale.exists()
    assert read_recording(p).info == {"ok": True}
    with pytest.raises(RecordingError, match=str(p)):
        RecordingWriter(p)


def test_iter_messages_filters_topics_in_stamp_order(tmp_path):
    p = tmp_path / "take"
    with RecordingWriter(p) as w:   # written out of order on purpose
        for s in (30, 10, 20):
            w.write_pose(GT_ROOT, s, [s, 0, 0], [1, 0, 0, 0])
            w.write_pose(GT_HEAD, s + 1, [s, 1, 0], [1, 0, 0, 0])
            w.write_joint_state(s, ["a"], [s], [0])
    got = list(iter_messages(p, topics=[GT_ROOT, GT_HEAD]))
    assert [t for t, _, _ in got] == [GT_ROOT, GT_HEAD] * 3
    assert [s for _, s, _ in got] == [10, 11, 20, 21, 30, 31]
    assert [v["position"][0] for _, _, v in got] == [10, 10, 20, 20, 30, 30]
    assert list(iter_messages(p, topics=["/not/there"])) == []


def test_directory_without_metadata(tmp_path):
    d = tmp_path / "not_a_bag"
    d.mkdir()
    (d / "x.mcap").write_bytes(b"")
    with pytest.raises(RecordingError, match="metadata.yaml") as err:
        read_recording(d)
    assert str(d) in str(err.value)
    with pytest.raises(RecordingError, match="does not exist"):
        list_topics(tmp_path / "nowhere")


def test_truncated_mcap(bag):
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    for source in (bag, mcap):
        with pytest.raises(RecordingError, match="expected a complete") as err:
            read_recording(source)
        assert str(source) in str(err.value)


def test_unsupported_encoding_and_message_type(tmp_path):
    store = get_typestore(Stores.ROS2_JAZZY)
    p = tmp_path / "mono"
    Time, Header = store.types["builtin_interfaces/msg/Time"], store.types["std_msgs/msg/Header"]
    Image = store.types["sensor_msgs/msg/Image"]
    Temp = store.types["sensor_msgs/msg/Temperature"]
    with Writer(p, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection(IMAGE, Image.__msgtype__, typestore=store)
        msg = Image(header=Header(stamp=Time(sec=1, nanosec=0), frame_id="head_camera"),
                    height=2, width=2, encoding="mono16", is_bigendian=0, step=4,
                    data=np.zeros(8, np.uint8))
        w.write(c, 10**9, store.serialize_cdr(msg, Image.__msgtype__))
        c = w.add_connection("/temperature", Temp.__msgtype__, typestore=store)
        msg = Temp(header=Header(stamp=Time(sec=1, nanosec=0), frame_id="x"),
                   temperature=20.0, variance=0.0)
        w.write(c, 10**9, store.serialize_cdr(msg, Temp.__msgtype__))
    with pytest.raises(RecordingError, match="mono16") as err:
        read_recording(p)
    assert "rgb8" in str(err.value) and str(p) in str(err.value)
    with pytest.raises(RecordingError, match="sensor_msgs/msg/Temperature"):
        list(iter_messages(p))


def test_write_image_validates(tmp_path):
    with RecordingWriter(tmp_path / "take") as w:
        with pytest.raises(ValueError, match="uint8.*float64"):
            w.write_image(0, np.zeros((H, W, 3)))
        with pytest.raises(ValueError, match=r"3 RGB channels.*\(24, 32, 4\)"):
            w.write_image(0, np.zeros((H, W, 4), np.uint8))
        with pytest.raises(ValueError, match="shape \\(4,\\)"):
            w.write_pose(GT_ROOT, 0, [0, 0, 0], [1, 0, 0])
        with pytest.raises(ValueError, match="integer"):
            w.write_pose(GT_ROOT, 1.5, [0, 0, 0], [1, 0, 0, 0])


def test_joint_state_with_empty_effort(tmp_path):
    p = tmp_path / "take"
    with RecordingWriter(p) as w:
        w.write_joint_state(7, ["a", "b"], [0.5, -0.5], [1.0, 2.0])
    ((topic, stamp, value),) = list(iter_messages(p))
    assert (topic, stamp, value["names"]) == (GT_JOINTS, 7, ["a", "b"])
    np.testing.assert_array_equal(value["position"], [0.5, -0.5])
    np.testing.assert_array_equal(value["velocity"], [1.0, 2.0])
    r = read_recording(p)
    assert r.gt_joint_position.shape == (1, 2) and r.gt_root_position.shape == (0, 3)
    assert r.images.shape[0] == 0 and r.camera is None and r.info == {} and r.objects == {}


def test_gt_object_topic():
    assert gt_object_topic("box") == "/gt/objects/box/pose"
    with pytest.raises(ValueError, match="found 'a/b'"):
        gt_object_topic("a/b")
    assert rec.IMAGE == "/camera/image_raw"


def test_fast_dds_bytes_are_written_as_they_came_and_read_back(tmp_path):
    """A JointState without efforts, serialized by rclpy's middleware (the bytes a
    subscriber takes off the wire), carries bytes past its end that rosbags alone refuses;
    written as they came, it reads back, and so does a type without a header."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import Marker, MarkerArray

    js = JointState(name=["a", "b"], position=[0.5, -0.5])
    js.header.stamp.sec, js.header.stamp.nanosec = 3, 250
    raw = serialize_message(js)
    with pytest.raises(Exception, match="size mismatch"):
        rec._typestore().deserialize_cdr(raw, rec.JOINT_STATE_MSG)
    assert rec.has_header(rec.JOINT_STATE_MSG)
    assert not rec.has_header("visualization_msgs/msg/MarkerArray")
    assert rec.cdr_header_stamp(raw) == 3 * 10**9 + 250
    p = tmp_path / "take"
    markers = serialize_message(MarkerArray(markers=[Marker(id=4)]))
    with RecordingWriter(p) as w:
        w.write_serialized(GT_JOINTS, rec.JOINT_STATE_MSG, raw, rec.cdr_header_stamp(raw))
        w.write_serialized("/ego/pose/skeleton", "visualization_msgs/msg/MarkerArray",
                           markers, 5)
        with pytest.raises(ValueError, match="expected CDR bytes"):
            w.write_serialized(GT_JOINTS, rec.JOINT_STATE_MSG, b"\x07\x07" + raw[2:], 6)
    ((topic, stamp, value),) = list(iter_messages(p, [GT_JOINTS]))
    assert (topic, stamp, value["names"]) == (GT_JOINTS, 3 * 10**9 + 250, ["a", "b"])
    np.testing.assert_array_equal(value["position"], [0.5, -0.5])
    with rec.open_reader(p) as reader:
        (conn,) = [c for c in reader.connections if c.topic == "/ego/pose/skeleton"]
        ((_, log_ns, data),) = list(reader.messages(connections=[conn]))
    assert log_ns == 5 and rec.deserialize(data, conn.msgtype).markers[0].id == 4


def test_more_than_padding_past_the_end_is_refused():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    raw = serialize_message(JointState(name=["a"], position=[1.0]))
    assert rec.deserialize(raw, rec.JOINT_STATE_MSG).name == ["a"]
    with pytest.raises(Exception, match="bytes past its end, expected at most 16"):
        rec.deserialize(raw + bytes(24), rec.JOINT_STATE_MSG)
