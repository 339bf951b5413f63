"""Recordings of takes: rosbag2 bags in mcap storage, written and read without a ROS install
(no rclpy: this is not ROS glue, and it lives beside ros/, not in it).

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

By job: ``topics`` (names, frames, types, RecordingError), ``cdr`` (the typestore, message
building, CDR bytes), ``writer`` (RecordingWriter), ``reader`` (checking, streaming, reading).
"""

from ego_pose_ros.recording.cdr import (  # noqa: F401
    FAST_DDS_TRAILING_BYTES, _typestore, cdr_header_stamp, deserialize, has_header,
    with_header_stamp)
from ego_pose_ros.recording.reader import (  # noqa: F401
    LOOP_GAP_NS, Recording, check_complete, iter_images, iter_messages, list_topics, loop_period_ns,
    open_reader, read_recording, time_range)
from ego_pose_ros.recording.topics import (  # noqa: F401
    BAG_VERSION, CAMERA_FRAME, CAMERA_INFO, CAMERA_INFO_MSG, COMPRESSED_FORMATS,
    COMPRESSED_IMAGE_MSG, GT_HEAD, GT_JOINTS, GT_OBJECTS_PREFIX, GT_ROOT, IMAGE,
    IMAGE_COMPRESSED, IMAGE_MSG, JOINT_STATE_MSG, ODOMETRY_MSG, PARTIAL_SUFFIX,
    POSE_STAMPED_MSG, RAW_ENCODINGS, STRING_MSG, SUPPORTED_MSGTYPES, TAKE_INFO, TOPIC_TYPES, VIO,
    WORLD_FRAME, RecordingError, expected_type, gt_object_topic)
from ego_pose_ros.recording.writer import RecordingWriter  # noqa: F401
