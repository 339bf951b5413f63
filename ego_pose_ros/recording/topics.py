"""The recordings' vocabulary: topic names, frames, message types, the topics each type is
expected on, and the error every reader and writer raises."""

from __future__ import annotations

import re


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



def expected_type(topic: str) -> str | None:
    """The message type the package expects on ``topic`` (None: a topic it does not read)."""
    if topic.startswith(GT_OBJECTS_PREFIX):
        return POSE_STAMPED_MSG
    return TOPIC_TYPES.get(topic)
