"""Offline crack analysis of MCAP recordings, and baselines learned from healthy recordings.

The recording is judged by the node's own code (:class:`gear_monitor.monitor_node.StreamMonitor`
around :class:`~gear_monitor.detector.CrackDetector`): the blocks of the ``vibration/block``
topic in recorded order, under the operating point of the simulator's statuses recorded on
``/diagnostics`` (or one given by the caller). The differences from a live run: samples are fed
to the detector half a second at a time (same verdicts, half the cost) and nothing is lost in
transport.

Reading. A recording of the simulator holds five 1 kHz dashboard messages for every 20 block
samples, about 300,000 messages a minute; parsing every record, as a plain MCAP reader does,
costs more than the analysis itself. The blocks and statuses are therefore located through the
file's message indexes and cut out of their chunks without touching the other records, and each
chunk is decompressed and CRC-checked in a worker thread while the previous one is analysed (zstd
and zlib release the GIL). A file without usable indexes (a recording whose recorder was killed,
read with ``recover=True``) is read record by record with
:class:`~gear_vibration_sim.mcap_io.BagReader` instead.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import struct
import time
import zlib
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, NamedTuple, Sequence

import zstandard
from diagnostic_msgs.msg import DiagnosticArray
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Chunk, ChunkIndex, MessageIndex
from mcap.summary import Summary
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2

from gear_monitor.detection.alarms import AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import Baseline, OperatingPoint
from gear_monitor.detection.detector import DetectorConfig, DetectorEvent, Event, WindowResult
from gear_monitor.detection.resampling import StreamEvent
from gear_monitor.errors import MonitorError
from gear_monitor.nodes.monitor_node import MonitorUpdate, StreamMonitor
from gear_vibration_sim.bag.errors import BagFormatError, BagTruncatedError
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.messages.block_msg import BlockFormatError, SampleBlock, msg_to_block
from gear_vibration_sim.messages.topics import BLOCK_TOPIC, DIAGNOSTICS_TOPIC, diagnostic_name
from gear_vibration_sim.units import NS_PER_S

#: Samples fed to the detector per call (half a second at 20 kHz).
BATCH_SAMPLES = 10_000
#: Chunks decompressed ahead of the one being analysed.
_PREFETCH_CHUNKS = 2
_BLOCK_TYPE = "sensor_msgs/msg/PointCloud2"
_RECORD_HEADER = struct.Struct("<BQ")
#: Message record: channel id, sequence, log time and publish time before the payload.
_MESSAGE_PREFIX = struct.Struct("<HIQQ")
_UINT32 = struct.Struct("<I")
_INT32 = struct.Struct("<i")
#: CDR encapsulation header of a little-endian plain CDR payload (rclpy's).
_CDR_LITTLE_ENDIAN = b"\x00\x01"


class RecordingError(MonitorError):
    """A recording cannot be analysed: no block topic, no operating point, too short..."""


def find_block_topic(reader: BagReader, topic: str | None = None) -> str:
    """The block topic of a recording: ``topic`` if given, else the only ``.../vibration/block``.

    Raises
    ------
    RecordingError
        If there is no such topic, several (without ``topic``), or it is not a PointCloud2.
    """
    topics = reader.topics
    if topic is None:
        candidates = sorted(name for name in topics if name.rstrip("/").endswith(BLOCK_TOPIC))
        if not candidates:
            raise RecordingError(f"{reader.path} has no {BLOCK_TOPIC} topic (topics: "
                                 f"{', '.join(sorted(topics)) or 'none'})")
        if len(candidates) > 1:
            raise RecordingError(f"{reader.path} has several block topics ({', '.join(candidates)})"
                                 f": choose one")
        topic = candidates[0]
    if topic not in topics:
        raise RecordingError(f"{reader.path} has no topic {topic} (topics: "
                             f"{', '.join(sorted(topics)) or 'none'})")
    if topics[topic].type_name != _BLOCK_TYPE:
        raise RecordingError(f"{topic} in {reader.path} is {topics[topic].type_name}, not "
                             f"{_BLOCK_TYPE}")
    if topics[topic].message_count == 0:
        raise RecordingError(f"{topic} in {reader.path} holds no messages")
    return topic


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
    header = stream.read(_RECORD_HEADER.size)
    if len(header) == _RECORD_HEADER.size:
        found, length = _RECORD_HEADER.unpack(header)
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
        opcode, length = _RECORD_HEADER.unpack_from(records, offset)
        start = offset + _RECORD_HEADER.size + _MESSAGE_PREFIX.size
        end = offset + _RECORD_HEADER.size + length
        if opcode != Opcode.MESSAGE or end > len(records):
            raise BagTruncatedError(f"{path}: message index of {topic} points outside its chunk",
                                    readable_bytes=None)
        yield topic, records[start:end]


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


@dataclass(frozen=True)
class Analysis:
    """The verdicts of the crack detector over one recording.

    Attributes
    ----------
    recording : str
        The file.
    topic : str
        Block topic analysed.
    gearbox : str
        Gearbox (blocks' ``frame_id``) whose simulator status gave the operating point.
    start_stamp_ns : int
        Stamp of the first sample analysed; the ``time_s`` of :meth:`as_dict` count from it.
    config : DetectorConfig
        Detector parameters.
    baseline : Baseline or None
        Baseline the windows were judged against (``None`` if none was given or learned).
    baseline_source : str
        Where it came from (a file, or ``"learned from the recording"``).
    windows : list of WindowResult
        Every window's verdict, in time order (times are ROS time in s).
    events : list
        Stream events, detector events and alarm transitions, in time order.
    blocks, samples : int
        Blocks and samples read.
    wall_s : float
        Time the analysis took.
    """

    recording: str
    topic: str
    gearbox: str
    start_stamp_ns: int
    config: DetectorConfig
    baseline: Baseline | None
    baseline_source: str
    windows: list[WindowResult]
    events: list[Event]
    blocks: int
    samples: int
    wall_s: float

    @property
    def transitions(self) -> list[AlarmTransition]:
        """Alarm level changes, in time order."""
        return [event for event in self.events if isinstance(event, AlarmTransition)]

    def relative_s(self, time_s: float) -> float:
        """A ROS time in s as seconds since the first sample analysed."""
        return time_s - self.start_stamp_ns / NS_PER_S

    def as_dict(self) -> dict[str, Any]:
        """Everything as JSON-ready data; times in s since the first sample, NaN as null."""
        relative = self.relative_s
        alarms = [t for t in self.transitions if t.level.is_alarm]
        levels = [w.level for w in self.windows]
        order = (AlarmLevel.NOT_APPLICABLE, AlarmLevel.OK, AlarmLevel.WARN, AlarmLevel.ERROR)
        return _finite({
            "recording": self.recording, "topic": self.topic, "gearbox": self.gearbox,
            "start_stamp_ns": self.start_stamp_ns, "blocks": self.blocks,
            "samples": self.samples, "wall_s": self.wall_s,
            "config": dataclasses.asdict(self.config),
            "baseline": None if self.baseline is None else {
                "source": self.baseline_source, "channel": self.baseline.channel,
                "speed_rpm": self.baseline.operating_point.speed_rpm,
                "torque_Nm": self.baseline.operating_point.torque_Nm,
                "revolution_count": self.baseline.revolution_count,
                "window_revolutions": self.baseline.window_revolutions,
                "hop_revolutions": self.baseline.hop_revolutions},
            "summary": {
                "windows": len(self.windows),
                "highest_level": max(levels, key=order.index).value if levels else None,
                "final_level": levels[-1].value if levels else None,
                "first_alarm_time_s": relative(alarms[0].time_s) if alarms else None,
                "transitions": len(self.transitions)},
            "windows": [{
                "start_time_s": relative(w.start_time_s), "end_time_s": relative(w.end_time_s),
                "speed_rpm": w.speed_rpm, "level": w.level.value, "severity": w.severity,
                "score": w.score, "fired": list(w.fired), "indicators": w.indicators.as_dict(),
                "z_scores": w.z_scores.as_dict()}
                for w in self.windows],
            "transitions": [{
                "time_s": relative(t.time_s), "previous": t.previous.value, "level": t.level.value,
                "severity": t.severity, "fired": list(t.fired), "reason": t.reason}
                for t in self.transitions],
            "events": [{"kind": e.kind.value, "time_s": relative(e.time_s), "message": e.message}
                       for e in self.events if isinstance(e, (StreamEvent, DetectorEvent))],
        })

    def plot(self, path: str | os.PathLike) -> None:
        """Draw ``|z|`` of every indicator over time, alarm levels shaded, thresholds dashed."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np

        fig, ax = plt.subplots(figsize=(11, 5))
        ends = np.array([self.relative_s(w.end_time_s) for w in self.windows])
        if len(ends):
            z = np.abs(np.array([w.z_scores.as_array() for w in self.windows]))
            for column, name in enumerate(self.windows[0].z_scores.as_dict()):
                ax.plot(ends, np.maximum(z[:, column], 1e-2), lw=1, label=name)
            shades = {AlarmLevel.WARN: ("orange", "WARN"), AlarmLevel.ERROR: ("red", "ERROR"),
                      AlarmLevel.NOT_APPLICABLE: ("grey", "baseline not applicable")}
            labelled = set()
            hop_s = float(np.median(np.diff(ends))) if len(ends) > 1 else 0.0
            for window, end in zip(self.windows, ends):
                if window.level in shades:
                    colour, label = shades[window.level]
                    ax.axvspan(end - hop_s, end, color=colour, alpha=0.2, lw=0,
                               label=None if label in labelled else label)
                    labelled.add(label)
        alarm = self.config.alarm
        for threshold, label in ((alarm.k_warn, "k_warn"), (alarm.k_error, "k_error"),
                                 (alarm.k_immediate, "k_immediate")):
            ax.axhline(threshold, color="k", ls="--", lw=0.8)
            ax.annotate(label, (0.0, threshold), xycoords=("axes fraction", "data"),
                        fontsize="x-small", va="bottom")
        ax.set_yscale("log")
        ax.set_xlabel(f"time since the first sample, s ({self.topic})")
        ax.set_ylabel(f"|z-score| of the indicators ({self.config.channel})")
        ax.set_title(f"{Path(self.recording).name}: {len(self.windows)} windows, "
                     f"{len(self.transitions)} alarm transitions", fontsize="medium")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="x-small", ncol=3, loc="upper left")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float (NaN score, infinite threshold) as None, for JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    return value


def analyze_recording(path: str | os.PathLike, config: DetectorConfig | None = None, *,
                      baseline: Baseline | None = None, baseline_source: str = "",
                      operating_point: OperatingPoint | None = None, topic: str | None = None,
                      gearbox: str | None = None, recover: bool = False,
                      until_learned: bool = False) -> Analysis:
    """Run the crack detector over a recording.

    Parameters
    ----------
    path : str or os.PathLike
        The ``.mcap`` file.
    config : DetectorConfig, optional
        Detector parameters (default :class:`DetectorConfig`).
    baseline : Baseline, optional
        Judge against this baseline; without one, it is learned from the start of the recording.
    baseline_source : str
        Description of ``baseline`` for the report.
    operating_point : OperatingPoint, optional
        Operating point of the whole recording; default: the simulator's recorded statuses.
    topic : str, optional
        Block topic (default: the recording's only ``.../vibration/block``).
    gearbox : str, optional
        Gearbox whose status gives the operating point (default: the blocks' ``frame_id``).
    recover : bool
        Read a recording whose recorder was killed (see :class:`BagReader`).
    until_learned : bool
        Stop as soon as a baseline has been learned (see :func:`learn_baseline`).

    Raises
    ------
    RecordingError
        No (single) block topic, no operating point, no blocks.
    BagError
        The file is missing, not a ROS 2 MCAP, truncated or damaged.
    BaselineMismatchError
        ``baseline`` was learned with another channel, resolution or window.
    BlockFormatError
        A block is not a sample table or lacks the channel.
    """
    started = time.perf_counter()
    config = DetectorConfig() if config is None else config
    with BagReader(path, recover=recover) as reader:
        topic = find_block_topic(reader, topic)
        statuses_recorded = DIAGNOSTICS_TOPIC in reader.topics
    if operating_point is None and not statuses_recorded:
        raise RecordingError(f"{path} has no {DIAGNOSTICS_TOPIC} topic to take the operating "
                             f"point from: give the speed and torque")
    wanted = [topic] if operating_point is not None else [topic, DIAGNOSTICS_TOPIC]
    monitor: StreamMonitor | None = None
    early_statuses: list[DiagnosticArray] = []
    windows: list[WindowResult] = []
    events: list[Event] = []
    blocks = samples = 0
    start_stamp_ns = 0

    def collect(update: MonitorUpdate) -> None:
        windows.extend(update.results)
        events.extend(update.events)

    for name, payload in recorded_messages(path, wanted, recover=recover):
        if name == DIAGNOSTICS_TOPIC:
            status = deserialize_message(payload, DiagnosticArray)
            if monitor is None:
                early_statuses.append(status)
            else:
                collect(monitor.on_status(status))
            continue
        block = decode_block(payload)
        if monitor is None:
            gearbox = gearbox or block.frame_id
            monitor = StreamMonitor(config, baseline, gearbox=gearbox,
                                    operating_point=operating_point, batch_samples=BATCH_SAMPLES)
            start_stamp_ns = block.stamp_ns
            for status in early_statuses:
                collect(monitor.on_status(status))
        collect(monitor.on_block(block))
        blocks += 1
        samples += block.n_samples
        if until_learned and monitor.detector.baseline is not None:
            break
    if monitor is None:
        raise RecordingError(f"{topic} in {path} holds no blocks")
    collect(monitor.finish())
    if monitor.operating_point is None and not windows:
        raise RecordingError(
            f"{path}: no operating point for gearbox {gearbox!r}: {DIAGNOSTICS_TOPIC} holds no "
            f"status {diagnostic_name(gearbox)!r} with speed_rpm and torque_Nm; give the speed "
            f"and torque (or the gearbox)")
    detector = monitor.detector
    learned = baseline is None and detector.baseline is not None
    return Analysis(
        recording=os.fspath(path), topic=topic, gearbox=gearbox, start_stamp_ns=start_stamp_ns,
        config=config, baseline=detector.baseline,
        baseline_source="learned from the recording" if learned else baseline_source,
        windows=windows, events=events, blocks=blocks, samples=samples,
        wall_s=time.perf_counter() - started)


def learn_baseline(path: str | os.PathLike, config: DetectorConfig | None = None, *,
                   operating_point: OperatingPoint | None = None, topic: str | None = None,
                   gearbox: str | None = None, recover: bool = False) -> Baseline:
    """Learn a baseline from the start of a healthy recording, as the node would.

    The first ``settle_revolutions`` revolutions are skipped and the next
    ``baseline_revolutions`` averaged (learning starts again if the operating point changes).
    Parameters as for :func:`analyze_recording`.

    Raises
    ------
    RecordingError
        If the recording ends before the baseline is complete, or as :func:`analyze_recording`.
    """
    config = DetectorConfig() if config is None else config
    analysis = analyze_recording(path, config, operating_point=operating_point, topic=topic,
                                 gearbox=gearbox, recover=recover, until_learned=True)
    if analysis.baseline is None:
        raise RecordingError(
            f"{path} is too short for a baseline: {config.settle_revolutions} settling and "
            f"{config.baseline_revolutions} baseline revolutions are needed (after every "
            f"discontinuity or operating-point change), the recording holds "
            f"{analysis.samples} samples in {analysis.blocks} blocks")
    return analysis.baseline
