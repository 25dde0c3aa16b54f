"""MCAP recordings written and read the way rosbag2's MCAP storage does.

A file written by :class:`BagWriter` is what ``ros2 bag record -s mcap`` would write: profile
``ros2``; one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, whose text
is the type's installed ``.msg`` file followed by every dependency (see
:func:`ros2msg_schema`); one channel per topic with message encoding ``cdr`` (rclpy's
serializer) and the metadata ``offered_qos_profiles`` (rosbag2's QoS YAML, see
:func:`qos_profiles_to_yaml`) and ``topic_type_hash`` (RIHS01 from ``<Type>.json``);
uncompressed chunks (``format.CHUNK_COMPRESSION``), message indexes, chunk indexes and
statistics, byte for byte what the Python ``mcap`` writer makes with its other defaults (written
by :class:`~.mcap_file.McapFileWriter`, which takes messages by the batch). ``log_time``
is the receive time, which alone drives ``ros2 bag play``; ``publish_time`` defaults to it.

Crash safety
    The file has its final name from the start: a temporary renamed at close would leave nothing
    usable after a kill. It is created with ``O_EXCL``, so an existing recording is never written
    into; ``overwrite=True`` unlinks the old file first (a process reading it keeps the old
    content). Writes are unbuffered, which costs nothing because the MCAP writer writes whole
    chunks: it hands over a chunk and its message index the moment the chunk passes
    ``chunk_size`` uncompressed bytes, and they go straight to the OS. A recorder killed with
    SIGKILL therefore loses only the open chunk (at most ``chunk_size`` bytes of messages) and
    leaves a file without summary and footer, which :class:`BagReader` reads with
    ``recover=True`` (rosbags refuses it). The trade-off: a smaller ``chunk_size`` loses less but
    adds index records (and compresses worse, when compressed); the 1 MiB default is about 0.28 s of an 18-channel
    25.6 kHz stream (the default). Nothing is fsync'ed: data survives the death of the process, not a power cut.
"""


from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from gear_vibration_sim import __version__
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.units import NS_PER_S

from .errors import BagExistsError, BagNotFoundError, BagWriteError
from .format import (
    CHUNK_COMPRESSION,
    DEFAULT_CHUNK_SIZE,
    MAX_TIME_NS,
    MESSAGE_ENCODING,
    MESSAGE_RECORD_OVERHEAD,
    PROFILE,
    SCHEMA_ENCODING,
)
from .mcap_file import COMPRESSORS, McapFileWriter
from .qos import OfferedQos, qos_profiles_to_yaml
from .schema import message_class, message_type_name, ros2msg_schema, type_hash

# --- writing -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class _TopicSpec:
    """What a topic needs to be registered in every file of a recording."""

    name: str
    type_name: str
    msg_class: type
    schema_text: str
    metadata: dict[str, str]


class _UnbufferedFile:
    """A new file (``O_EXCL``) whose every write goes straight to the OS.

    Deliberately unbuffered: a finished chunk must not sit in user space when the process is
    killed.
    """

    def __init__(self, path: Path):
        try:
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
            self._fd = os.open(path, flags, 0o644)
        except FileExistsError:
            raise BagExistsError(f"{path} exists (--overwrite replaces it)") from None
        self.position = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view):]
        self.position += len(data)
        return len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered."""

    def close(self) -> None:
        os.close(self._fd)


class BagWriter:
    """Write ROS 2 messages to an MCAP file (or a series of split files) as rosbag2 does.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file. With splitting, the files are ``<stem>_0<suffix>``,
        ``<stem>_1<suffix>``... next to it.
    overwrite : bool
        Replace an existing file (with splitting: every ``<stem>_<n><suffix>``). Without it an
        existing file raises :class:`BagExistsError`.
    chunk_size : int
        Uncompressed bytes after which a chunk is compressed and handed to the OS; also the most
        a killed recorder loses.
    max_bytes : int, optional
        Start a new file before its data section would exceed this size (counted before
        compression, so it stays below); the summary (schemas again, indexes, statistics) comes
        on top. A file always takes at least one message.
    max_duration_s : float, optional
        Start a new file when a message's log time is this far past the file's first one.
    compression : str
        Chunk compression: ``""`` (none, the default ``format.CHUNK_COMPRESSION``), ``"lz4"`` or
        ``"zstd"``.

    Raises
    ------
    BagExistsError, BagNotFoundError, ParameterError

    Examples
    --------
    >>> with BagWriter("run.mcap") as bag:                          # doctest: +SKIP
    ...     bag.add_topic("/gear/samples", "sensor_msgs/msg/PointCloud2", qos_profile_sensor_data)
    ...     bag.write("/gear/samples", block_msg, log_time_ns=now_ns)
    """

    def __init__(self, path: str | os.PathLike, *, overwrite: bool = False,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, max_bytes: int | None = None,
                 max_duration_s: float | None = None, compression: str = CHUNK_COMPRESSION):
        self._path = Path(path)
        self._chunk_size = _positive_int("chunk_size", chunk_size)
        if compression not in COMPRESSORS:
            raise ParameterError("compression", compression,
                                 " or ".join(repr(name) for name in COMPRESSORS))
        self._compression = compression
        self._max_bytes = None if max_bytes is None else _positive_int("max_bytes", max_bytes)
        if max_duration_s is not None and not (isinstance(max_duration_s, (int, float))
                                               and 0 < max_duration_s < float("inf")):
            raise ParameterError("max_duration_s", max_duration_s, "> 0 s, finite")
        self._max_duration_ns = (None if max_duration_s is None
                                 else round(max_duration_s * NS_PER_S))
        self._splits = max_bytes is not None or max_duration_s is not None
        if not self._path.parent.is_dir():
            raise BagNotFoundError(f"cannot write {self._path}: directory {self._path.parent} "
                                   f"does not exist")
        self._remove_or_refuse_existing(overwrite)

        self._topics: dict[str, _TopicSpec] = {}
        self._paths: list[Path] = []
        self._messages_written = 0
        self._messages_on_disk = 0
        self._closed = False
        self._open_next_file()

    # public API

    @property
    def paths(self) -> tuple[Path, ...]:
        """Files written so far (one unless splitting)."""
        return tuple(self._paths)

    @property
    def messages_on_disk(self) -> int:
        """Messages in chunks already handed to the OS: what survives if the process dies now."""
        return self._messages_on_disk

    def add_topic(self, topic: str, msg_type: str | type, qos: Any = None) -> None:
        """Declare a topic before writing to it.

        Parameters
        ----------
        topic : str
            Absolute topic name, e.g. ``/gear/samples``.
        msg_type : str or type
            ``pkg/msg/Type`` or the rclpy message class.
        qos : OfferedQos or rclpy QoSProfile, or a sequence of them, optional
            Offered QoS recorded for ``ros2 bag play`` (default: rclpy's default publisher QoS,
            reliable, keep last 10).

        Raises
        ------
        BagWriteError
            If the topic name is not absolute or the topic was added with another type.
        MessageTypeError
            If the type or its ``.msg`` file is not installed.
        """
        self._check_open()
        if not isinstance(topic, str) or not topic.startswith("/"):
            raise BagWriteError(f"topic name {topic!r} must be absolute (start with '/')")
        type_name = msg_type if isinstance(msg_type, str) else message_type_name(msg_type)
        known = self._topics.get(topic)
        if known is not None:
            if known.type_name != type_name:
                raise BagWriteError(f"topic {topic} was added with type {known.type_name}, "
                                    f"not {type_name}")
            return
        profiles = [OfferedQos()] if qos is None else (
            list(qos) if isinstance(qos, (list, tuple)) else [qos])
        try:
            profiles = [OfferedQos.of(profile) for profile in profiles]
        except AttributeError:
            raise BagWriteError(f"qos {qos!r} of topic {topic}: not an OfferedQos or rclpy "
                                "QoSProfile (or a list of them)") from None
        metadata = {"offered_qos_profiles": qos_profiles_to_yaml(profiles)}
        hash_string = type_hash(type_name)
        if hash_string:
            metadata["topic_type_hash"] = hash_string
        spec = _TopicSpec(name=topic, type_name=type_name, msg_class=message_class(type_name),
                          schema_text=ros2msg_schema(type_name), metadata=metadata)
        self._topics[topic] = spec
        self._register(spec)

    def write(self, topic: str, message: Any, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Write one message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        message : rclpy message or bytes-like
            The message (serialized here with rclpy's CDR serializer) or its CDR bytes as received
            with ``raw=True``.
        log_time_ns : int
            Receive time, nanoseconds; this is what ``ros2 bag play`` paces by.
        publish_time_ns : int, optional
            Send time, nanoseconds; defaults to ``log_time_ns``.

        Raises
        ------
        BagWriteError
            Unknown topic, message of another type, time out of range, or writer closed.
        """
        self._check_open()
        spec = self._topics.get(topic)
        if spec is None:
            raise BagWriteError(f"topic {topic!r} was not added; added topics: "
                                f"{', '.join(self._topics) or 'none'}")
        if isinstance(message, (bytes, bytearray, memoryview)):
            data = bytes(message)
        elif type(message) is spec.msg_class:
            # Imported here: a writer of CDR bytes (the offline simulation) never loads rclpy.
            from rclpy.serialization import serialize_message
            data = serialize_message(message)
        else:
            raise BagWriteError(f"topic {topic} has type {spec.type_name}, got a "
                                f"{type(message).__module__}.{type(message).__qualname__}")
        log_time = _time_ns("log_time_ns", log_time_ns)
        publish_time = log_time if publish_time_ns is None else _time_ns("publish_time_ns",
                                                                          publish_time_ns)
        record_size = MESSAGE_RECORD_OVERHEAD + len(data)
        if self._file_message_count and self._file_is_full(log_time, record_size):
            self._finish_file()
            self._open_next_file()
        if self._file_message_count == 0:
            self._file_start_ns = log_time
        closed = self._mcap.add_message(self._channel_ids[topic], log_time, data, publish_time)
        self._count_written(1, 1 if closed else 0, 0 if closed else record_size)

    def write_batch(self, topic: str, datas: Sequence[bytes], log_times_ns: Sequence[int]) -> None:
        """Write serialized messages of one topic, each published at its log time.

        The same file as :meth:`write` message by message (``publish_time = log_time``), at a
        fraction of the cost per message: the records of the batch are built at once.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        datas : sequence of bytes
            CDR messages of the topic's type (not checked further).
        log_times_ns : sequence of int
            One log time per message, ns.

        Raises
        ------
        BagWriteError
            Unknown topic, lengths differ, a time out of range, or writer closed.
        """
        self._check_open()
        if topic not in self._topics:
            raise BagWriteError(f"topic {topic!r} was not added; added topics: "
                                f"{', '.join(self._topics) or 'none'}")
        if len(datas) != len(log_times_ns):
            raise BagWriteError(f"{len(datas)} messages but {len(log_times_ns)} log times")
        if not datas:
            return
        if self._splits:
            # A split may fall inside the batch: decided message by message.
            for data, log_time in zip(datas, log_times_ns):
                self.write(topic, data, log_time)
            return
        for name, value in (("log_time_ns", min(log_times_ns)), ("log_time_ns", max(log_times_ns))):
            _time_ns(name, value)
        if self._file_message_count == 0:
            self._file_start_ns = log_times_ns[0]
        closed = self._mcap.add_messages(self._channel_ids[topic], log_times_ns, datas, log_times_ns)
        self._count_written(len(datas), closed, 0)     # pending bytes only matter when splitting

    def _count_written(self, count: int, closed: int, pending_bytes: int) -> None:
        """Book ``count`` messages written, the first ``closed`` of which ended up in chunks
        now on disk, ``pending_bytes`` of records left in the open chunk."""
        self._messages_written += count
        self._file_message_count += count
        if closed:
            self._messages_on_disk = self._messages_written - (count - closed)
            self._pending_bytes = pending_bytes
        else:
            self._pending_bytes += pending_bytes

    def close(self) -> None:
        """Write the open chunk, indexes, statistics and footer; a second call does nothing."""
        if not self._closed:
            self._closed = True
            self._finish_file()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # internals

    def _part_path(self, index: int) -> Path:
        """File ``index`` of a split recording: ``<stem>_<index><suffix>``."""
        return self._path.with_name(f"{self._path.stem}_{index}{self._path.suffix}")

    def _remove_or_refuse_existing(self, overwrite: bool) -> None:
        """Refuse, or with ``overwrite`` remove, what this recording would write over: the file,
        or the parts ``<stem>_0``, ``<stem>_1``... of an earlier split recording of the same name
        (consecutive from 0, as this writer makes them). Any other file, such as an unrelated
        ``<stem>_2024.mcap``, is never touched; should a split reach its name, opening that part
        fails (``O_EXCL``) instead of writing into it."""
        existing = []
        if self._splits:
            while os.path.lexists(self._part_path(len(existing))):
                existing.append(self._part_path(len(existing)))
        elif os.path.lexists(self._path):
            existing.append(self._path)
        if not existing:
            return
        if not overwrite:
            raise BagExistsError(f"{', '.join(str(p) for p in existing)} already exist(s) "
                                 "(--overwrite replaces)")
        for path in existing:
            if path.is_dir():
                raise BagExistsError(f"{path} is a directory; it is not replaced")
        for path in existing:
            path.unlink()

    def _open_next_file(self) -> None:
        path = self._part_path(len(self._paths)) if self._splits else self._path
        self._file = _UnbufferedFile(path)
        self._paths.append(path)
        self._mcap = McapFileWriter(self._file, chunk_size=self._chunk_size,
                                    compression=self._compression)
        self._mcap.start(profile=PROFILE, library=f"gear_vibration_sim {__version__}")
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._file_message_count = 0
        self._file_start_ns = 0
        self._pending_bytes = 0
        for spec in self._topics.values():
            self._register(spec)

    def _register(self, spec: _TopicSpec) -> None:
        if spec.type_name not in self._schema_ids:
            self._schema_ids[spec.type_name] = self._mcap.register_schema(
                name=spec.type_name, encoding=SCHEMA_ENCODING,
                data=spec.schema_text.encode("utf-8"))
        self._channel_ids[spec.name] = self._mcap.register_channel(
            topic=spec.name, message_encoding=MESSAGE_ENCODING,
            schema_id=self._schema_ids[spec.type_name], metadata=dict(spec.metadata))

    def _file_is_full(self, log_time: int, record_size: int) -> bool:
        too_long = (self._max_duration_ns is not None
                    and log_time - self._file_start_ns >= self._max_duration_ns)
        too_big = (self._max_bytes is not None
                   and self._file.position + self._pending_bytes + record_size > self._max_bytes)
        return too_long or too_big

    def _finish_file(self) -> None:
        try:
            self._mcap.finish()
        finally:
            self._file.close()
        self._messages_on_disk = self._messages_written

    def _check_open(self) -> None:
        if self._closed:
            raise BagWriteError(f"writer of {self._path} is closed")


def _positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ParameterError(name, value, "an integer > 0")
    return value


def _time_ns(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= MAX_TIME_NS:
        raise BagWriteError(f"{name} = {value!r} must be an integer in [0, 2**64) ns")
    return value
