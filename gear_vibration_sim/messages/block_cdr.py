"""Sample blocks decoded straight from their CDR bytes, without building rclpy messages.

The layout is ``sensor_msgs/msg/PointCloud2`` as rclpy serializes it (plain CDR, little endian);
the result is the :class:`~gear_vibration_sim.numerics.sample_block.SampleBlock` that
:func:`gear_vibration_sim.messages.block_msg.msg_to_block` gives for the same message (tested).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2

from gear_vibration_sim.numerics.sample_block import BlockFormatError, SampleBlock

from .block_msg import msg_to_block

_UINT32 = struct.Struct("<I")
_INT32 = struct.Struct("<i")
#: CDR encapsulation header of a little-endian plain CDR payload (rclpy's).
_CDR_LITTLE_ENDIAN = b"\x00\x01"


class _Stamp(NamedTuple):
    sec: int
    nanosec: int


class _Header(NamedTuple):
    stamp: _Stamp
    frame_id: str


class _PointField(NamedTuple):
    name: str
    offset: int
    datatype: int
    count: int


class _PointCloud2(NamedTuple):
    """The attributes of ``sensor_msgs/PointCloud2`` that :func:`msg_to_block` reads."""

    header: _Header
    height: int
    width: int
    fields: tuple[_PointField, ...]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: memoryview
    is_dense: bool


class _CdrCursor:
    """Little-endian CDR (XCDR1) reader; alignment counts from the end of the 4-byte
    encapsulation header."""

    def __init__(self, payload: bytes):
        self._buffer = memoryview(payload)[4:]
        self.position = 0

    def uint8(self) -> int:
        value = self._buffer[self.position]
        self.position += 1
        return value

    def uint32(self, layout: struct.Struct = _UINT32) -> int:
        self.position = (self.position + 3) & ~3
        (value,) = layout.unpack_from(self._buffer, self.position)
        self.position += 4
        return value

    def string(self) -> str:
        length = self.uint32()  # includes the terminating NUL
        end = self.position + length
        text = bytes(self._buffer[self.position:end - 1]).decode()
        self.position = end
        return text

    def octets(self) -> memoryview:
        length = self.uint32()
        end = self.position + length
        if end > len(self._buffer):
            raise ValueError("sequence runs past the end of the message")
        data = self._buffer[self.position:end]
        self.position = end
        return data


def decode_block(payload: bytes) -> SampleBlock:
    """A recorded ``PointCloud2`` payload as a :class:`SampleBlock` (data not copied).

    A little-endian payload is read straight from its CDR bytes, about four times faster than
    rclpy's deserializer, which builds a message object per field; any other is deserialized by
    rclpy. Both end in :func:`msg_to_block`, which checks the table.

    Raises
    ------
    BlockFormatError
        If the message is not a sample table.
    """
    if payload[:2] != _CDR_LITTLE_ENDIAN:
        return msg_to_block(deserialize_message(payload, PointCloud2))
    cursor = _CdrCursor(payload)
    try:
        stamp = _Stamp(cursor.uint32(_INT32), cursor.uint32())
        header = _Header(stamp, cursor.string())
        height, width = cursor.uint32(), cursor.uint32()
        fields = tuple(_PointField(cursor.string(), cursor.uint32(), cursor.uint8(),
                                   cursor.uint32()) for _ in range(cursor.uint32()))
        is_bigendian = bool(cursor.uint8())
        point_step, row_step = cursor.uint32(), cursor.uint32()
        data = cursor.octets()
        is_dense = bool(cursor.uint8())
    except (struct.error, IndexError, ValueError, UnicodeDecodeError) as error:
        raise BlockFormatError(f"PointCloud2 message is not valid CDR: {error}") from None
    return msg_to_block(_PointCloud2(header, height, width, fields, is_bigendian, point_step,
                                     row_step, data, is_dense))
