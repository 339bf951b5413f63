"""Messages without ROS: the rosbags typestore for ROS 2 Jazzy, building messages from numpy
(quaternions w x y z here, x y z w in geometry_msgs: converted here and nowhere else), and CDR
bytes (header stamps read and rewritten in place, Fast DDS's trailing bytes accepted), and
messages decoded back to numpy (decode_message), each failure a RecordingError."""

from __future__ import annotations

import json
import operator
from functools import lru_cache
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from ego_pose_ros.recording.topics import (_MAX_STAMP_NS, CAMERA_INFO_MSG, COMPRESSED_FORMATS,
                                           COMPRESSED_IMAGE_MSG, IMAGE_MSG, JOINT_STATE_MSG,
                                           ODOMETRY_MSG, POSE_STAMPED_MSG, RAW_ENCODINGS,
                                           STRING_MSG, SUPPORTED_MSGTYPES, TAKE_INFO,
                                           RecordingError)


@lru_cache(maxsize=1)
def _typestore():
    """The ROS 2 Jazzy typestore (built on first use, not at import)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _msg(msgtype: str, **fields):
    """An instance of the typestore's class for ``msgtype``."""
    return _typestore().types[msgtype](**fields)


def _time(stamp_ns: int):
    sec, nanosec = divmod(stamp_ns, 10**9)
    return _msg("builtin_interfaces/msg/Time", sec=int(sec), nanosec=int(nanosec))


def _header(stamp_ns: int, frame_id: str):
    if not isinstance(frame_id, str) or not frame_id:
        raise ValueError(f"frame_id must be a non-empty string; found {frame_id!r}")
    return _msg("std_msgs/msg/Header", stamp=_time(stamp_ns), frame_id=frame_id)


def _stamp_of(header) -> int:
    return int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)


def _check_stamp(stamp_ns) -> int:
    try:
        stamp = operator.index(stamp_ns)
    except TypeError:
        raise ValueError(f"stamp_ns must be an integer number of nanoseconds; found "
                         f"{type(stamp_ns).__name__} {stamp_ns!r}") from None
    if not 0 <= stamp <= _MAX_STAMP_NS:
        raise ValueError(f"stamp_ns must be in [0, {_MAX_STAMP_NS}] (int32 seconds); "
                         f"found {stamp}")
    return stamp


def _vector(value, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be numeric with shape {shape}; found "
                         f"{type(value).__name__}") from None
    if arr.shape != shape:
        raise ValueError(f"{what} must have shape {shape}; found shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite; found {arr.tolist()}")
    return arr


def _quaternion_msg(quat_wxyz) -> Any:
    q = _vector(quat_wxyz, (4,), "quat_wxyz")
    if np.linalg.norm(q) < 1e-9:
        raise ValueError(f"quat_wxyz must be a non-zero quaternion (w, x, y, z); found "
                         f"{q.tolist()}")
    return _msg("geometry_msgs/msg/Quaternion", x=float(q[1]), y=float(q[2]), z=float(q[3]),
                w=float(q[0]))


def _point_msg(position) -> Any:
    p = _vector(position, (3,), "position")
    return _msg("geometry_msgs/msg/Point", x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _vector3_msg(value, what: str) -> Any:
    v = _vector(value, (3,), what)
    return _msg("geometry_msgs/msg/Vector3", x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _covariance(value, what: str) -> np.ndarray:
    if value is None:
        return np.zeros(36, dtype=np.float64)
    return _vector(value, (6, 6), what).reshape(36).copy()


def _check_rgb(rgb) -> np.ndarray:
    if not isinstance(rgb, np.ndarray):
        raise ValueError(f"image must be a numpy array (H, W, 3) uint8 RGB; found "
                         f"{type(rgb).__name__}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"image must have dtype uint8 (RGB, 0..255); found dtype {rgb.dtype}")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] == 0 or rgb.shape[1] == 0:
        raise ValueError(f"image must have shape (H, W, 3) with 3 RGB channels; found shape "
                         f"{rgb.shape}")
    return np.ascontiguousarray(rgb)


def _quat_wxyz(q) -> np.ndarray:
    return np.array([q.w, q.x, q.y, q.z], dtype=np.float64)


def _xyz(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=np.float64)


def cdr_header_stamp(raw) -> int:
    """The header stamp of a CDR message whose first field is a std_msgs/Header."""
    little = bytes(raw[1:2]) == b"\x01"
    order = "little" if little else "big"
    sec = int.from_bytes(bytes(raw[4:8]), order, signed=True)
    nanosec = int.from_bytes(bytes(raw[8:12]), order)
    return sec * 10**9 + nanosec


def with_header_stamp(raw, stamp_ns: int) -> bytes:
    """The CDR bytes of a message whose first field is a std_msgs/Header, its stamp set to
    ``stamp_ns`` (the rest unchanged)."""
    little = bytes(raw[1:2]) == b"\x01"
    order = "little" if little else "big"
    sec, nanosec = divmod(int(stamp_ns), 10**9)
    if not -2**31 <= sec < 2**31:
        raise ValueError(f"stamp {stamp_ns} ns does not fit a builtin_interfaces/Time")
    data = bytearray(raw)
    data[4:8] = sec.to_bytes(4, order, signed=True)
    data[8:12] = nanosec.to_bytes(4, order)
    return bytes(data)


@lru_cache(maxsize=None)
def has_header(msgtype: str) -> bool:
    """Whether ``msgtype``'s first field is a std_msgs/Header (so :func:`cdr_header_stamp`
    applies to its CDR bytes)."""
    fields = _typestore().fielddefs[msgtype][1]
    return bool(fields) and fields[0][0] == "header" \
        and fields[0][1][1:] == ("std_msgs/msg/Header",)


# Fast DDS sends a message that ends in empty sequences (a JointState without efforts) with
# up to 12 bytes past its end (measured); rosbags' strict reader refuses more than 3.
FAST_DDS_TRAILING_BYTES = 16


def deserialize(raw, msgtype: str):
    """rosbags' CDR deserializer, also accepting the few bytes past the end that Fast DDS
    leaves in some messages (recordings of the bytes as they came off the wire carry them)."""
    store = _typestore()
    try:
        return store.deserialize_cdr(raw, msgtype)
    except SerdeError as exc:
        if "size mismatch" not in str(exc):
            raise
        msgdef = store.get_msgdef(msgtype)
        func = msgdef.deserialize_cdr_le if bytes(raw[1:2]) == b"\x01" \
            else msgdef.deserialize_cdr_be
        message, pos = func(raw[4:], 0, msgdef.cls, store)
        if len(raw) - 4 - pos > FAST_DDS_TRAILING_BYTES:
            raise SerdeError(f"CDR message size mismatch for {msgtype!r}: "
                             f"{len(raw) - 4 - pos} bytes past its end, expected at most "
                             f"{FAST_DDS_TRAILING_BYTES}") from exc
        return message


def _decode_image(msg, path: Path, topic: str) -> np.ndarray:
    enc = msg.encoding
    if enc not in RAW_ENCODINGS:
        raise RecordingError(f"{path}: image on {topic} has encoding {enc!r}; supported "
                             f"encodings are {', '.join(RAW_ENCODINGS)}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < 3 * w or data.size < h * step:
        raise RecordingError(f"{path}: {enc} image on {topic} of {w}x{h} needs step >= {3 * w} "
                             f"and {h * max(step, 3 * w)} bytes; found step {step} and "
                             f"{data.size} bytes")
    img = data[:h * step].reshape(h, step)[:, :3 * w].reshape(h, w, 3)
    return np.ascontiguousarray(img[:, :, ::-1] if enc == "bgr8" else img)


def _decode_compressed(msg, path: Path, topic: str) -> np.ndarray:
    fmt = msg.format.lower()
    if not any(f in fmt for f in COMPRESSED_FORMATS) and "jpg" not in fmt:
        raise RecordingError(f"{path}: compressed image on {topic} has format {msg.format!r}; "
                             f"supported formats are {', '.join(COMPRESSED_FORMATS)}")
    bgr = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3:
        raise RecordingError(f"{path}: compressed image on {topic} (format {msg.format!r}) "
                             f"could not be decoded into a 3-channel image")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def decode_message(msgtype: str, msg, path: Path, topic: str, log_ns: int):
    """(stamp_ns, value) of one deserialized message."""
    if msgtype == IMAGE_MSG:
        return _stamp_of(msg.header), _decode_image(msg, path, topic)
    if msgtype == COMPRESSED_IMAGE_MSG:
        return _stamp_of(msg.header), _decode_compressed(msg, path, topic)
    if msgtype == CAMERA_INFO_MSG:
        return _stamp_of(msg.header), {
            "K": np.asarray(msg.k, dtype=np.float64).reshape(3, 3).copy(),
            "width": int(msg.width), "height": int(msg.height),
            "frame_id": msg.header.frame_id}
    if msgtype == ODOMETRY_MSG:
        return _stamp_of(msg.header), {
            "position": _xyz(msg.pose.pose.position),
            "quat_wxyz": _quat_wxyz(msg.pose.pose.orientation),
            "linear_velocity": _xyz(msg.twist.twist.linear),
            "angular_velocity": _xyz(msg.twist.twist.angular),
            "frame_id": msg.header.frame_id, "child_frame_id": msg.child_frame_id}
    if msgtype == JOINT_STATE_MSG:
        return _stamp_of(msg.header), {
            "names": list(msg.name),
            "position": np.asarray(msg.position, dtype=np.float64).copy(),
            "velocity": np.asarray(msg.velocity, dtype=np.float64).copy()}
    if msgtype == POSE_STAMPED_MSG:
        return _stamp_of(msg.header), {
            "position": _xyz(msg.pose.position), "quat_wxyz": _quat_wxyz(msg.pose.orientation),
            "frame_id": msg.header.frame_id}
    if msgtype == STRING_MSG:
        if topic != TAKE_INFO:
            return log_ns, msg.data
        try:
            return log_ns, json.loads(msg.data)
        except json.JSONDecodeError as exc:
            raise RecordingError(f"{path}: {TAKE_INFO} should hold JSON; found "
                                 f"{msg.data[:60]!r} ({exc})") from None
    raise RecordingError(f"{path}: topic {topic} has message type {msgtype}; expected one of "
                         f"{', '.join(SUPPORTED_MSGTYPES)}")
