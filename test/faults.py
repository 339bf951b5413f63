"""Faulty copies of a sample recording, for the fault tests (written with rosbags)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
IMAGE_TOPICS = ("/camera/image_raw", "/camera/image_raw/compressed")


def copy_recording(src: Path, dst: Path, edit, storage=StoragePlugin.MCAP) -> Path:
    """Copy ``src`` to the new recording ``dst``; ``edit(topic, msgtype, stamp, raw, index)``
    returns a list of (stamp, raw) or (topic, msgtype, stamp, raw) to write instead (empty:
    drop), per message; ``index`` is the message's number on its topic."""
    counts: dict[str, int] = {}
    with Reader(src) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        writer = Writer(dst, version=8, storage_plugin=storage)
        writer.open()
        conns = {}
        for c, stamp, raw in reader.messages():
            k = counts.get(c.topic, 0)
            counts[c.topic] = k + 1
            for out in edit(c.topic, c.msgtype, stamp, bytes(raw), k):
                topic, msgtype, s, data = out if len(out) == 4 else (c.topic, c.msgtype, *out)
                if topic not in conns:
                    conns[topic] = writer.add_connection(
                        topic, msgtype, typestore=TS, offered_qos_profiles=qos.get(topic, []))
                writer.write(conns[topic], s, data)
        writer.close()
    return dst


def as_sqlite3(src: Path, dst: Path) -> Path:
    """The same recording in rosbag2's sqlite3 storage."""
    return copy_recording(src, dst, lambda t, m, s, r, k: [(s, r)], StoragePlugin.SQLITE3)


def without_objects(src: Path, dst: Path) -> Path:
    def edit(topic, msgtype, stamp, raw, k):
        if topic.startswith("/gt/objects/"):
            return []
        if topic == "/take/info":
            import json
            msg = TS.deserialize_cdr(raw, msgtype)
            info = json.loads(msg.data)
            info["objects"] = []
            msg = TS.types[msgtype](data=json.dumps(info))
            return [(stamp, bytes(TS.serialize_cdr(msg, msgtype)))]
        return [(stamp, raw)]
    return copy_recording(src, dst, edit)


def nan_vio(src: Path, dst: Path, every: int = 7) -> Path:
    def edit(topic, msgtype, stamp, raw, k):
        if topic == "/vio/odometry" and k % every == 3:
            msg = TS.deserialize_cdr(raw, msgtype)
            msg.pose.pose.position.x = float("nan")
            msg.twist.twist.linear.y = float("inf")
            return [(stamp, bytes(TS.serialize_cdr(msg, msgtype)))]
        return [(stamp, raw)]
    return copy_recording(src, dst, edit)


def dropped_frames(src: Path, dst: Path, every: int = 10) -> Path:
    """Every ``every``-th image is missing (the other topics are all there)."""
    def edit(topic, msgtype, stamp, raw, k):
        return [] if topic in IMAGE_TOPICS and k % every == 5 else [(stamp, raw)]
    return copy_recording(src, dst, edit)


def bad_stamps(src: Path, dst: Path) -> Path:
    """Images 20 and 40 come again (duplicates), image 60 is stamped 10 frames in the past."""
    def edit(topic, msgtype, stamp, raw, k):
        if topic not in IMAGE_TOPICS:
            return [(stamp, raw)]
        if k in (20, 40):
            return [(stamp, raw), (stamp + 1, raw)]
        if k == 60:
            msg = TS.deserialize_cdr(raw, msgtype)
            msg.header.stamp.nanosec = (msg.header.stamp.nanosec - 333_333_330) % 1_000_000_000
            if msg.header.stamp.nanosec > 600_000_000:
                msg.header.stamp.sec -= 1
            return [(stamp, bytes(TS.serialize_cdr(msg, msgtype)))]
        return [(stamp, raw)]
    return copy_recording(src, dst, edit)


def mono16_images(src: Path, dst: Path) -> Path:
    """Every image replaced by a raw 16-bit image (an encoding the camera node does not read)."""
    def edit(topic, msgtype, stamp, raw, k):
        if topic != "/camera/image_raw/compressed":
            return [(stamp, raw)]
        src_msg = TS.deserialize_cdr(raw, msgtype)
        img = TS.types["sensor_msgs/msg/Image"](
            header=src_msg.header, height=120, width=160, encoding="mono16", is_bigendian=0,
            step=320, data=np.zeros(120 * 320, np.uint8))
        return [("/camera/image_raw", "sensor_msgs/msg/Image", stamp,
                 bytes(TS.serialize_cdr(img, "sensor_msgs/msg/Image")))]
    return copy_recording(src, dst, edit)


def truncated(src: Path, dst: Path) -> Path:
    copy_recording(src, dst, lambda t, m, s, r, k: [(s, r)])
    (mcap,) = dst.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    return dst


def as_live(src: Path, dst: Path) -> Path:
    """What a live headset publishes: the camera and VIO only (no /take/info, no /gt/*)."""
    def edit(topic, msgtype, stamp, raw, k):
        return [] if topic == "/take/info" or topic.startswith("/gt/") else [(stamp, raw)]
    return copy_recording(src, dst, edit)


def swapped_types(src: Path, dst: Path) -> Path:
    """The camera's images recorded on /vio/odometry, and VIO on /camera/image_raw/compressed:
    each topic holds another type than its name promises."""
    swap = {"/vio/odometry": "/camera/image_raw/compressed",
            "/camera/image_raw/compressed": "/vio/odometry"}

    def edit(topic, msgtype, stamp, raw, k):
        return [(swap.get(topic, topic), msgtype, stamp, raw)]
    return copy_recording(src, dst, edit)
