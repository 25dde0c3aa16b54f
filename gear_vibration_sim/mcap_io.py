"""MCAP recordings written and read the way rosbag2's MCAP storage does.

A file written by :class:`BagWriter` is what ``ros2 bag record -s mcap`` would write: profile
``ros2``; one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, whose text
is the type's installed ``.msg`` file followed by every dependency (see
:func:`ros2msg_schema`); one channel per topic with message encoding ``cdr`` (rclpy's
serializer) and the metadata ``offered_qos_profiles`` (rosbag2's QoS YAML, see
:func:`qos_profiles_to_yaml`) and ``topic_type_hash`` (RIHS01 from ``<Type>.json``); zstd chunks,
message indexes, chunk indexes and statistics (the Python ``mcap`` writer's defaults). ``log_time``
is the receive time, which alone drives ``ros2 bag play``; ``publish_time`` defaults to it.

Crash safety
    The file has its final name from the start: a temporary renamed at close would leave nothing
    usable after a kill. It is created with ``O_EXCL``, so an existing recording is never written
    into; ``overwrite=True`` unlinks the old file first (a process reading it keeps the old
    content). Writes are unbuffered, which costs nothing because the mcap writer writes whole
    chunks: it hands over a chunk and its message index the moment the chunk passes
    ``chunk_size`` uncompressed bytes, and they go straight to the OS. A recorder killed with
    SIGKILL therefore loses only the open chunk (at most ``chunk_size`` bytes of messages) and
    leaves a file without summary and footer, which :class:`BagReader` reads with
    ``recover=True`` (rosbags refuses it). The trade-off: a smaller ``chunk_size`` loses less but
    compresses worse and adds index records; the 1 MiB default is about 0.36 s of an 18-channel
    20 kHz stream. Nothing is fsync'ed: data survives the death of the process, not a power cut.

Recovery
    A file whose footer or summary is missing or unreadable is read by scanning its records from
    the start: each record is taken only if it lies wholly inside the file, chunks are
    decompressed and CRC-checked, and the scan stops at the first partial or damaged record
    (:attr:`BagReader.damaged_at`). The mcap library's stream reader is not used for this because
    it passes short reads on to the record parsers instead of stopping. Messages are still
    yielded in log-time order, buffering only across chunks whose time ranges overlap.
"""

from __future__ import annotations

import heapq
import importlib
import io
import json
import os
import re
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, NamedTuple, Sequence

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType, Writer
from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import deserialize_message, serialize_message
from zstandard import ZstdError

from . import __version__
from .errors import GearSimError, ParameterError

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
#: Uncompressed bytes after which a chunk is closed and written (the mcap writer's default).
DEFAULT_CHUNK_SIZE = 1024 * 1024

MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, content length
#: Opcode, length, channel id, sequence, log time, publish time: a message record minus its data.
_MESSAGE_RECORD_OVERHEAD = 1 + 8 + 2 + 4 + 8 + 8
_DEFINITION_DELIMITER = "=" * 80 + "\n"
_NS_PER_S = 1_000_000_000
_MAX_TIME_NS = 2**64 - 1  # MCAP times are uint64

_TYPE_NAME = re.compile(r"([A-Za-z][A-Za-z0-9_]*)/msg/([A-Za-z][A-Za-z0-9_]*)")
#: First token of a .msg field line: the type, with an optional array suffix (as rosbag2 parses it).
_FIELD_TYPE = re.compile(r"([A-Za-z0-9_/]+)(?:\[[^\]]*\])?")
_PRIMITIVE_TYPES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring"})


class BagError(GearSimError):
    """Base class of the recording errors."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The recording (or the directory to write it in) does not exist."""


class BagExistsError(BagError, FileExistsError):
    """The file to write exists and ``overwrite`` was not given."""


class BagFormatError(BagError, ValueError):
    """The file is not an MCAP file (empty, random bytes, no header)."""


class BagProfileError(BagFormatError):
    """The MCAP file's profile is not ``ros2``."""


class BagSchemaError(BagFormatError):
    """A channel is not a ROS 2 one: no schema, schema encoding not ``ros2msg``, or not CDR."""


class BagTruncatedError(BagFormatError):
    """The file ends early or is damaged (a recorder was killed, a copy was cut short).

    Parameters
    ----------
    message : str
        What is wrong and what to do.
    readable_bytes : int or None
        Bytes at the start of the file that hold complete, valid records, if known.
    """

    def __init__(self, message: str, readable_bytes: int | None):
        self.readable_bytes = readable_bytes
        super().__init__(message)


class MessageTypeError(BagError, LookupError):
    """A message type name is malformed, or the type or its ``.msg`` file is not installed."""


class BagWriteError(BagError):
    """A :class:`BagWriter` was used wrongly (unknown topic, wrong message type, closed...)."""


class _DamagedRecord(Exception):
    """A record is complete but its content does not make sense (internal to the scan)."""


#: Exceptions that mean "this record is damaged" while scanning a file.
_DAMAGED_RECORD_ERRORS = (McapError, ValueError, struct.error, ZstdError, RuntimeError,
                          _DamagedRecord)


# --- message types and their definitions --------------------------------------------------------

def message_class(type_name: str) -> type:
    """The rclpy class of ``pkg/msg/Type``, imported from the installed package ``pkg.msg``.

    Raises
    ------
    MessageTypeError
        If the name is not ``pkg/msg/Type`` or the type is not installed.
    """
    package, name = _split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ImportError, AttributeError):
        raise MessageTypeError(
            f"message type {type_name} is not installed (no Python class {package}.msg.{name})"
        ) from None


def message_type_name(msg_class: type) -> str:
    """``pkg/msg/Type`` of an rclpy message class, from its module ``pkg.msg._type``."""
    parts = msg_class.__module__.split(".")
    if len(parts) < 2 or parts[1] != "msg":
        raise MessageTypeError(f"{msg_class!r} is not an rclpy message class")
    return f"{parts[0]}/msg/{msg_class.__name__}"


def ros2msg_schema(type_name: str) -> str:
    """The ``ros2msg`` schema text of a type, assembled as rosbag2 does.

    The type's ``.msg`` text; then, depth first, for each dependency in sorted order and only the
    first time it is met: a newline, 80 ``=``, ``MSG: <dependency as the field spells it>`` (the
    package is added to an unqualified type) and the dependency's text.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``.

    Raises
    ------
    MessageTypeError
        If a ``.msg`` file cannot be found (searched: ``AMENT_PREFIX_PATH``, ``sys.prefix`` and
        the prefix the package's Python module is installed in).
    """
    package, name = _split_type_name(type_name)
    seen: set[str] = set()

    def with_dependencies(package: str, name: str) -> str:
        text = _interface_file(package, name, ".msg").read_text(encoding="utf-8")
        parts = [text]
        for dependency in sorted(_msg_dependencies(text, package)):
            if dependency not in seen:
                seen.add(dependency)
                dependency_package, dependency_name = _split_field_type(dependency)
                parts += ["\n", _DEFINITION_DELIMITER, f"MSG: {dependency}\n",
                          with_dependencies(dependency_package, dependency_name)]
        return "".join(parts)

    return with_dependencies(package, name)


def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` hash of a type from its installed ``<Type>.json``, or ``""`` if absent."""
    package, name = _split_type_name(type_name)
    try:
        path = _interface_file(package, name, ".json")
    except MessageTypeError:
        return ""
    for entry in json.loads(path.read_text(encoding="utf-8")).get("type_hashes", []):
        if entry.get("type_name") == type_name:
            return entry.get("hash_string", "")
    return ""


def _split_type_name(type_name: str) -> tuple[str, str]:
    match = _TYPE_NAME.fullmatch(type_name) if isinstance(type_name, str) else None
    if match is None:
        raise MessageTypeError(
            f"message type name {type_name!r} is not of the form pkg/msg/Type "
            f"(e.g. sensor_msgs/msg/PointCloud2)")
    return match.group(1), match.group(2)


def _split_field_type(field_type: str) -> tuple[str, str]:
    """``pkg/Type`` or ``pkg/msg/Type`` as written in a .msg file -> (package, Type)."""
    parts = field_type.split("/")
    if len(parts) == 2 or (len(parts) == 3 and parts[1] == "msg"):
        return parts[0], parts[-1]
    raise MessageTypeError(f"field type {field_type!r} is not pkg/Type")


def _msg_dependencies(text: str, package: str) -> set[str]:
    """Non-primitive field types of a .msg text, qualified with ``package`` when unqualified."""
    dependencies = set()
    for line in text.splitlines():
        tokens = line.split()
        match = _FIELD_TYPE.fullmatch(tokens[0]) if len(tokens) >= 2 else None
        if match is None or match.group(1) in _PRIMITIVE_TYPES:
            continue  # blank, comment, bounded string or primitive
        field_type = match.group(1)
        dependencies.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return dependencies


def _interface_file(package: str, name: str, suffix: str) -> Path:
    """``<prefix>/share/<package>/msg/<name><suffix>`` in the first prefix that has it."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    try:
        module_dir = Path(next(iter(importlib.import_module(package).__path__)))
        # <prefix>/lib/pythonX.Y/site-packages/<package>: pip wheels, colcon and apt alike
        prefixes.append(module_dir.resolve().parents[3])
    except (ImportError, StopIteration, IndexError):
        pass
    candidates = [prefix / "share" / package / "msg" / f"{name}{suffix}" for prefix in prefixes]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise MessageTypeError(
        f"definition of {package}/msg/{name} not found; searched "
        f"{', '.join(str(c) for c in candidates)}")


# --- QoS ---------------------------------------------------------------------------------------

def qos_profiles_to_yaml(profiles: Sequence[QoSProfile]) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML (Jazzy: policy names, durations as sec/nsec)."""
    entries = [{
        "history": HistoryPolicy(profile.history).name.lower(),
        "depth": int(profile.depth),
        "reliability": ReliabilityPolicy(profile.reliability).name.lower(),
        "durability": DurabilityPolicy(profile.durability).name.lower(),
        "deadline": _duration_to_yaml(profile.deadline),
        "lifespan": _duration_to_yaml(profile.lifespan),
        "liveliness": LivelinessPolicy(profile.liveliness).name.lower(),
        "liveliness_lease_duration": _duration_to_yaml(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    } for profile in profiles]
    return yaml.safe_dump(entries, sort_keys=False)


def qos_profiles_from_yaml(text: str) -> list[QoSProfile]:
    """Parse ``offered_qos_profiles`` (Jazzy names or pre-Iron integers); ``""`` gives ``[]``.

    Raises
    ------
    BagFormatError
        If the text is not such a YAML list.
    """
    if not text.strip():
        return []
    try:
        return [QoSProfile(
            history=_policy(HistoryPolicy, entry["history"]),
            depth=int(entry["depth"]),
            reliability=_policy(ReliabilityPolicy, entry["reliability"]),
            durability=_policy(DurabilityPolicy, entry["durability"]),
            deadline=_duration_from_yaml(entry["deadline"]),
            lifespan=_duration_from_yaml(entry["lifespan"]),
            liveliness=_policy(LivelinessPolicy, entry["liveliness"]),
            liveliness_lease_duration=_duration_from_yaml(entry["liveliness_lease_duration"]),
            avoid_ros_namespace_conventions=bool(entry["avoid_ros_namespace_conventions"]),
        ) for entry in yaml.safe_load(text)]
    except (yaml.YAMLError, TypeError, KeyError, ValueError) as error:
        raise BagFormatError(f"offered_qos_profiles is not a rosbag2 QoS list: {error}") from None


def _duration_to_yaml(duration: Duration) -> dict[str, int]:
    seconds, nanoseconds = divmod(duration.nanoseconds, _NS_PER_S)
    return {"sec": seconds, "nsec": nanoseconds}


def _duration_from_yaml(node: dict[str, int]) -> Duration:
    return Duration(nanoseconds=int(node["sec"]) * _NS_PER_S + int(node["nsec"]))


def _policy(enum: type, value: Any) -> Any:
    return enum(value) if isinstance(value, int) else enum[str(value).upper()]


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

    Deliberately not an ``io.RawIOBase``: the mcap writer would wrap one in a buffer, and then a
    finished chunk could sit in user space when the process is killed.
    """

    def __init__(self, path: Path):
        try:
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
            self._fd = os.open(path, flags, 0o644)
        except FileExistsError:
            raise BagExistsError(f"{path} exists; pass overwrite=True to replace it") from None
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
                 max_duration_s: float | None = None):
        self._path = Path(path)
        self._chunk_size = _positive_int("chunk_size", chunk_size)
        self._max_bytes = None if max_bytes is None else _positive_int("max_bytes", max_bytes)
        if max_duration_s is not None and not (isinstance(max_duration_s, (int, float))
                                               and 0 < max_duration_s < float("inf")):
            raise ParameterError("max_duration_s", max_duration_s, "> 0 s, finite")
        self._max_duration_ns = (None if max_duration_s is None
                                 else round(max_duration_s * _NS_PER_S))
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

    def add_topic(self, topic: str, msg_type: str | type, qos: QoSProfile | Sequence[QoSProfile]
                  | None = None) -> None:
        """Declare a topic before writing to it.

        Parameters
        ----------
        topic : str
            Absolute topic name, e.g. ``/gear/samples``.
        msg_type : str or type
            ``pkg/msg/Type`` or the rclpy message class.
        qos : QoSProfile or sequence of QoSProfile, optional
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
        profiles = [QoSProfile(depth=10)] if qos is None else (
            [qos] if isinstance(qos, QoSProfile) else list(qos))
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
            data = serialize_message(message)
        else:
            raise BagWriteError(f"topic {topic} has type {spec.type_name}, got a "
                                f"{type(message).__module__}.{type(message).__qualname__}")
        log_time = _time_ns("log_time_ns", log_time_ns)
        publish_time = log_time if publish_time_ns is None else _time_ns("publish_time_ns",
                                                                          publish_time_ns)
        record_size = _MESSAGE_RECORD_OVERHEAD + len(data)
        if self._file_message_count and self._file_is_full(log_time, record_size):
            self._finish_file()
            self._open_next_file()
        if self._file_message_count == 0:
            self._file_start_ns = log_time
        self._mcap.add_message(self._channel_ids[topic], log_time, data, publish_time)
        self._messages_written += 1
        self._file_message_count += 1
        self._pending_bytes += record_size
        if self._file.position != self._position_after_last_chunk:
            # The mcap writer closed a chunk (this message is its last) and it is on disk.
            self._position_after_last_chunk = self._file.position
            self._messages_on_disk = self._messages_written
            self._pending_bytes = 0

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

    def _remove_or_refuse_existing(self, overwrite: bool) -> None:
        if self._splits:
            part = re.compile(re.escape(self._path.stem) + r"_\d+" + re.escape(self._path.suffix))
            existing = sorted(p for p in self._path.parent.iterdir() if part.fullmatch(p.name))
        else:
            existing = [self._path] if os.path.lexists(self._path) else []
        if not existing:
            return
        if not overwrite:
            raise BagExistsError(f"{', '.join(str(p) for p in existing)} already exist(s); "
                                 f"pass overwrite=True to replace")
        for path in existing:
            if path.is_dir():
                raise BagExistsError(f"{path} is a directory; it is not replaced")
            path.unlink()

    def _open_next_file(self) -> None:
        path = (self._path.with_name(f"{self._path.stem}_{len(self._paths)}{self._path.suffix}")
                if self._splits else self._path)
        self._file = _UnbufferedFile(path)
        self._paths.append(path)
        # The writer's own size trigger decides the chunks; write() notices them by the position.
        self._mcap = Writer(self._file, chunk_size=self._chunk_size,
                            compression=CompressionType.ZSTD)
        self._mcap.start(profile=PROFILE, library=f"gear_vibration_sim {__version__}")
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._file_message_count = 0
        self._file_start_ns = 0
        self._pending_bytes = 0
        self._position_after_last_chunk = self._file.position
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
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= _MAX_TIME_NS:
        raise BagWriteError(f"{name} = {value!r} must be an integer in [0, 2**64) ns")
    return value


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
                        f"(was its recorder killed?); open it with recover=True to read the "
                        f"{sum(scanned.counts.values())} messages before that point",
                        readable_bytes=scanned.readable_end)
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
        return offset + _RECORD_HEADER.size + len(content)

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
        earliest = _MAX_TIME_NS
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
    while offset + _RECORD_HEADER.size <= size:
        file.seek(offset)
        opcode, length = _RECORD_HEADER.unpack(file.read(_RECORD_HEADER.size))
        if length > size - offset - _RECORD_HEADER.size:
            return  # the record runs past the end of the file
        yield offset, opcode, file.read(length)
        offset += _RECORD_HEADER.size + length


def _scan(file: io.BufferedReader, data_start: int, size: int) -> _ScanResult:
    """Read the data section record by record until its end or the first unusable record."""
    result = _ScanResult(schemas={}, channels={}, counts={}, units=[], start_ns=_MAX_TIME_NS,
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
            result.readable_end = offset + _RECORD_HEADER.size + len(content)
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
    opcode, length = _RECORD_HEADER.unpack(file.read(_RECORD_HEADER.size))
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
        if _TYPE_NAME.fullmatch(schema.name) is None:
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
