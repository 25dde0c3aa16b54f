"""Selected topics of an MCAP recording, read through its message indexes.

A recording of the simulator holds many small dashboard messages beside the blocks; parsing every
record, as a plain MCAP reader does, costs more than analysing the blocks. :func:`recorded_messages`
locates the wanted topics' records through the file's message indexes and cuts them out of their
chunks without touching the other records; each chunk is decompressed and CRC-checked in a worker
thread while the consumer works on the previous one (zstd and zlib release the GIL). A file
without usable indexes (a recording whose recorder was killed, read with ``recover=True``) is read
record by record with :class:`~gear_vibration_sim.bag.reader.BagReader` instead.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Iterator, Sequence

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.summary import Summary

from .errors import BagFormatError, BagTruncatedError
from .format import RECORD_HEADER
from .reader import BagReader

#: Chunks decompressed ahead of the one being consumed.
_PREFETCH_CHUNKS = 2
#: Message record: channel id, sequence, log time and publish time before the payload.
_MESSAGE_PREFIX = struct.Struct("<HIQQ")



def recorded_messages(path: str | os.PathLike, topics: Sequence[str], *,
                      recover: bool = False) -> Iterator[tuple[str, bytes]]:
    """``(topic, CDR payload)`` of ``topics``, chunks by start time, log-time order within each.

    Uses the message indexes (see the module docstring); a file without them is read with
    :class:`BagReader` (``recover`` as there).

    Raises
    ------
    BagError
        From :class:`BagReader` (missing, not MCAP, truncated without ``recover``...);
        :class:`BagTruncatedError` for a damaged chunk.
    """
    with BagReader(path, recover=recover) as reader, open(path, "rb") as stream:
        summary = _indexed_summary(stream)
        if summary is None:
            for message in reader.messages(topics, deserialize=False):
                yield message.topic, message.message
            return
        wanted = {channel_id: channel.topic for channel_id, channel in summary.channels.items()
                  if channel.topic in topics}
        chunks = sorted((index for index in summary.chunk_indexes
                         if wanted.keys() & index.message_index_offsets.keys()),
                        key=lambda index: (index.message_start_time, index.chunk_start_offset))
        with ThreadPoolExecutor(max_workers=1) as pool:
            # From here on the worker alone uses ``stream``; the generator waits only when the
            # analysis is faster than the decompression.
            pending: deque[Future] = deque()
            for index in chunks:
                pending.append(pool.submit(_load_chunk, stream, index, wanted, path))
                if len(pending) > _PREFETCH_CHUNKS:
                    yield from _cut(*pending.popleft().result(), path)
            while pending:
                yield from _cut(*pending.popleft().result(), path)


def _indexed_summary(stream: io.BufferedReader) -> Summary | None:
    """The summary if every chunk has message indexes, else None (read without indexes)."""
    try:
        summary = SeekingReader(stream).get_summary()
    except Exception:  # noqa: BLE001 - any unreadable footer or summary: BagReader reports it
        return None
    if summary is None or not summary.chunk_indexes or any(
            not index.message_index_offsets for index in summary.chunk_indexes):
        return None
    return summary


def _record(stream: io.BufferedReader, offset: int, opcode: int, path: Any) -> bytes:
    """Content of the record at ``offset``, which must have ``opcode``."""
    stream.seek(offset)
    header = stream.read(RECORD_HEADER.size)
    if len(header) == RECORD_HEADER.size:
        found, length = RECORD_HEADER.unpack(header)
        content = stream.read(length)
        if found == opcode and len(content) == length:
            return content
    raise BagTruncatedError(f"{path}: no {Opcode(opcode).name} record at byte {offset}, where "
                            f"its index points", readable_bytes=None)


def _load_chunk(stream: io.BufferedReader, index: ChunkIndex, wanted: dict[int, str], path: Any
                ) -> tuple[bytes, list[tuple[int, int, str]]]:
    """A chunk's records, decompressed and CRC-checked, and its index entries of the wanted
    channels as ``(log time, offset, topic)`` in log-time order (runs in the worker thread)."""
    chunk = Chunk.read(ReadDataStream(io.BytesIO(
        _record(stream, index.chunk_start_offset, Opcode.CHUNK, path))))
    entries = sorted(
        (log_time, offset, wanted[channel_id])
        for channel_id in wanted.keys() & index.message_index_offsets.keys()
        for log_time, offset in MessageIndex.read(ReadDataStream(io.BytesIO(_record(
            stream, index.message_index_offsets[channel_id], Opcode.MESSAGE_INDEX,
            path)))).records)
    if chunk.compression not in ("zstd", "lz4", ""):
        raise BagFormatError(f"{path}: chunk compression {chunk.compression!r} is not supported")
    try:
        if chunk.compression == "zstd":
            data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            import lz4.frame  # optional: only lz4-compressed recordings need it
            data = lz4.frame.decompress(chunk.data)
        else:
            data = chunk.data
    except Exception as error:  # noqa: BLE001 - every decoder failure is a damaged chunk
        raise BagTruncatedError(f"{path} has a damaged chunk: {error}",
                                readable_bytes=None) from None
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise BagTruncatedError(f"{path} has a damaged chunk (CRC mismatch at "
                                f"{chunk.message_start_time} ns)", readable_bytes=None)
    return data, entries


def _cut(records: bytes, entries: list[tuple[int, int, str]], path: Any
         ) -> Iterator[tuple[str, bytes]]:
    for _, offset, topic in entries:
        opcode, length = RECORD_HEADER.unpack_from(records, offset)
        start = offset + RECORD_HEADER.size + _MESSAGE_PREFIX.size
        end = offset + RECORD_HEADER.size + length
        if opcode != Opcode.MESSAGE or end > len(records):
            raise BagTruncatedError(f"{path}: message index of {topic} points outside its chunk",
                                    readable_bytes=None)
        yield topic, records[start:end]
