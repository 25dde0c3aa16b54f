"""rclpy messages serialized by rosbags: an independent CDR serializer that zeroes the padding,
for checking the project's own encoders byte for byte."""

from __future__ import annotations

import array
from functools import lru_cache
from typing import Any

import numpy as np


@lru_cache(maxsize=1)
def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _type_name(message: Any) -> str:
    """``sensor_msgs/msg/PointCloud2`` for an rclpy ``PointCloud2``."""
    return f"{type(message).__module__.split('.')[0]}/msg/{type(message).__name__}"


def _converted(value: Any) -> Any:
    if hasattr(value, "get_fields_and_field_types"):
        fields = {name: _converted(getattr(value, name))
                  for name in value.get_fields_and_field_types()}
        return _typestore().types[_type_name(value)](**fields)
    if isinstance(value, list):
        return [_converted(item) for item in value]
    if isinstance(value, array.array):
        return np.array(value)
    if isinstance(value, bytes) and len(value) == 1:           # a ``byte`` field (rclpy: bytes)
        return value[0]
    return value


def rosbags_cdr(message: Any) -> bytes:
    """The little-endian CDR bytes rosbags writes for the rclpy ``message``."""
    return bytes(_typestore().serialize_cdr(_converted(message), _type_name(message)))
