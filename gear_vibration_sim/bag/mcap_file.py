"""The MCAP container, written in batches: the records of many messages built at once.

:class:`McapFileWriter` writes exactly the file the reference Python writer
(``mcap.writer.Writer`` with its defaults: chunked, every index, statistics, summary offsets,
chunk and summary CRCs, no data-section CRC) writes for the same calls, byte for byte
(``tests/test_mcap_file.py`` compares them), but adds messages by the batch: the message
records, the message-index entries and the statistics of a batch are computed with numpy and
struct instead of one Python object per message. The reference writer builds a record object
and packs its fields one call at a time for every message, which for the thousands of small
dashboard messages of every simulated second costs about as much as simulating them
(``benchmarks/bench_offline_writing.py``).

Layout (MCAP specification, https://mcap.dev/spec): magic, ``Header``; in the data section
chunks, each followed by one ``MessageIndex`` per channel in the order of the channels' first
message in the chunk; the schemas and channels go into the chunk that is open when they are
registered; a chunk is closed after the record that takes its uncompressed size past
``chunk_size``, and never written without a message; ``DataEnd``; the summary (schemas,
channels, statistics, chunk indexes, empty attachment and metadata index groups, then the
summary offsets), ``Footer``, magic.
"""

from __future__ import annotations

import functools
import struct
import zlib
from typing import Any, Callable, Sequence

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Schema,
    Statistics,
    SummaryOffset,
)

from .format import MCAP_MAGIC, MESSAGE_RECORD_OVERHEAD, RECORD_HEADER

_MESSAGE_FIXED = struct.Struct("<BQHIQQ")      # opcode, length, channel, sequence, log, publish
_INDEX_HEADER = struct.Struct("<BQHI")         # opcode, length, channel, bytes of entries
_CHUNK_FIXED = struct.Struct("<BQQQQII")       # opcode, length, start, end, size, crc, name length
_INDEX_ENTRY = struct.Struct("<QQ")            # log time, offset in the chunk
#: Batches shorter than this are added message by message: numpy's per-call cost would dominate.
_SMALL_BATCH = 4


@functools.lru_cache(maxsize=64)
def _message_dtype(size: int) -> np.dtype:
    """A message record with ``size`` bytes of data, packed as MCAP lays it out: opcode,
    length, channel and sequence (the same for a batch of one size), the two times, the data."""
    return np.dtype([("fixed", "V15"), ("log", "<u8"), ("publish", "<u8"), ("data", f"V{size}")])


def _lz4(data: memoryview) -> bytes:
    import lz4.frame  # a dependency of mcap, imported when a file is written with it
    return lz4.frame.compress(data)


def _zstd(data: memoryview) -> bytes:
    import zstandard  # a dependency of mcap
    return zstandard.compress(data)


#: Chunk compression name (as the MCAP ``Chunk.compression`` field spells it) -> compressor, with
#: each library's default level as the reference writer uses it.
COMPRESSORS: dict[str, Callable[[memoryview], bytes | memoryview]] = {
    "lz4": _lz4, "zstd": _zstd, "": lambda data: data}


class McapFileWriter:
    """Write an MCAP file to a binary stream, messages one by one or by the batch.

    Parameters
    ----------
    stream : binary file-like
        Receives whole records; needs ``write`` and ``tell``.
    chunk_size : int
        Uncompressed bytes after which the open chunk is closed.
    compression : str
        A key of :data:`COMPRESSORS`: ``"lz4"``, ``"zstd"`` or ``""`` (none).
    """

    def __init__(self, stream: Any, *, chunk_size: int, compression: str):
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression = compression
        self._compress = COMPRESSORS[compression]
        self._records = RecordBuilder()     # records outside chunks
        self._buffer = bytearray()          # the open chunk's records, _chunk_bytes of them
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._channel_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._reset_chunk()

    # definitions

    def start(self, profile: str, library: str) -> None:
        """Write the magic and the ``Header``."""
        self._stream.write(MCAP_MAGIC)
        Header(profile, library).write(self._records)
        self._flush()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Add a schema; returns its id (1, 2, ...)."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._add_definition(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        """Add a channel; returns its id (1, 2, ...)."""
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=metadata)
        self._channels.append(channel)
        self._add_definition(channel)
        return channel.id

    # messages

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> bool:
        """Add one message; True if it closed a chunk (which is then in the stream)."""
        return self.add_messages(channel_id, [log_time], [data], [publish_time]) > 0

    def add_messages(self, channel_id: int, log_times: Sequence[int], datas: Sequence[bytes],
                     publish_times: Sequence[int]) -> int:
        """Add messages of one channel in the given order.

        Returns
        -------
        int
            How many of them ended up in chunks closed by this call (the chunk is closed after
            the message that takes it past ``chunk_size``, as message by message).
        """
        count = len(datas)
        if count < _SMALL_BATCH:
            flushed = 0
            for i, (log_time, data, publish_time) in enumerate(zip(log_times, datas, publish_times)):
                self._append_one(channel_id, int(log_time), data, int(publish_time))
                if self._chunk_bytes > self._chunk_size:
                    self._finish_chunk()
                    flushed = i + 1
            return flushed
        sizes = np.array(list(map(len, datas)), np.int64)
        log = np.asarray(log_times, np.uint64)
        publish = np.asarray(publish_times, np.uint64)
        flushed = 0
        first = 0
        while first < count:
            # Record ends relative to the open chunk; the chunk closes after the first record
            # that ends past chunk_size.
            ends = self._chunk_bytes + np.cumsum(sizes[first:] + MESSAGE_RECORD_OVERHEAD)
            last = first + min(int(np.searchsorted(ends, self._chunk_size, side="right")),
                               count - 1 - first)
            self._append(channel_id, log[first:last + 1], publish[first:last + 1],
                         datas[first:last + 1], sizes[first:last + 1])
            if self._chunk_bytes > self._chunk_size:
                self._finish_chunk()
                flushed = last + 1
            first = last + 1
        return flushed

    def _append_one(self, channel_id: int, log_time: int, data: bytes, publish_time: int) -> None:
        """One message record, without numpy (a block message, a tach pulse, a status)."""
        start = self._chunk_bytes
        size = len(data)
        buffer = self._reserve(MESSAGE_RECORD_OVERHEAD + size)
        _MESSAGE_FIXED.pack_into(buffer, start, Opcode.MESSAGE,
                                 size + MESSAGE_RECORD_OVERHEAD - RECORD_HEADER.size, channel_id, 0,
                                 log_time, publish_time)
        buffer[start + MESSAGE_RECORD_OVERHEAD:start + MESSAGE_RECORD_OVERHEAD + size] = data
        self._index.setdefault(channel_id, []).append(_INDEX_ENTRY.pack(log_time, start))
        self._chunk_bytes += MESSAGE_RECORD_OVERHEAD + size
        self._count(channel_id, 1, log_time, log_time)

    def _count(self, channel_id: int, count: int, low: int, high: int) -> None:
        """Book ``count`` messages of a channel logged between ``low`` and ``high``."""
        if self._chunk_messages == 0:
            self._chunk_start, self._chunk_end = low, high
        else:
            self._chunk_start, self._chunk_end = min(self._chunk_start, low), max(self._chunk_end, high)
        self._chunk_messages += count
        if self._message_count == 0:
            self._start_time, self._end_time = low, high
        else:
            self._start_time, self._end_time = min(self._start_time, low), max(self._end_time, high)
        self._message_count += count
        self._channel_counts[channel_id] = self._channel_counts.get(channel_id, 0) + count

    def _append(self, channel_id: int, log: np.ndarray, publish: np.ndarray,
                datas: Sequence[bytes], sizes: np.ndarray) -> None:
        count = len(datas)
        size = int(sizes[0])
        start = self._chunk_bytes
        total = int(sizes.sum()) + MESSAGE_RECORD_OVERHEAD * count
        buffer = self._reserve(total)
        if count > 1 and size > 0 and bool((sizes == size).all()):
            # Equal sizes (a block's dashboard messages): the records filled in place as a table.
            records = np.frombuffer(buffer, _message_dtype(size), count, start)
            records["fixed"] = _MESSAGE_FIXED.pack(
                Opcode.MESSAGE, size + MESSAGE_RECORD_OVERHEAD - RECORD_HEADER.size, channel_id, 0,
                0, 0)[:_MESSAGE_FIXED.size - 16]
            records["log"] = log
            records["publish"] = publish
            records["data"] = np.frombuffer(b"".join(datas), f"V{size}")
        else:
            position = start
            for data, size, log_time, publish_time in zip(datas, sizes.tolist(), log.tolist(),
                                                          publish.tolist()):
                _MESSAGE_FIXED.pack_into(buffer, position, Opcode.MESSAGE,
                                         size + MESSAGE_RECORD_OVERHEAD - RECORD_HEADER.size,
                                         channel_id, 0, log_time, publish_time)
                position += MESSAGE_RECORD_OVERHEAD
                buffer[position:position + size] = data
                position += size
        offsets = self._chunk_bytes + np.concatenate(
            [[0], np.cumsum(sizes[:-1] + MESSAGE_RECORD_OVERHEAD)])
        entries = np.empty((count, 2), "<u8")
        entries[:, 0] = log
        entries[:, 1] = offsets
        self._index.setdefault(channel_id, []).append(entries.tobytes())
        self._chunk_bytes += total
        self._count(channel_id, count, int(log.min()), int(log.max()))

    # chunks

    def _add_definition(self, record: Schema | Channel) -> None:
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._reserve(len(data))[self._chunk_bytes:self._chunk_bytes + len(data)] = data
        self._chunk_bytes += len(data)
        if self._chunk_bytes > self._chunk_size:
            self._finish_chunk()

    def _reserve(self, size: int) -> bytearray:
        """The chunk buffer, with room for ``size`` more bytes after ``_chunk_bytes``."""
        needed = self._chunk_bytes + size
        if needed > len(self._buffer):
            self._buffer.extend(bytes(max(needed - len(self._buffer), len(self._buffer))))
        return self._buffer

    def _reset_chunk(self) -> None:
        self._chunk_bytes = 0
        self._chunk_messages = 0
        self._chunk_start = self._chunk_end = 0
        self._index: dict[int, list[bytes]] = {}   # per channel: (log time, offset) entries

    def _finish_chunk(self) -> None:
        if self._chunk_messages == 0:
            return      # definitions stay in the open chunk, as the reference writer keeps them
        # One buffer reused for every chunk: a fresh megabyte per chunk costs page faults.
        data = memoryview(self._buffer)[:self._chunk_bytes]
        compressed = self._compress(data)
        name = self._compression.encode()
        # The Chunk record, its header packed here so the compressed data is not copied again.
        header = _CHUNK_FIXED.pack(Opcode.CHUNK, 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed),
                                   self._chunk_start, self._chunk_end, len(data), zlib.crc32(data),
                                   len(name)) + name + struct.pack("<Q", len(compressed))
        chunk_offset = self._stream.tell()
        self._stream.write(header)
        self._stream.write(compressed)
        chunk_length = len(header) + len(compressed)
        index_start = self._stream.tell()
        parts = []
        offsets = {}
        position = 0
        for channel_id, blocks in self._index.items():
            entries = b"".join(blocks)
            offsets[channel_id] = index_start + position
            parts.append(_INDEX_HEADER.pack(Opcode.MESSAGE_INDEX, 6 + len(entries), channel_id,
                                            len(entries)))
            parts.append(entries)
            position += _INDEX_HEADER.size + len(entries)
        self._stream.write(b"".join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=position,
            compression=self._compression, compressed_size=len(compressed),
            uncompressed_size=len(data)))
        data.release()      # the buffer may grow again
        self._reset_chunk()

    def _flush(self) -> None:
        self._stream.write(self._records.end())

    # end

    def finish(self) -> None:
        """Close the open chunk, write ``DataEnd``, the summary, the footer and the magic."""
        self._finish_chunk()
        DataEnd(0).write(self._records)
        self._flush()
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets = []
        statistics = Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=self._channel_counts, chunk_count=len(self._chunk_indexes),
            message_count=self._message_count, metadata_count=0,
            message_start_time=self._start_time, message_end_time=self._end_time,
            schema_count=len(self._schemas))
        groups = ((Opcode.SCHEMA, self._schemas), (Opcode.CHANNEL, self._channels),
                  (Opcode.STATISTICS, [statistics]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.ATTACHMENT_INDEX, []), (Opcode.METADATA_INDEX, []))
        for opcode, records in groups:
            group_start = summary.count
            for record in records:
                record.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + group_start,
                                         group_length=summary.count - group_start))
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4,
                                     summary_start if data else 0, summary_offset_start),
                         zlib.crc32(data))
        self._stream.write(data)
        Footer(summary_start=summary_start if data else 0, summary_offset_start=summary_offset_start,
               summary_crc=crc).write(self._records)
        self._flush()
        self._stream.write(MCAP_MAGIC)
