"""rclpy messages -> rosbags messages, so that recordings are written by rosbags' own
serializer (rclpy's serialized bytes can carry padding that rosbags refuses to read)."""

from __future__ import annotations

import array
from functools import lru_cache

import numpy as np

_DTYPES = {
    "double": np.float64, "float": np.float32, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "octet": np.uint8, "byte": np.uint8,
    "char": np.uint8, "boolean": np.bool_,
}


def msgtype_of(msg) -> str:
    """'sensor_msgs/msg/JointState' for an rclpy JointState."""
    package = type(msg).__module__.split(".")[0]
    return f"{package}/msg/{type(msg).__name__}"


@lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _element_type(type_str: str) -> str:
    s = type_str
    if s.startswith("sequence<"):
        s = s[len("sequence<"):-1].split(",")[0]
    if "[" in s:
        s = s[:s.index("[")]
    return s


def _convert(value, type_str: str):
    if hasattr(value, "get_fields_and_field_types"):
        return to_rosbags(value)
    element = _element_type(type_str)
    is_sequence = type_str.startswith("sequence<") or "[" in type_str
    if is_sequence and element in _DTYPES:
        if isinstance(value, (bytes, bytearray)):
            return np.frombuffer(bytes(value), np.uint8).copy()
        if isinstance(value, array.array):
            return np.array(value, dtype=_DTYPES[element])
        return np.asarray(value, dtype=_DTYPES[element])
    if is_sequence:
        return [_convert(v, element) for v in value]
    if element in ("octet", "byte", "char") and isinstance(value, (bytes, bytearray)):
        return value[0]
    return value


def to_rosbags(msg):
    """The rosbags typestore object equal to an rclpy message."""
    cls = _typestore().types[msgtype_of(msg)]
    fields = msg.get_fields_and_field_types()
    return cls(**{name: _convert(getattr(msg, name), t) for name, t in fields.items()})
