"""Sample blocks decoded straight from their CDR bytes, without building rclpy messages.

The layout is ``sensor_msgs/msg/PointCloud2`` as rclpy serializes it (plain CDR, little endian);
the result is the :class:`~gear_vibration_sim.numerics.sample_block.SampleBlock` that
:func:`gear_vibration_sim.messages.block_msg.msg_to_block` gives for the same message (tested).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np
from sensor_msgs.msg import PointCloud2

from gear_vibration_sim.numerics.sample_block import BlockFormatError, SampleBlock

from .block_msg import _stamp_from_ns, block_to_msg, msg_to_block
from .cdr import CDR_LITTLE_ENDIAN, INT32, UINT32, CdrReader, CdrWriter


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


def decode_block(payload: bytes) -> SampleBlock:
    """A recorded ``PointCloud2`` payload as a :class:`SampleBlock` (data not copied).

    A little-endian payload is read straight from its CDR bytes, without rclpy's deserializer,
    which builds a message object per field (``benchmarks/bench_block_decoding.py`` compares
    them); any other is deserialized by rclpy. Both end in :func:`msg_to_block`, which checks the
    table.

    Raises
    ------
    BlockFormatError
        If the message is not a sample table.
    """
    if payload[:2] != CDR_LITTLE_ENDIAN:
        # Only this rare path loads rclpy.
        from rclpy.serialization import deserialize_message
        return msg_to_block(deserialize_message(payload, PointCloud2))
    cursor = CdrReader(payload)
    try:
        stamp = _Stamp(cursor.uint32(INT32), cursor.uint32())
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


def _prefix(message: PointCloud2) -> bytes:
    """``message`` serialized up to its ``data`` (header, fields, sizes), zero-padded."""
    writer = CdrWriter()
    writer.header(message.header)
    writer.uint32(message.height)
    writer.uint32(message.width)
    writer.uint32(len(message.fields))
    for field in message.fields:
        writer.string(field.name)
        writer.uint32(field.offset)
        writer.uint8(field.datatype)
        writer.uint32(field.count)
    writer.uint8(message.is_bigendian)
    writer.uint32(message.point_step)
    writer.uint32(message.row_step)
    return writer.getvalue()


class BlockCdrEncoder:
    """Serialize sample tables as ``PointCloud2`` CDR without building rclpy messages.

    ``serialize_message(block_to_msg(...))`` copies a block's samples three times (into the
    message's ``array``, into rclpy's C message, into the bytes) and builds a ``PointField`` per
    channel each time. Here the part before the samples (header, fields, sizes) is written once
    per block length and kept; a block is that prefix with its stamp patched in, the data length,
    the samples and ``is_dense``. The bytes are those of an independent serializer (rosbags) for
    the message :func:`~.block_msg.block_to_msg` builds, padding zeroed where rclpy leaves it
    uninitialised (``tests/test_block_msg.py``).

    Parameters
    ----------
    frame_id : str
        ``header.frame_id`` of every block.
    channel_names : sequence of str
        Field names in column order.
    """

    _STAMP = struct.Struct("<iI")       # header.stamp, right after the encapsulation header

    def __init__(self, frame_id: str, channel_names: tuple[str, ...]):
        self._frame_id = frame_id
        self._names = tuple(channel_names)
        self._prefixes: dict[int, bytes] = {}

    def encode(self, table: np.ndarray, stamp_ns: int) -> bytes:
        """The CDR bytes of the ``(n_samples, n_channels)`` float64 ``table`` stamped ``stamp_ns``
        (checked as :func:`~.block_msg.block_to_msg` checks them)."""
        table = np.asarray(table)
        n_samples = table.shape[0]
        prefix = self._prefixes.get(n_samples)
        if prefix is None:
            prefix = self._prefixes[n_samples] = _prefix(block_to_msg(
                np.zeros((n_samples, len(self._names))), 0, self._frame_id,
                channel_names=self._names))                          # checks shape and names
        if table.ndim != 2 or table.shape[1] != len(self._names):
            raise BlockFormatError(f"sample table has shape {table.shape}, expected "
                                   f"(n_samples, {len(self._names)})")
        stamp = _stamp_from_ns(stamp_ns)
        data_bytes = 8 * table.size
        message = bytearray(len(prefix) + 4 + data_bytes + 1)
        message[:len(prefix)] = prefix
        self._STAMP.pack_into(message, 4, stamp.sec, stamp.nanosec)
        UINT32.pack_into(message, len(prefix), data_bytes)
        # Filled from the engine's strided block in one pass, without a contiguous copy first.
        np.frombuffer(message, "<f8", table.size, len(prefix) + 4).reshape(table.shape)[...] = table
        message[-1] = 1                  # is_dense
        return bytes(message)            # what Publisher.publish takes
