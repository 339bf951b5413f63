"""Writing a take's recording: a rosbag2 bag in mcap storage, built under ``<name>.partial``
and moved to its path only by :meth:`RecordingWriter.close`."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness, QosReliability,
                                QosTime)
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

from ego_pose_ros.recording.cdr import (_check_rgb, _check_stamp, _covariance, _header, _msg,
                                        _point_msg, _quaternion_msg, _typestore, _vector,
                                        _vector3_msg)
from ego_pose_ros.recording.topics import (_INFINITE, BAG_VERSION, CAMERA_FRAME, CAMERA_INFO,
                                           CAMERA_INFO_MSG, COMPRESSED_IMAGE_MSG, GT_JOINTS, IMAGE,
                                           IMAGE_COMPRESSED, IMAGE_MSG, JOINT_STATE_MSG,
                                           ODOMETRY_MSG, PARTIAL_SUFFIX, POSE_STAMPED_MSG,
                                           STRING_MSG, TAKE_INFO, VIO, WORLD_FRAME, RecordingError)


def _qos(reliable: bool, transient_local: bool, depth: int):
    """One offered QoS profile, as rosbag2 records a publisher's QoS."""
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
