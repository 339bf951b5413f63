"""Recordings of takes: rosbag2 bags in mcap storage, written and read without a ROS install.

Messages are built and (de)serialized with the ``rosbags`` typestore for ROS 2 Jazzy, so this
module imports neither rclpy nor any ROS message package. Conventions:

* stamps are integer nanoseconds (``stamp_ns``); a message's log time in the bag equals its
  header stamp;
* quaternions in numpy arrays are MuJoCo order (w, x, y, z); ``geometry_msgs/Quaternion`` is
  (x, y, z, w), and the conversion happens here and nowhere else;
* frames: ``world`` (z up, metres) and the camera ``head_camera`` (ROS optical: x right,
  y down, z forward).

Writing is atomic: the bag is built under ``<name>.partial`` next to the final path and moved
to the final path only by :meth:`RecordingWriter.close`. Reading streams message by message
(:func:`iter_messages`); :func:`read_recording` gathers a whole take into numpy arrays.
"""

from __future__ import annotations

import json
import operator
import re
import shutil
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

IMAGE = "/camera/image_raw"
IMAGE_COMPRESSED = "/camera/image_raw/compressed"
CAMERA_INFO = "/camera/camera_info"
VIO = "/vio/odometry"
GT_JOINTS = "/gt/joint_states"
GT_ROOT = "/gt/root"
GT_HEAD = "/gt/head"
TAKE_INFO = "/take/info"
GT_OBJECTS_PREFIX = "/gt/objects/"

WORLD_FRAME = "world"
CAMERA_FRAME = "head_camera"

IMAGE_MSG = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE_MSG = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO_MSG = "sensor_msgs/msg/CameraInfo"
ODOMETRY_MSG = "nav_msgs/msg/Odometry"
JOINT_STATE_MSG = "sensor_msgs/msg/JointState"
POSE_STAMPED_MSG = "geometry_msgs/msg/PoseStamped"
STRING_MSG = "std_msgs/msg/String"

SUPPORTED_MSGTYPES = (IMAGE_MSG, COMPRESSED_IMAGE_MSG, CAMERA_INFO_MSG, ODOMETRY_MSG,
                      JOINT_STATE_MSG, POSE_STAMPED_MSG, STRING_MSG)
# the type each topic the package reads must carry (the objects' poses: POSE_STAMPED_MSG)
TOPIC_TYPES = {IMAGE: IMAGE_MSG, IMAGE_COMPRESSED: COMPRESSED_IMAGE_MSG,
               CAMERA_INFO: CAMERA_INFO_MSG, VIO: ODOMETRY_MSG, GT_JOINTS: JOINT_STATE_MSG,
               GT_ROOT: POSE_STAMPED_MSG, GT_HEAD: POSE_STAMPED_MSG, TAKE_INFO: STRING_MSG}
RAW_ENCODINGS = ("rgb8", "bgr8")
COMPRESSED_FORMATS = ("jpeg", "png")

# rosbag2 metadata version 8 is the one ROS 2 Jazzy's rosbag2 writes (9 is Kilted's).
BAG_VERSION = 8
PARTIAL_SUFFIX = ".partial"

_OBJECT_TOPIC = re.compile(r"^/gt/objects/(?P<name>[A-Za-z_][A-Za-z0-9_]*)/pose$")
_OBJECT_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_MAX_STAMP_NS = (2**31 - 1) * 10**9 + 999_999_999   # builtin_interfaces/Time has int32 sec
# rmw's "infinite" duration as rosbag2 records it in offered_qos_profiles.
_INFINITE = (9223372036, 854775807)


class RecordingError(ValueError):
    """A recording that cannot be read or written, with the path and what was expected."""


def gt_object_topic(name: str) -> str:
    """The ground-truth pose topic of the object ``name``: ``/gt/objects/<name>/pose``."""
    if not isinstance(name, str) or not _OBJECT_NAME.match(name):
        raise ValueError(f"object name must be a ROS name token (letters, digits, '_', not "
                         f"starting with a digit); found {name!r}")
    return f"{GT_OBJECTS_PREFIX}{name}/pose"


# --------------------------------------------------------------------------- rosbags access

@lru_cache(maxsize=1)
def _typestore():
    """The ROS 2 Jazzy typestore (built on first use, not at import)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _msg(msgtype: str, **fields):
    """An instance of the typestore's class for ``msgtype``."""
    return _typestore().types[msgtype](**fields)


def _qos(reliable: bool, transient_local: bool, depth: int):
    """One offered QoS profile, as rosbag2 records a publisher's QoS."""
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    infinite = QosTime(*_INFINITE)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                    else QosDurability.VOLATILE),
        deadline=infinite,
        lifespan=infinite,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=infinite,
        avoid_ros_namespace_conventions=False,
    )


def _qos_for_topic(topic: str) -> list:
    """Sensor topics: sensor-data QoS (best effort, volatile, depth 5); take info: reliable,
    transient local, depth 1 (latched); everything else (ground truth): reliable, volatile."""
    if topic in (IMAGE, IMAGE_COMPRESSED, CAMERA_INFO, VIO):
        return [_qos(reliable=False, transient_local=False, depth=5)]
    if topic == TAKE_INFO:
        return [_qos(reliable=True, transient_local=True, depth=1)]
    return [_qos(reliable=True, transient_local=False, depth=10)]


def _time(stamp_ns: int):
    sec, nanosec = divmod(stamp_ns, 10**9)
    return _msg("builtin_interfaces/msg/Time", sec=int(sec), nanosec=int(nanosec))


def _header(stamp_ns: int, frame_id: str):
    if not isinstance(frame_id, str) or not frame_id:
        raise ValueError(f"frame_id must be a non-empty string; found {frame_id!r}")
    return _msg("std_msgs/msg/Header", stamp=_time(stamp_ns), frame_id=frame_id)


def _stamp_of(header) -> int:
    return int(header.stamp.sec) * 10**9 + int(header.stamp.nanosec)


# --------------------------------------------------------------------------- validation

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


# --------------------------------------------------------------------------- writer

class RecordingWriter:
    """Writes one take as a rosbag2 bag (mcap storage) at ``path``, atomically.

    The bag is built in the sibling directory ``path.name + ".partial"`` (as
    ``<name>.partial/<name>/``, so the files inside carry the final name) and
    :meth:`close` moves it to ``path``; a crash leaves nothing under the final name, and a
    stale ``.partial`` left by one is removed by the next writer. Use as a context manager:
    a normal exit closes, an exception aborts (deleting the partial bag) and propagates.
    Connections are created on the first write to each topic.
    """

    def __init__(self, path: str | Path, compressed_images: bool = False,
                 jpeg_quality: int = 90):
        """Start a recording that will appear at ``path`` when closed."""
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        self.partial = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, int) \
                or not 1 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be an integer in 1..100; found "
                             f"{jpeg_quality!r}")
        self.compressed_images = bool(compressed_images)
        self.jpeg_quality = jpeg_quality
        if self.path.exists() or self.path.is_symlink():
            raise RecordingError(f"{self.path}: a recording is only ever written to a new "
                                 f"path, and this one exists already")
        if self.partial.is_dir() and not self.partial.is_symlink():
            shutil.rmtree(self.partial)
        elif self.partial.exists() or self.partial.is_symlink():
            self.partial.unlink()
        self.partial.mkdir(parents=True)
        self._staged = self.partial / self.path.name
        self._connections: dict[str, Any] = {}
        self._state = "open"
        try:
            self._writer = Writer(self._staged, version=BAG_VERSION,
                                  storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
        except (WriterError, OSError) as exc:
            shutil.rmtree(self.partial, ignore_errors=True)
            raise RecordingError(f"{self.path}: cannot start the recording in "
                                 f"{self.partial}: {exc}") from exc

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def close(self) -> Path:
        """Finish the bag, move it from ``.partial`` to the final path and return that path."""
        if self._state == "closed":
            return self.path
        if self._state == "aborted":
            raise RecordingError(f"{self.path}: the recording was aborted and cannot be closed")
        try:
            self._writer.close()
        except Exception as exc:
            self.abort()
            raise RecordingError(f"{self.path}: finishing the bag failed, recording "
                                 f"discarded: {exc}") from exc
        self._state = "closed"
        if self.path.exists() or self.path.is_symlink():
            raise RecordingError(f"{self.path}: appeared while recording; the finished bag "
                                 f"was left at {self._staged}")
        self._staged.rename(self.path)
        self.partial.rmdir()
        return self.path

    def abort(self) -> None:
        """Stop writing and delete the partial bag; the final path is never created."""
        if self._state == "open":
            self._state = "aborted"
            try:
                self._writer.abort()
            finally:
                shutil.rmtree(self.partial, ignore_errors=True)

    # -- writing

    def _write(self, topic: str, msgtype: str, message, stamp_ns: int) -> None:
        """Serialize ``message`` and write it on ``topic`` with log time ``stamp_ns``."""
        self._write_cdr(topic, msgtype, lambda: _typestore().serialize_cdr(message, msgtype),
                        stamp_ns)

    def _write_cdr(self, topic: str, msgtype: str, serialize, stamp_ns: int) -> None:
        """Write the CDR bytes that ``serialize()`` returns on ``topic`` with log time
        ``stamp_ns`` (called once the topic and its connection are checked)."""
        from rosbags.rosbag2 import WriterError

        if self._state != "open":
            raise RecordingError(f"{self.path}: cannot write to {topic}, the recording is "
                                 f"{self._state}")
        if not isinstance(topic, str) or not topic.startswith("/"):
            raise ValueError(f"topic must be an absolute ROS topic name; found {topic!r}")
        try:
            conn = self._connections.get(topic)
            if conn is None:
                conn = self._writer.add_connection(topic, msgtype, typestore=_typestore(),
                                                   offered_qos_profiles=_qos_for_topic(topic))
                self._connections[topic] = conn
            elif conn.msgtype != msgtype:
                raise RecordingError(f"{self.path}: topic {topic} carries {conn.msgtype}; "
                                     f"cannot also write a {msgtype} on it")
            self._writer.write(conn, stamp_ns, serialize())
        except (WriterError, OSError) as exc:
            raise RecordingError(f"{self.path}: writing {msgtype} on {topic} failed: "
                                 f"{exc}") from exc

    def write_serialized(self, topic: str, msgtype: str, data: bytes, stamp_ns: int) -> None:
        """Write a message as the CDR bytes it came in (as ``ros2 bag record`` does): no
        deserialization, so any type of the Jazzy typestore can be written. The bytes are
        only checked for a CDR encapsulation header."""
        if len(data) < 4 or bytes(data[:2]) not in (b"\x00\x00", b"\x00\x01"):
            raise ValueError(f"{topic}: expected CDR bytes (a 4-byte encapsulation header, "
                             f"plain CDR), found {bytes(data[:4])!r} in {len(data)} bytes")
        self._write_cdr(topic, msgtype, lambda: data, _check_stamp(stamp_ns))

    def write_message(self, topic: str, msgtype: str, message, stamp_ns: int) -> None:
        """Write a rosbags message object (of ``msgtype``, e.g. 'sensor_msgs/msg/Image')."""
        self._write(topic, msgtype, message, _check_stamp(stamp_ns))

    def write_take_info(self, stamp_ns: int, info: dict) -> None:
        """The take's description as JSON (sorted keys) in a std_msgs/String on TAKE_INFO."""
        stamp = _check_stamp(stamp_ns)
        if not isinstance(info, dict):
            raise ValueError(f"take info must be a dict; found {type(info).__name__}")
        try:
            text = json.dumps(info, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"take info must be JSON-serializable: {exc}") from None
        self._write(TAKE_INFO, STRING_MSG, _msg(STRING_MSG, data=text), stamp)

    def write_camera_info(self, stamp_ns: int, K: np.ndarray, width: int, height: int,
                          frame_id: str = CAMERA_FRAME) -> None:
        """Pinhole intrinsics ``K`` (3x3) as sensor_msgs/CameraInfo (plumb_bob, no distortion,
        r = identity, p = [K | 0]) on CAMERA_INFO."""
        stamp = _check_stamp(stamp_ns)
        k = _vector(K, (3, 3), "K")
        for what, value in (("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                    or not 0 < value < 2**32:
                raise ValueError(f"{what} must be a positive integer; found {value!r}")
        p = np.zeros((3, 4), dtype=np.float64)
        p[:, :3] = k
        roi = _msg("sensor_msgs/msg/RegionOfInterest", x_offset=0, y_offset=0, height=0,
                   width=0, do_rectify=False)
        message = _msg(CAMERA_INFO_MSG, header=_header(stamp, frame_id), height=int(height),
                       width=int(width), distortion_model="plumb_bob",
                       d=np.zeros(5, dtype=np.float64), k=k.reshape(9).copy(),
                       r=np.eye(3, dtype=np.float64).reshape(9), p=p.reshape(12),
                       binning_x=0, binning_y=0, roi=roi)
        self._write(CAMERA_INFO, CAMERA_INFO_MSG, message, stamp)

    def write_image(self, stamp_ns: int, rgb: np.ndarray, frame_id: str = CAMERA_FRAME) -> None:
        """An (H, W, 3) uint8 RGB image: sensor_msgs/Image "rgb8" on IMAGE, or with
        ``compressed_images`` a sensor_msgs/CompressedImage "jpeg" on IMAGE_COMPRESSED."""
        stamp = _check_stamp(stamp_ns)
        rgb = _check_rgb(rgb)
        header = _header(stamp, frame_id)
        if self.compressed_images:
            import cv2

            ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]),
                                   [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            if not ok:
                raise RecordingError(f"{self.path}: OpenCV could not encode a {rgb.shape} "
                                     f"image as JPEG")
            message = _msg(COMPRESSED_IMAGE_MSG, header=header, format="jpeg",
                           data=np.asarray(buf, dtype=np.uint8).reshape(-1))
            self._write(IMAGE_COMPRESSED, COMPRESSED_IMAGE_MSG, message, stamp)
        else:
            h, w, _ = rgb.shape
            message = _msg(IMAGE_MSG, header=header, height=h, width=w, encoding="rgb8",
                           is_bigendian=0, step=3 * w, data=rgb.reshape(-1))
            self._write(IMAGE, IMAGE_MSG, message, stamp)

    def write_odometry(self, stamp_ns: int, position, quat_wxyz, linear_velocity,
                       angular_velocity, frame_id: str = WORLD_FRAME,
                       child_frame_id: str = CAMERA_FRAME, pose_covariance=None,
                       twist_covariance=None) -> None:
        """A VIO sample as nav_msgs/Odometry on VIO: the pose of ``child_frame_id`` in
        ``frame_id``; the velocities are stored as given (nav_msgs expresses the twist in
        ``child_frame_id``). Covariances are 6x6, zeros when None."""
        stamp = _check_stamp(stamp_ns)
        if not isinstance(child_frame_id, str) or not child_frame_id:
            raise ValueError(f"child_frame_id must be a non-empty string; found "
                             f"{child_frame_id!r}")
        pose = _msg("geometry_msgs/msg/Pose", position=_point_msg(position),
                    orientation=_quaternion_msg(quat_wxyz))
        twist = _msg("geometry_msgs/msg/Twist",
                     linear=_vector3_msg(linear_velocity, "linear_velocity"),
                     angular=_vector3_msg(angular_velocity, "angular_velocity"))
        message = _msg(
            ODOMETRY_MSG, header=_header(stamp, frame_id), child_frame_id=child_frame_id,
            pose=_msg("geometry_msgs/msg/PoseWithCovariance", pose=pose,
                      covariance=_covariance(pose_covariance, "pose_covariance")),
            twist=_msg("geometry_msgs/msg/TwistWithCovariance", twist=twist,
                       covariance=_covariance(twist_covariance, "twist_covariance")))
        self._write(VIO, ODOMETRY_MSG, message, stamp)

    def write_joint_state(self, stamp_ns: int, names: list[str], positions, velocities,
                          topic: str = GT_JOINTS) -> None:
        """Joint positions and velocities as sensor_msgs/JointState (effort empty)."""
        stamp = _check_stamp(stamp_ns)
        if isinstance(names, str) or not all(isinstance(n, str) and n for n in names):
            raise ValueError(f"names must be a list of non-empty strings; found {names!r}")
        names = list(names)
        pos = _vector(positions, (len(names),), "positions")
        vel = _vector(velocities, (len(names),), "velocities")
        message = _msg(JOINT_STATE_MSG, header=_header(stamp, WORLD_FRAME), name=names,
                       position=pos, velocity=vel, effort=np.zeros(0, dtype=np.float64))
        self._write(topic, JOINT_STATE_MSG, message, stamp)

    def write_pose(self, topic: str, stamp_ns: int, position, quat_wxyz,
                   frame_id: str = WORLD_FRAME) -> None:
        """A pose in ``frame_id`` as geometry_msgs/PoseStamped on ``topic``."""
        stamp = _check_stamp(stamp_ns)
        pose = _msg("geometry_msgs/msg/Pose", position=_point_msg(position),
                    orientation=_quaternion_msg(quat_wxyz))
        message = _msg(POSE_STAMPED_MSG, header=_header(stamp, frame_id), pose=pose)
        self._write(topic, POSE_STAMPED_MSG, message, stamp)


# --------------------------------------------------------------------------- reader

def _read_error(path: Path, exc: BaseException) -> RecordingError:
    return RecordingError(
        f"{path}: cannot read the recording ({type(exc).__name__}: {exc}); expected a complete "
        f"rosbag2 recording in mcap storage (was it truncated, or its writer killed?)")


@contextmanager
def open_reader(path: Path):
    """An open rosbags Reader on ``path``, with every failure as a RecordingError."""
    from rosbags.rosbag2 import Reader

    if not path.exists():
        raise RecordingError(f"{path}: does not exist; expected a rosbag2 directory "
                             f"(with metadata.yaml) or an .mcap file")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        found = sorted(p.name for p in path.iterdir())[:5]
        raise RecordingError(f"{path}: is a directory without metadata.yaml; expected a "
                             f"rosbag2 directory (it holds {found or 'nothing'})")
    if path.is_file() and path.suffix != ".mcap":
        raise RecordingError(f"{path}: is a {path.suffix or 'suffix-less'} file; expected a "
                             f"rosbag2 directory or an .mcap file")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:
        raise _read_error(path, exc) from exc
    try:
        yield reader
    finally:
        try:
            reader.close()
        except Exception:   # closing a reader that already failed must not mask that failure
            pass


def expected_type(topic: str) -> str | None:
    """The message type the package expects on ``topic`` (None: a topic it does not read)."""
    if topic.startswith(GT_OBJECTS_PREFIX):
        return POSE_STAMPED_MSG
    return TOPIC_TYPES.get(topic)


def check_complete(path: str | Path) -> int:
    """Read every message of the recording once, without decoding, and return how many it
    holds; a RecordingError says where a damaged recording stops being readable (so that a
    player refuses it before it has played anything, rather than stopping half-way), or which
    topic holds another message type than the package reads there."""
    path = Path(path)
    count, last = 0, None
    with open_reader(path) as reader:
        wrong = [f"{c.topic} holds {c.msgtype}, expected {expected_type(c.topic)}"
                 for c in reader.connections
                 if expected_type(c.topic) not in (None, c.msgtype)]
        if wrong:
            raise RecordingError(f"{path}: {'; '.join(wrong)}")
        start, listed = reader.start_time, reader.message_count
        try:
            for _, stamp, _ in reader.messages():
                count, last = count + 1, stamp
        except Exception as exc:
            where = ("before its first message" if last is None else
                     f"after {(last - start) / 1e9:.2f} s ({count} of {listed} messages)")
            raise RecordingError(f"{path}: damaged {where} ({type(exc).__name__}: {exc}); "
                                 f"expected a complete rosbag2 recording") from exc
    if count != listed:
        raise RecordingError(f"{path}: holds {count} readable messages, its index lists "
                             f"{listed}; expected a complete rosbag2 recording")
    return count


def list_topics(path: str | Path) -> dict[str, str]:
    """The recording's topics and their message types (``topic -> msgtype``)."""
    path = Path(path)
    with open_reader(path) as reader:
        return {conn.topic: conn.msgtype for conn in reader.connections}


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
    import cv2

    fmt = msg.format.lower()
    if not any(f in fmt for f in COMPRESSED_FORMATS) and "jpg" not in fmt:
        raise RecordingError(f"{path}: compressed image on {topic} has format {msg.format!r}; "
                             f"supported formats are {', '.join(COMPRESSED_FORMATS)}")
    bgr = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.ndim != 3 or bgr.shape[2] != 3:
        raise RecordingError(f"{path}: compressed image on {topic} (format {msg.format!r}) "
                             f"could not be decoded into a 3-channel image")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def _decode(msgtype: str, msg, path: Path, topic: str, log_ns: int):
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
    from rosbags.serde import SerdeError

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


def _iter_open(reader, path: Path, topics: Iterable[str] | None,
               decode_images: bool = True) -> Iterator[tuple[str, int, Any]]:
    """Messages of an open reader; with ``decode_images`` False, images yield None."""
    if isinstance(topics, str):
        topics = [topics]
    wanted = None if topics is None else set(topics)
    conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
    for conn in conns:
        if conn.msgtype not in SUPPORTED_MSGTYPES:
            raise RecordingError(f"{path}: topic {conn.topic} has message type "
                                 f"{conn.msgtype}; expected one of "
                                 f"{', '.join(SUPPORTED_MSGTYPES)}")
    if not conns:
        return   # rosbags reads every connection when given none
    messages = reader.messages(connections=conns)
    while True:
        try:
            conn, log_ns, raw = next(messages)
        except StopIteration:
            return
        except Exception as exc:
            raise _read_error(path, exc) from exc
        skip = not decode_images and conn.msgtype in (IMAGE_MSG, COMPRESSED_IMAGE_MSG)
        try:
            msg = None if skip else deserialize(raw, conn.msgtype)
            stamp = cdr_header_stamp(raw) if skip else None
        except Exception as exc:
            raise RecordingError(f"{path}: a {conn.msgtype} on {conn.topic} at {log_ns} ns "
                                 f"cannot be deserialized ({type(exc).__name__}: {exc}); "
                                 f"expected CDR data of that type") from exc
        if skip:
            yield conn.topic, stamp, None
        else:
            yield (conn.topic, *_decode(conn.msgtype, msg, path, conn.topic, log_ns))


def iter_messages(path: str | Path, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, int, Any]]:
    """Stream ``(topic, stamp_ns, value)`` in log-time order, one message in memory at a time.

    ``topics`` limits the topics read (None: all). Values are plain python/numpy: images
    (H, W, 3) uint8 RGB; CameraInfo a dict(K, width, height, frame_id); Odometry a
    dict(position, quat_wxyz, linear_velocity, angular_velocity, frame_id, child_frame_id);
    JointState a dict(names, position, velocity); PoseStamped a dict(position, quat_wxyz,
    frame_id); String the decoded JSON on TAKE_INFO, else the text. ``stamp_ns`` is the
    header stamp, or the log time for messages without a header. ``path`` is a rosbag2
    directory or a bare .mcap file; any failure is a RecordingError naming it.
    """
    path = Path(path)
    with open_reader(path) as reader:
        yield from _iter_open(reader, path, topics)


@dataclass(eq=False)
class Recording:
    """A whole take as numpy arrays; absent topics give empty arrays of the right shape.

    ``gt_stamps_ns`` are the stamps of the ground-truth joint states, root and head poses,
    which share them. Quaternions are (w, x, y, z).
    """

    path: Path
    info: dict = field(default_factory=dict)
    camera: dict | None = None
    image_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    images: np.ndarray | None = None
    vio_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    vio_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    vio_quat_wxyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    vio_linear_velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    vio_angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    joint_names: list[str] = field(default_factory=list)
    gt_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    gt_joint_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    gt_joint_velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    gt_root_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    gt_root_quat_wxyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    gt_head_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    gt_head_quat_wxyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    objects: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


class _Series:
    """Stamps and float rows of one topic, gathered while streaming."""

    def __init__(self):
        self.stamps: list[int] = []
        self.rows: list[np.ndarray] = []

    def stamps_array(self) -> np.ndarray:
        return np.asarray(self.stamps, dtype=np.int64).reshape(-1)

    def rows_array(self, cols: slice) -> np.ndarray:
        n = cols.stop - cols.start
        if not self.rows:
            return np.zeros((0, n))
        return np.stack([r[cols] for r in self.rows]).astype(np.float64)


def _pose_row(value: dict) -> np.ndarray:
    return np.concatenate([value["position"], value["quat_wxyz"]])


def read_recording(path: str | Path, images: bool = True) -> Recording:
    """Read a whole take into a :class:`Recording` (``images=False`` skips decoding images).

    Raw images (IMAGE) are preferred when a take has both raw and compressed ones. A known
    topic with an unexpected message type, images that change size, or ground-truth root or
    head poses whose stamps differ from the joint states' raise RecordingError; topics this
    layout does not know are ignored.
    """
    path = Path(path)
    with open_reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + int(c.msgcount)
        image_topic = IMAGE if IMAGE in types else (
            IMAGE_COMPRESSED if IMAGE_COMPRESSED in types else None)
        expected = {IMAGE: IMAGE_MSG, IMAGE_COMPRESSED: COMPRESSED_IMAGE_MSG,
                    CAMERA_INFO: CAMERA_INFO_MSG, VIO: ODOMETRY_MSG,
                    GT_JOINTS: JOINT_STATE_MSG, GT_ROOT: POSE_STAMPED_MSG,
                    GT_HEAD: POSE_STAMPED_MSG, TAKE_INFO: STRING_MSG}
        objects = {m["name"]: t for t in types if (m := _OBJECT_TOPIC.match(t))}
        expected.update({t: POSE_STAMPED_MSG for t in objects.values()})
        for topic, msgtype in expected.items():
            if topic in types and types[topic] != msgtype:
                raise RecordingError(f"{path}: topic {topic} should carry {msgtype}; found "
                                     f"{types[topic]}")
        wanted = [t for t in expected if t in types
                  and (t not in (IMAGE, IMAGE_COMPRESSED) or t == image_topic)]

        rec = Recording(path=path)
        image_stamps: list[int] = []
        frames: np.ndarray | None = None
        vio, joints_p, joints_v = _Series(), [], []
        joint_stamps: list[int] = []
        root, head = _Series(), _Series()
        obj_series = {name: _Series() for name in objects}
        obj_by_topic = {t: obj_series[name] for name, t in objects.items()}

        for topic, stamp, value in _iter_open(reader, path, wanted, decode_images=images):
            if topic == image_topic:
                if images:
                    if frames is None:
                        frames = np.zeros((max(counts.get(topic, 1), 1), *value.shape),
                                          dtype=np.uint8)
                    elif value.shape != frames.shape[1:]:
                        raise RecordingError(
                            f"{path}: images on {topic} should all be {frames.shape[1:]}; "
                            f"found {value.shape} at {stamp} ns")
                    if len(image_stamps) == len(frames):   # metadata undercounted
                        frames = np.concatenate([frames, np.zeros_like(frames)])
                    frames[len(image_stamps)] = value
                image_stamps.append(stamp)
            elif topic == CAMERA_INFO:
                if rec.camera is None:
                    rec.camera = value
            elif topic == TAKE_INFO:
                if not isinstance(value, dict):
                    raise RecordingError(f"{path}: {TAKE_INFO} should hold a JSON object; "
                                         f"found {type(value).__name__}")
                rec.info = value
            elif topic == VIO:
                vio.stamps.append(stamp)
                vio.rows.append(np.concatenate(
                    [value["position"], value["quat_wxyz"], value["linear_velocity"],
                     value["angular_velocity"]]))
            elif topic == GT_JOINTS:
                names, pos, vel = value["names"], value["position"], value["velocity"]
                if not joint_stamps:
                    rec.joint_names = names
                elif names != rec.joint_names:
                    raise RecordingError(f"{path}: joint states should all name the joints "
                                         f"{rec.joint_names}; found {names} at {stamp} ns")
                if vel.size == 0:
                    vel = np.full(len(names), np.nan)
                if pos.shape != (len(names),) or vel.shape != (len(names),):
                    raise RecordingError(f"{path}: joint state at {stamp} ns should have "
                                         f"{len(names)} positions and velocities; found "
                                         f"{pos.size} and {vel.size}")
                joint_stamps.append(stamp)
                joints_p.append(pos)
                joints_v.append(vel)
            elif topic in (GT_ROOT, GT_HEAD) or topic in obj_by_topic:
                series = root if topic == GT_ROOT else head if topic == GT_HEAD \
                    else obj_by_topic[topic]
                series.stamps.append(stamp)
                series.rows.append(_pose_row(value))

    rec.image_stamps_ns = np.asarray(image_stamps, dtype=np.int64).reshape(-1)
    if images:
        if frames is None:
            hw = (rec.camera["height"], rec.camera["width"]) if rec.camera else (0, 0)
            frames = np.zeros((0, *hw, 3), dtype=np.uint8)
        rec.images = frames[:len(image_stamps)]
    rec.vio_stamps_ns = vio.stamps_array()
    rec.vio_position = vio.rows_array(slice(0, 3))
    rec.vio_quat_wxyz = vio.rows_array(slice(3, 7))
    rec.vio_linear_velocity = vio.rows_array(slice(7, 10))
    rec.vio_angular_velocity = vio.rows_array(slice(10, 13))
    n_joints = len(rec.joint_names)
    rec.gt_joint_position = (np.stack(joints_p) if joints_p else np.zeros((0, n_joints)))
    rec.gt_joint_velocity = (np.stack(joints_v) if joints_v else np.zeros((0, n_joints)))
    rec.gt_root_position, rec.gt_root_quat_wxyz = (root.rows_array(slice(0, 3)),
                                                   root.rows_array(slice(3, 7)))
    rec.gt_head_position, rec.gt_head_quat_wxyz = (head.rows_array(slice(0, 3)),
                                                   head.rows_array(slice(3, 7)))
    gt_stamps = None
    for topic, stamps in ((GT_JOINTS, joint_stamps), (GT_ROOT, root.stamps),
                          (GT_HEAD, head.stamps)):
        if topic not in types:
            continue
        if gt_stamps is None:
            gt_stamps = (topic, stamps)
        elif stamps != gt_stamps[1]:
            raise RecordingError(f"{path}: ground truth on {topic} should share the stamps "
                                 f"of {gt_stamps[0]} ({len(gt_stamps[1])} messages); found "
                                 f"{len(stamps)} messages with different stamps")
    rec.gt_stamps_ns = np.asarray(gt_stamps[1] if gt_stamps else [], dtype=np.int64)
    rec.objects = {name: {"stamps_ns": s.stamps_array(), "position": s.rows_array(slice(0, 3)),
                          "quat_wxyz": s.rows_array(slice(3, 7))}
                   for name, s in sorted(obj_series.items())}
    return rec
