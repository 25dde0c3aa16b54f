"""``diagnostic_msgs/msg/DiagnosticArray`` statuses decoded straight from their CDR bytes, and
messages encoded to CDR with zeroed padding.

rclpy's deserializer builds a ``KeyValue`` object per value, each through type-checking setters,
and a subscriber then copies them into a dict; the simulator's and the monitor's statuses carry
dozens of values, several times a second per gearbox. Here the strings go straight into one dict
per status. A payload that is not little-endian plain CDR is deserialized by rclpy. The result
holds what rclpy's message holds (``tests/test_diagnostics_cdr.py``).

rclpy's serializer leaves the alignment padding after each string uninitialised, so the same
message gives other bytes from run to run; :func:`encode_diagnostic_array` writes zeros there
(the bytes rosbags' serializer writes), so that recordings of the same run are identical.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from diagnostic_msgs.msg import DiagnosticArray

from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.units import NS_PER_S

from .cdr import CDR_LITTLE_ENDIAN, INT32, CdrReader, CdrWriter


class DiagnosticsFormatError(GearSimError, ValueError):
    """A payload is not a serialized ``DiagnosticArray``."""


class Status(NamedTuple):
    """One ``DiagnosticStatus``: ``level`` as an int (0 OK .. 3 STALE), the KeyValues as a dict
    (a repeated key keeps its last value)."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: dict[str, str]


def decode_statuses(payload: bytes) -> tuple[int, list[Status]]:
    """The header stamp (ns) and the statuses of a serialized ``DiagnosticArray``.

    Raises
    ------
    DiagnosticsFormatError
        If a little-endian payload is not valid CDR of a ``DiagnosticArray``.
    """
    if payload[:2] != CDR_LITTLE_ENDIAN:
        # Only this rare path loads rclpy.
        from rclpy.serialization import deserialize_message
        msg = deserialize_message(payload, DiagnosticArray)
        return (msg.header.stamp.sec * NS_PER_S + msg.header.stamp.nanosec,
                [Status(status.level[0], status.name, status.message, status.hardware_id,
                        {kv.key: kv.value for kv in status.values}) for status in msg.status])
    cursor = CdrReader(payload)
    try:
        stamp_ns = cursor.uint32(INT32) * NS_PER_S + cursor.uint32()
        cursor.string()                                           # header.frame_id
        statuses = []
        for _ in range(cursor.uint32()):
            level, name, message, hardware_id = (cursor.uint8(), cursor.string(),
                                                 cursor.string(), cursor.string())
            # Keys are read before their values (dict displays evaluate key first).
            values = {cursor.string(): cursor.string() for _ in range(cursor.uint32())}
            statuses.append(Status(level, name, message, hardware_id, values))
    except (struct.error, IndexError, ValueError, UnicodeDecodeError) as error:
        raise DiagnosticsFormatError(
            f"DiagnosticArray message is not valid CDR: {error}") from None
    return stamp_ns, statuses


def encode_diagnostic_array(message: DiagnosticArray) -> bytes:
    """``message`` as little-endian plain CDR, padding zeroed (what ``Publisher.publish`` and
    :meth:`~gear_vibration_sim.bag.writer.BagWriter.write` take as it is)."""
    writer = CdrWriter()
    writer.header(message.header)
    writer.uint32(len(message.status))
    for status in message.status:
        writer.uint8(status.level[0])
        writer.string(status.name)
        writer.string(status.message)
        writer.string(status.hardware_id)
        writer.uint32(len(status.values))
        for key_value in status.values:
            writer.string(key_value.key)
            writer.string(key_value.value)
    return writer.getvalue()
