"""Read ROS 2 MCAP recordings, complete or cut short (:class:`BagReader`).

Recovery
    A file whose footer or summary is missing or unreadable is read by scanning its records from
    the start: each record is taken only if it lies wholly inside the file, chunks are
    decompressed and CRC-checked, and the scan stops at the first partial or damaged record
    (:attr:`BagReader.damaged_at`). The mcap library's stream reader is not used for this because
    it passes short reads on to the record parsers instead of stopping. Messages are still
    yielded in log-time order, buffering only across chunks whose time ranges overl
"""


from __future__ import annotations

import heapq
import io
import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import breakup_chunk
from rclpy.serialization import deserialize_message
from zstandard import ZstdError

from .errors import BagFormatError, BagNotFoundError, BagProfileError, BagSchemaError, BagTruncatedError
from .format import MAX_TIME_NS, MCAP_MAGIC, MESSAGE_ENCODING, PROFILE, RECORD_HEADER, SCHEMA_ENCODING
from .schema import TYPE_NAME_PATTERN, message_class


class _DamagedRecord(Exception):
    """A record is complete but its content does not make sense (internal to the scan)."""


#: Exceptions that mean "this record is damaged" while scanning a file.
_DAMAGED_RECORD_ERRORS = (McapError, ValueError, struct.error, ZstdError, RuntimeError,
                          _DamagedRecord)
# --- reading -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class TopicInfo:
    """A topic of a recording.

    Parameters
    ----------
    name : str
    type_name : str
        ``pkg/msg/Type``.
    message_count : int
    offered_qos_profiles : str
        rosbag2's QoS YAML, ``""`` if the channel has none (see :func:`qos_profiles_from_yaml`).
    type_hash : str
        ``RIHS01_...``, ``""`` if the channel has none.
    """

    name: str
    type_name: str
    message_count: int
    offered_qos_profiles: str
    type_hash: str


class BagMessage(NamedTuple):
    """One message of a recording, in the order ``(topic, type, message, log, publish)``."""

    topic: str
    type_name: str
    message: Any
    log_time_ns: int
    publish_time_ns: int


class BagReader:
    """Read a ROS 2 MCAP file, complete or (with ``recover=True``) cut short.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file.
    recover : bool
        Read a file without valid summary and footer (a killed recorder's) up to its first partial
        or damaged record, instead of raising :class:`BagTruncatedError`.

    Raises
    ------
    BagNotFoundError
        The file does not exist.
    BagFormatError
        Empty, not MCAP (e.g. random bytes) or a directory.
    BagProfileError
        The profile is not ``ros2``.
    BagSchemaError
        A channel has no ``ros2msg`` schema or is not CDR.
    BagTruncatedError
        The file is truncated or damaged and ``recover`` is false, or it ends inside its header.
    """

    def __init__(self, path: str | os.PathLike, *, recover: bool = False):
        self.path = Path(path)
        if not self.path.exists():
            raise BagNotFoundError(f"recording {self.path} does not exist")
        if self.path.is_dir():
            raise BagFormatError(f"{self.path} is a directory; give the .mcap file itself")
        if not self.path.is_file():
            # A FIFO, socket or device has no size to seek in, and opening a FIFO blocks until
            # a writer appears (without a signal check).
            raise BagFormatError(f"{self.path} is not a regular file (a FIFO, socket or device); "
                                 f"give the .mcap file itself")
        self._file = open(self.path, "rb")
        self._classes: dict[str, type] = {}
        try:
            self._open(recover)
        except BaseException:
            self._file.close()
            raise

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic name -> :class:`TopicInfo`, for the topics that have a channel."""
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        return sum(topic.message_count for topic in self._topics.values())

    @property
    def start_time_ns(self) -> int:
        """Log time of the earliest message (0 if there is none)."""
        return self._start_ns

    @property
    def end_time_ns(self) -> int:
        """Log time of the latest message (0 if there is none)."""
        return self._end_ns

    @property
    def duration_ns(self) -> int:
        """``end_time_ns - start_time_ns``."""
        return self._end_ns - self._start_ns

    @property
    def damaged_at(self) -> int | None:
        """``None`` for an intact file, else the byte offset where readable records end."""
        return self._damaged_at

    def messages(self, topics: Iterable[str] | None = None, *,
                 deserialize: bool = True) -> Iterator[BagMessage]:
        """Messages in log-time order (file order among equal times).

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics.
        deserialize : bool
            Yield rclpy messages (default) or the CDR ``bytes`` (to republish or copy).

        Raises
        ------
        MessageTypeError
            If a message's type is not installed (only with ``deserialize``).
        BagTruncatedError
            If an indexed file has a damaged chunk.
        """
        wanted = None if topics is None else set(topics)
        records = (self._indexed_messages(wanted) if self._seeking_reader is not None
                   else self._scanned_messages(wanted))
        for channel, record in records:
            type_name = self._topics[channel.topic].type_name
            payload = self._deserialize(record.data, type_name) if deserialize else record.data
            yield BagMessage(channel.topic, type_name, payload, record.log_time,
                             record.publish_time)

    __iter__ = messages

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # opening

    def _open(self, recover: bool) -> None:
        self._size = os.fstat(self._file.fileno()).st_size
        if self._size == 0:
            raise BagFormatError(f"{self.path} is empty (0 bytes): not an MCAP file, or its "
                                 f"recorder died before writing anything")
        magic = self._file.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            raise BagFormatError(f"{self.path} is not an MCAP file (it starts with {magic!r}, "
                                 f"not the MCAP magic {MCAP_MAGIC!r})")
        data_start = self._read_header()
        self._seeking_reader = self._indexed_reader()
        self._scanned: _ScanResult | None = None
        self._damaged_at: int | None = None
        if self._seeking_reader is not None:
            summary = self._seeking_reader.get_summary()
            schemas, channels = summary.schemas, summary.channels
            counts = dict(summary.statistics.channel_message_counts)
            self._start_ns = summary.statistics.message_start_time
            self._end_ns = summary.statistics.message_end_time
        else:
            scanned = self._scanned = _scan(self._file, data_start, self._size)
            if not (scanned.complete and self._has_footer()):
                if not recover:
                    raise BagTruncatedError(
                        f"{self.path} is truncated or damaged: readable records end at byte "
                        f"{scanned.readable_end} of {self._size} and there is no valid footer "
                        f"(was its recorder killed?)", readable_bytes=scanned.readable_end,
                        recoverable_messages=sum(scanned.counts.values()))
                self._damaged_at = scanned.readable_end
            schemas, channels, counts = scanned.schemas, scanned.channels, scanned.counts
            self._start_ns, self._end_ns = scanned.start_ns, scanned.end_ns
        self._channels = channels
        self._topics = _topics_of(self.path, schemas, channels, counts)

    def _read_header(self) -> int:
        """Check the Header record's profile; return the offset of the first data record."""
        first = next(_records(self._file, len(MCAP_MAGIC), self._size), None)
        if first is None:
            raise BagTruncatedError(f"{self.path} ends inside its MCAP header ({self._size} "
                                    f"bytes): nothing to recover", readable_bytes=0)
        offset, opcode, content = first
        if opcode != Opcode.HEADER:
            raise BagFormatError(f"{self.path} does not start with an MCAP header record")
        try:
            header = Header.read(ReadDataStream(io.BytesIO(content)))
        except _DAMAGED_RECORD_ERRORS:
            raise BagFormatError(f"{self.path} has an unreadable MCAP header") from None
        if header.profile != PROFILE:
            raise BagProfileError(
                f"{self.path} has MCAP profile {header.profile!r}, not {PROFILE!r}: it is not a "
                f"ROS 2 recording (written by {header.library!r})")
        return offset + RECORD_HEADER.size + len(content)

    def _has_footer(self) -> bool:
        self._file.seek(-len(MCAP_MAGIC), io.SEEK_END)
        return self._file.read() == MCAP_MAGIC

    def _indexed_reader(self) -> SeekingReader | None:
        """A reader of the file's index if it has a valid summary with statistics and chunk
        indexes; else None (truncated, damaged or unindexed: the file is read by scanning)."""
        if not self._has_footer():
            return None
        self._file.seek(0)
        reader = SeekingReader(self._file, validate_crcs=True)
        try:
            summary = reader.get_summary()
        except _DAMAGED_RECORD_ERRORS:
            return None
        if summary is None or summary.statistics is None or (
                not summary.chunk_indexes and summary.statistics.message_count):
            return None
        return reader

    # messages

    def _indexed_messages(self, wanted: set[str] | None) -> Iterator[tuple[Channel, Message]]:
        try:
            for _, channel, record in self._seeking_reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted), log_time_order=True):
                yield channel, record
        except _DAMAGED_RECORD_ERRORS as error:
            raise BagTruncatedError(f"{self.path} has a damaged chunk: {error}",
                                    readable_bytes=None) from None

    def _scanned_messages(self, wanted: set[str] | None) -> Iterator[tuple[Channel, Message]]:
        """Merge the scanned units (chunks, loose messages) into log-time order.

        A message can be released once no later unit starts before it, so only units whose time
        ranges overlap are held in memory at the same time.
        """
        units = self._scanned.units
        later_start = [0] * len(units)  # earliest start of units[i:]
        earliest = MAX_TIME_NS
        for i in range(len(units) - 1, -1, -1):
            earliest = min(earliest, units[i][1])
            later_start[i] = earliest
        pending: list[tuple[int, int, int, Message]] = []
        for unit_index, (offset, _) in enumerate(units):
            while pending and pending[0][0] <= later_start[unit_index]:
                record = heapq.heappop(pending)[3]
                yield self._channels[record.channel_id], record
            for position, record in enumerate(_unit_messages(self._file, offset)):
                if wanted is None or self._channels[record.channel_id].topic in wanted:
                    heapq.heappush(pending, (record.log_time, unit_index, position, record))
        while pending:
            record = heapq.heappop(pending)[3]
            yield self._channels[record.channel_id], record

    def _deserialize(self, data: bytes, type_name: str) -> Any:
        msg_class = self._classes.get(type_name)
        if msg_class is None:
            msg_class = self._classes[type_name] = message_class(type_name)
        return deserialize_message(data, msg_class)


@dataclass
class _ScanResult:
    """What a scan of the records found: definitions, counts, and where each unit starts."""

    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    counts: dict[int, int]
    #: (record offset, earliest log time) of each chunk or loose message, in file order.
    units: list[tuple[int, int]]
    start_ns: int
    end_ns: int
    #: End of the last usable record.
    readable_end: int
    #: Whether the scan reached the end of the data section (DataEnd or Footer record).
    complete: bool


def _records(file: io.BufferedReader, offset: int, size: int) -> Iterator[tuple[int, int, bytes]]:
    """``(offset, opcode, content)`` of each record that lies wholly before ``size``."""
    while offset + RECORD_HEADER.size <= size:
        file.seek(offset)
        opcode, length = RECORD_HEADER.unpack(file.read(RECORD_HEADER.size))
        if length > size - offset - RECORD_HEADER.size:
            return  # the record runs past the end of the file
        yield offset, opcode, file.read(length)
        offset += RECORD_HEADER.size + length


def _scan(file: io.BufferedReader, data_start: int, size: int) -> _ScanResult:
    """Read the data section record by record until its end or the first unusable record."""
    result = _ScanResult(schemas={}, channels={}, counts={}, units=[], start_ns=MAX_TIME_NS,
                         end_ns=0, readable_end=data_start, complete=False)
    try:
        for offset, opcode, content in _records(file, data_start, size):
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                result.complete = True
                break
            stream = ReadDataStream(io.BytesIO(content))
            if opcode == Opcode.CHUNK:
                _scan_unit(result, offset, breakup_chunk(Chunk.read(stream), validate_crc=True))
            elif opcode == Opcode.MESSAGE:
                _scan_unit(result, offset, [Message.read(stream, len(content))])
            elif opcode == Opcode.SCHEMA:
                _scan_unit(result, offset, [Schema.read(stream)])
            elif opcode == Opcode.CHANNEL:
                _scan_unit(result, offset, [Channel.read(stream)])
            result.readable_end = offset + RECORD_HEADER.size + len(content)
    except _DAMAGED_RECORD_ERRORS:
        pass  # readable_end stays at the start of the damaged record
    if not result.units:
        result.start_ns = 0
    return result


def _scan_unit(result: _ScanResult, offset: int, records: list[Any]) -> None:
    """Take the definitions and messages of one record (a chunk or a loose record)."""
    earliest = None
    for record in records:
        if isinstance(record, Schema):
            result.schemas[record.id] = record
        elif isinstance(record, Channel):
            result.channels[record.id] = record
        elif isinstance(record, Message):
            if record.channel_id not in result.channels:
                raise _DamagedRecord(f"message on undeclared channel {record.channel_id}")
            result.counts[record.channel_id] = result.counts.get(record.channel_id, 0) + 1
            earliest = record.log_time if earliest is None else min(earliest, record.log_time)
            result.end_ns = max(result.end_ns, record.log_time)
    if earliest is not None:
        result.start_ns = min(result.start_ns, earliest)
        result.units.append((offset, earliest))


def _unit_messages(file: io.BufferedReader, offset: int) -> list[Message]:
    """The messages of the chunk or loose message record at ``offset`` (already validated)."""
    file.seek(offset)
    opcode, length = RECORD_HEADER.unpack(file.read(RECORD_HEADER.size))
    stream = ReadDataStream(io.BytesIO(file.read(length)))
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, length)]
    return [r for r in breakup_chunk(Chunk.read(stream)) if isinstance(r, Message)]


def _topics_of(path: Path, schemas: dict[int, Schema], channels: dict[int, Channel],
               counts: dict[int, int]) -> dict[str, TopicInfo]:
    """Check that every channel is ROS 2 (ros2msg schema, CDR) and describe its topic."""
    topics: dict[str, TopicInfo] = {}
    for channel in channels.values():
        schema = schemas.get(channel.schema_id)
        if schema is None:
            raise BagSchemaError(f"{path}: topic {channel.topic} has no schema")
        if schema.encoding != SCHEMA_ENCODING:
            raise BagSchemaError(
                f"{path}: topic {channel.topic} has schema encoding {schema.encoding!r}; only "
                f"{SCHEMA_ENCODING!r} (rosbag2 .msg definitions) is supported")
        if channel.message_encoding != MESSAGE_ENCODING:
            raise BagSchemaError(
                f"{path}: topic {channel.topic} has message encoding "
                f"{channel.message_encoding!r}, not {MESSAGE_ENCODING!r}")
        if TYPE_NAME_PATTERN.fullmatch(schema.name) is None:
            raise BagSchemaError(f"{path}: topic {channel.topic} has schema name "
                                 f"{schema.name!r}, not pkg/msg/Type")
        count = counts.get(channel.id, 0)
        known = topics.get(channel.topic)
        if known is not None:
            if known.type_name != schema.name:
                raise BagSchemaError(f"{path}: topic {channel.topic} has two types, "
                                     f"{known.type_name} and {schema.name}")
            count += known.message_count
        topics[channel.topic] = TopicInfo(
            name=channel.topic, type_name=schema.name, message_count=count,
            offered_qos_profiles=channel.metadata.get("offered_qos_profiles", ""),
            type_hash=channel.metadata.get("topic_type_hash", ""))
    return topics
