"""Reading the little-endian plain CDR (XCDR1) that rclpy serializes messages to.

For the decoders that read a message straight from its bytes instead of having rclpy build a
Python object per field (:mod:`.block_cdr`, :mod:`.diagnostics_cdr`).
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
