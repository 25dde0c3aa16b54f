"""Reading and writing the little-endian plain CDR (XCDR1) that rclpy serializes messages to.

For the codecs that read or write a message straight as bytes instead of having rclpy build a
Python object per field (:mod:`.block_cdr`, :mod:`.diagnostics_cdr`). The writer zeroes the
alignment padding, which rclpy leaves uninitialised, so a message has one byte string: offline
recordings of the same run are identical byte for byte.
"""

from __future__ import annotations

import struct

UINT32 = struct.Struct("<I")
INT32 = struct.Struct("<i")
#: CDR encapsulation header of a little-endian plain CDR payload (rclpy's).
CDR_LITTLE_ENDIAN = b"\x00\x01"
#: The 4 bytes that open every payload rclpy writes: that encapsulation, no options.
CDR_LITTLE_ENDIAN_HEADER = CDR_LITTLE_ENDIAN + b"\x00\x00"


class CdrReader:
    """Little-endian CDR (XCDR1) reader of one payload; alignment counts from the end of the
    4-byte encapsulation header.

    Reading past the end raises ``struct.error``, ``IndexError`` or ``ValueError``; a string that
    is not UTF-8 raises ``UnicodeDecodeError``.
    """

    def __init__(self, payload: bytes):
        self._buffer = memoryview(payload)[4:]
        self.position = 0

    def uint8(self) -> int:
        value = self._buffer[self.position]
        self.position += 1
        return value

    def uint32(self, layout: struct.Struct = UINT32) -> int:
        self.position = (self.position + 3) & ~3
        (value,) = layout.unpack_from(self._buffer, self.position)
        self.position += 4
        return value

    def string(self) -> str:
        # Inlined (no uint32() / octets() calls): the hot path of decoding statuses.
        start = ((self.position + 3) & ~3) + 4
        (length,) = UINT32.unpack_from(self._buffer, start - 4)  # includes the NUL
        end = self.position = start + length
        if end > len(self._buffer):
            raise ValueError("string runs past the end of the message")
        return str(self._buffer[start:end - 1], "utf-8")

    def octets(self) -> memoryview:
        length = self.uint32()
        end = self.position + length
        if end > len(self._buffer):
            raise ValueError("sequence runs past the end of the message")
        data = self._buffer[self.position:end]
        self.position = end
        return data


class CdrWriter:
    """Little-endian CDR (XCDR1) writer of one payload, opened by :data:`CDR_LITTLE_ENDIAN_HEADER`;
    alignment counts from the end of that header and pads with zeros."""

    def __init__(self):
        self._buffer = bytearray(CDR_LITTLE_ENDIAN_HEADER)

    def uint8(self, value: int) -> None:
        self._buffer.append(value)

    def uint32(self, value: int, layout: struct.Struct = UINT32) -> None:
        self._buffer += bytes(-(len(self._buffer) - len(CDR_LITTLE_ENDIAN_HEADER)) % 4)
        self._buffer += layout.pack(value)

    def string(self, text: str) -> None:
        encoded = text.encode("utf-8")
        self.uint32(len(encoded) + 1)                                # includes the NUL
        self._buffer += encoded
        self._buffer.append(0)

    def header(self, header) -> None:
        """A ``std_msgs/Header``: ``stamp`` (``int32 sec``, ``uint32 nanosec``), ``frame_id``."""
        self.uint32(header.stamp.sec, INT32)
        self.uint32(header.stamp.nanosec)
        self.string(header.frame_id)

    def getvalue(self) -> bytes:
        """The payload written so far."""
        return bytes(self._buffer)
