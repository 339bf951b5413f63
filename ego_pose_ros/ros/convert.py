"""ROS 2 messages <-> numpy, for the nodes (rclpy message classes).

One domain exception, :class:`ConversionError`, says what was expected and what was found.
Conventions as everywhere in the package: quaternions in numpy are (w, x, y, z), messages
carry (x, y, z, w); stamps are integer nanoseconds; images are RGB uint8 (H, W, 3).

Float images carry the regressor's inputs and outputs between nodes: the optical-flow grid
as ``32FC2`` (h x w, two channels: x and y motion in pixels) and the visual context phi as
``32FC1`` (1 x D).
"""

from __future__ import annotations

import cv2
import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, CompressedImage, Image, JointState
from std_msgs.msg import Header

RAW_ENCODINGS = ("rgb8", "bgr8", "mono8")
FLOAT_ENCODINGS = {"32FC1": 1, "32FC2": 2}
# the largest camera image taken (16.8 Mpixel, 50 MB as RGB): a message that declares more is
# refused before anything of that size is allocated
MAX_IMAGE_SIDE = 4096
_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


class ConversionError(ValueError):
    """A message that does not hold what its type promises."""


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    ns = int(ns)
    if ns < 0:
        raise ConversionError(f"expected a non-negative stamp, found {ns} ns")
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(stamp_ns: int, frame_id: str) -> Header:
    return Header(stamp=ns_to_stamp(stamp_ns), frame_id=frame_id)


def compressed_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) that a JPEG's frame header or a PNG's IHDR declares; None when
    ``data`` is neither (or too short to say)."""
    if data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) >= 24 and data[12:16] == b"IHDR":
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 9 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in _JPEG_SOF:
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7],
                                                                             "big")
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        i += 2 + int.from_bytes(data[i + 2:i + 4], "big")
    return None


def _check_size(width: int, height: int, what: str) -> None:
    if not (0 < width <= MAX_IMAGE_SIDE and 0 < height <= MAX_IMAGE_SIDE):
        raise ConversionError(f"expected an image of 1 to {MAX_IMAGE_SIDE} pixels a side, "
                              f"found {what} of {width} x {height}")


def image_to_rgb(msg: Image | CompressedImage) -> np.ndarray:
    """sensor_msgs Image (rgb8, bgr8, mono8) or CompressedImage (jpeg, png) -> RGB uint8.
    An image of more than MAX_IMAGE_SIDE pixels a side is refused from its header."""
    if isinstance(msg, CompressedImage):
        raw = bytes(msg.data)
        size = compressed_size(raw)
        if size is None:
            raise ConversionError(f"expected a jpeg or png CompressedImage, found {len(raw)} "
                                  f"bytes of format {msg.format!r} that are neither")
        _check_size(*size, f"a {msg.format or 'compressed'} image")
        data = np.frombuffer(raw, np.uint8)
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if bgr is None:
            raise ConversionError(f"expected a jpeg or png CompressedImage, could not decode "
                                  f"{data.size} bytes of format {msg.format!r}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    if msg.encoding not in RAW_ENCODINGS:
        raise ConversionError(f"expected an image encoding in {RAW_ENCODINGS}, found "
                              f"{msg.encoding!r}")
    _check_size(msg.width, msg.height, f"an {msg.encoding} Image")
    channels = 1 if msg.encoding == "mono8" else 3
    need = msg.height * msg.step
    if msg.step < msg.width * channels or len(msg.data) < need:
        raise ConversionError(f"image {msg.width}x{msg.height} {msg.encoding} needs step >= "
                              f"{msg.width * channels} and {need} bytes, found step {msg.step} "
                              f"and {len(msg.data)} bytes")
    rows = np.frombuffer(bytes(msg.data), np.uint8)[:need].reshape(msg.height, msg.step)
    pixels = rows[:, :msg.width * channels].reshape(msg.height, msg.width, channels)
    if msg.encoding == "mono8":
        return np.repeat(pixels, 3, axis=2)
    if msg.encoding == "bgr8":
        return cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(pixels)


def rgb_to_image(rgb: np.ndarray, stamp_ns: int, frame_id: str) -> Image:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ConversionError(f"expected an RGB image (H, W, 3) uint8, found {rgb.dtype} "
                              f"{rgb.shape}")
    h, w, _ = rgb.shape
    return Image(header=header(stamp_ns, frame_id), height=h, width=w, encoding="rgb8",
                 is_bigendian=0, step=3 * w, data=np.ascontiguousarray(rgb).tobytes())


def array_to_float_image(array: np.ndarray, stamp_ns: int, frame_id: str) -> Image:
    """(h, w) or (h, w, 2) float -> 32FC1 / 32FC2 Image."""
    a = np.asarray(array, np.float32)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 2):
        raise ConversionError(f"expected a float array (h, w) or (h, w, 2), found {a.shape}")
    h, w, c = a.shape
    return Image(header=header(stamp_ns, frame_id), height=h, width=w,
                 encoding=f"32FC{c}", is_bigendian=0, step=4 * c * w,
                 data=np.ascontiguousarray(a).tobytes())


def float_image_to_array(msg: Image) -> np.ndarray:
    """32FC1 -> (h, w); 32FC2 -> (h, w, 2); float32."""
    if msg.encoding not in FLOAT_ENCODINGS:
        raise ConversionError(f"expected a float image ({', '.join(FLOAT_ENCODINGS)}), found "
                              f"{msg.encoding!r}")
    c = FLOAT_ENCODINGS[msg.encoding]
    if msg.is_bigendian:
        raise ConversionError("expected a little-endian float image, found big-endian")
    need = msg.height * msg.width * c * 4
    if msg.step != msg.width * c * 4 or len(msg.data) != need:
        raise ConversionError(f"{msg.encoding} image {msg.width}x{msg.height} needs step "
                              f"{msg.width * c * 4} and {need} bytes, found step {msg.step} "
                              f"and {len(msg.data)} bytes")
    a = np.frombuffer(bytes(msg.data), np.float32).reshape(msg.height, msg.width, c).copy()
    return a[:, :, 0] if c == 1 else a


def camera_matrix(msg: CameraInfo) -> np.ndarray:
    K = np.asarray(msg.k, float).reshape(3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1.0:
        raise ConversionError(f"expected a pinhole K with positive focal lengths and K[2,2] = 1, "
                              f"found {K.ravel().tolist()}")
    return K


def _finite(values, what: str) -> np.ndarray:
    a = np.asarray(values, float)
    if not np.all(np.isfinite(a)):
        raise ConversionError(f"{what} holds NaN or inf: {a.tolist()}")
    return a


def pose_to_arrays(pose: Pose) -> tuple[np.ndarray, np.ndarray]:
    """geometry_msgs Pose -> position (3,), unit quaternion (w, x, y, z)."""
    p, q = pose.position, pose.orientation
    pos = _finite([p.x, p.y, p.z], "position")
    quat = _finite([q.w, q.x, q.y, q.z], "orientation")
    n = np.linalg.norm(quat)
    if not 0.9 < n < 1.1:
        raise ConversionError(f"expected a unit quaternion, found norm {n:.3f}")
    return pos, quat / n


def arrays_to_pose(position, quat_wxyz) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    w, x, y, z = (float(v) for v in quat_wxyz)
    pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z = w, x, y, z
    return pose


def pose_stamped(position, quat_wxyz, stamp_ns: int, frame_id: str) -> PoseStamped:
    return PoseStamped(header=header(stamp_ns, frame_id), pose=arrays_to_pose(position,
                                                                              quat_wxyz))


def odometry_to_arrays(msg: Odometry) -> dict:
    """Odometry -> position, quat_wxyz (world from child), linear and angular velocity
    (child frame)."""
    pos, quat = pose_to_arrays(msg.pose.pose)
    t = msg.twist.twist
    return {"position": pos, "quat_wxyz": quat,
            "linear_velocity": _finite([t.linear.x, t.linear.y, t.linear.z], "linear velocity"),
            "angular_velocity": _finite([t.angular.x, t.angular.y, t.angular.z],
                                        "angular velocity"),
            "frame_id": msg.header.frame_id, "child_frame_id": msg.child_frame_id}


def joint_state(names, positions, velocities, stamp_ns: int, frame_id: str = "") -> JointState:
    names = list(names)
    pos, vel = np.asarray(positions, float), np.asarray(velocities, float)
    if len(pos) != len(names) or len(vel) not in (0, len(names)):
        raise ConversionError(f"expected {len(names)} positions and velocities, found "
                              f"{len(pos)} and {len(vel)}")
    return JointState(header=header(stamp_ns, frame_id), name=names, position=pos.tolist(),
                      velocity=vel.tolist(), effort=[])


def joint_state_to_arrays(msg: JointState, names: tuple[str, ...]) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """Positions and velocities in the order of ``names`` (velocities NaN if absent)."""
    index = {n: i for i, n in enumerate(msg.name)}
    missing = [n for n in names if n not in index]
    if missing:
        raise ConversionError(f"JointState lacks {len(missing)} joints, e.g. {missing[:3]}")
    if len(msg.position) != len(msg.name):
        raise ConversionError(f"JointState has {len(msg.name)} names and {len(msg.position)} "
                              "positions")
    order = [index[n] for n in names]
    pos = _finite(np.asarray(msg.position, float)[order], "joint positions")
    vel = (np.asarray(msg.velocity, float)[order] if len(msg.velocity) == len(msg.name)
           else np.full(len(names), np.nan))
    return pos, vel
