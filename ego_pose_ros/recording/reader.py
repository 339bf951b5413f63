"""Reading recordings back: a bag checked whole before it is played, streamed message by
message (:func:`iter_messages`), or gathered into numpy arrays (:func:`read_recording`)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader

from ego_pose_ros.recording.cdr import cdr_header_stamp, decode_message, deserialize
from ego_pose_ros.recording.topics import (_OBJECT_TOPIC, CAMERA_INFO, CAMERA_INFO_MSG,
                                           COMPRESSED_IMAGE_MSG, GT_HEAD, GT_JOINTS, GT_ROOT, IMAGE,
                                           IMAGE_COMPRESSED, IMAGE_MSG, JOINT_STATE_MSG,
                                           ODOMETRY_MSG, POSE_STAMPED_MSG, STRING_MSG,
                                           SUPPORTED_MSGTYPES, TAKE_INFO, VIO, RecordingError,
                                           expected_type)


def _read_error(path: Path, exc: BaseException) -> RecordingError:
    return RecordingError(
        f"{path}: cannot read the recording ({type(exc).__name__}: {exc}); expected a complete "
        f"rosbag2 recording in mcap storage (was it truncated, or its writer killed?)")


@contextmanager
def open_reader(path: Path):
    """An open rosbags Reader on ``path``, with every failure as a RecordingError."""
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


LOOP_GAP_NS = 33_333_333  # a replay's pause between one pass's end and the next one's start


def loop_period_ns(start_ns: int, end_ns: int) -> int:
    """How far each pass of a looped replay moves the stamps on: the recording's length
    (``start_ns`` to its last message at ``end_ns - 1``, rosbags' end time) and one frame."""
    return int(end_ns) - 1 - int(start_ns) + LOOP_GAP_NS


def time_range(path: str | Path) -> tuple[int, int]:
    """The recording's (start, end) log times, ns, as rosbags reports them."""
    with open_reader(Path(path)) as reader:
        return int(reader.start_time), int(reader.end_time)


def list_topics(path: str | Path) -> dict[str, str]:
    """The recording's topics and their message types (``topic -> msgtype``)."""
    path = Path(path)
    with open_reader(path) as reader:
        return {conn.topic: conn.msgtype for conn in reader.connections}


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
            yield (conn.topic, *decode_message(conn.msgtype, msg, path, conn.topic, log_ns))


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


def iter_images(path: str | Path) -> Iterator[tuple[int, np.ndarray]]:
    """(stamp_ns, rgb image) of a recording's camera frames, streamed (raw or compressed)."""
    for topic, stamp, image in iter_messages(path, [IMAGE, IMAGE_COMPRESSED]):
        yield stamp, image


def _pose_row(value: dict) -> np.ndarray:
    return np.concatenate([value["position"], value["quat_wxyz"]])


def _known_topics(reader, path: Path):
    """The recording's topics this layout reads, each checked for its message type: the
    types and message counts by topic, the image topic (raw preferred), the object pose
    topics by object name, and the topics to read."""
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
    return types, counts, image_topic, objects, wanted


def _with_image(frames: np.ndarray | None, n: int, image: np.ndarray, count: int, path: Path,
                topic: str, stamp: int) -> np.ndarray:
    """``frames`` (allocated for ``count`` images at the first) with ``image`` as its n-th;
    RecordingError for an image of another size."""
    if frames is None:
        frames = np.zeros((max(count, 1), *image.shape), dtype=np.uint8)
    elif image.shape != frames.shape[1:]:
        raise RecordingError(f"{path}: images on {topic} should all be {frames.shape[1:]}; "
                             f"found {image.shape} at {stamp} ns")
    if n == len(frames):   # metadata undercounted
        frames = np.concatenate([frames, np.zeros_like(frames)])
    frames[n] = image
    return frames


def _joint_state(value: dict, joint_names, path: Path, stamp: int):
    """A joint state's positions and velocities (NaN where it has none), checked against
    the joints the first one named."""
    names, pos, vel = value["names"], value["position"], value["velocity"]
    if names != joint_names:
        raise RecordingError(f"{path}: joint states should all name the joints "
                             f"{joint_names}; found {names} at {stamp} ns")
    if vel.size == 0:
        vel = np.full(len(names), np.nan)
    if pos.shape != (len(names),) or vel.shape != (len(names),):
        raise RecordingError(f"{path}: joint state at {stamp} ns should have "
                             f"{len(names)} positions and velocities; found "
                             f"{pos.size} and {vel.size}")
    return pos, vel


def _ground_truth_stamps(path: Path, types: dict, stamps_by_topic: dict) -> np.ndarray:
    """The stamps every ground-truth topic of the recording shares; RecordingError where
    two differ."""
    first = None
    for topic, stamps in stamps_by_topic.items():
        if topic not in types:
            continue
        if first is None:
            first = (topic, stamps)
        elif stamps != first[1]:
            raise RecordingError(f"{path}: ground truth on {topic} should share the stamps "
                                 f"of {first[0]} ({len(first[1])} messages); found "
                                 f"{len(stamps)} messages with different stamps")
    return np.asarray(first[1] if first else [], dtype=np.int64)


def read_recording(path: str | Path, images: bool = True) -> Recording:
    """Read a whole take into a :class:`Recording` (``images=False`` skips decoding images).

    Raw images (IMAGE) are preferred when a take has both raw and compressed ones. A known
    topic with an unexpected message type, images that change size, or ground-truth root or
    head poses whose stamps differ from the joint states' raise RecordingError; topics this
    layout does not know are ignored.
    """
    path = Path(path)
    with open_reader(path) as reader:
        types, counts, image_topic, objects, wanted = _known_topics(reader, path)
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
                    frames = _with_image(frames, len(image_stamps), value, counts.get(topic, 1),
                                         path, topic, stamp)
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
                if not joint_stamps:
                    rec.joint_names = value["names"]
                pos, vel = _joint_state(value, rec.joint_names, path, stamp)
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
    rec.gt_stamps_ns = _ground_truth_stamps(path, types, {
        GT_JOINTS: joint_stamps, GT_ROOT: root.stamps, GT_HEAD: head.stamps})
    rec.objects = {name: {"stamps_ns": s.stamps_array(), "position": s.rows_array(slice(0, 3)),
                          "quat_wxyz": s.rows_array(slice(3, 7))}
                   for name, s in sorted(obj_series.items())}
    return rec
