"""The simulator's topics and the messages it publishes, built from sample blocks (no node here).

Topic names are relative, so ``--ros-args -r __ns:=/gearbox1`` moves all of them except
``/diagnostics`` (absolute, as diagnostic aggregators expect):

* ``vibration/sensors`` (``sensor_msgs/PointCloud2``): what an installation measures, the
  channels of :data:`~gear_vibration_sim.numerics.channels.SENSOR_CHANNELS` (index, time, shaft
  angle, an accelerometer on each bearing housing) of one block, in the layout of
  :mod:`.block_msg`, stamped with the first sample's acquisition time; what the monitor and the
  dashboard read;
* ``vibration/block`` (``sensor_msgs/PointCloud2``): every channel of the same block, the model's
  whole state (displacements, forces, stiffness: ground truth no sensor gives);
* ``dashboard/levels/<channel>`` (``geometry_msgs/Vector3Stamped``), one per channel of
  :data:`~gear_vibration_sim.numerics.revolution_levels.LEVEL_CHANNELS` (each wheel's three
  accelerations and the mesh deflection): once per pinion revolution, ``x`` = RMS, ``y`` = peak,
  ``z`` = crest factor of that revolution's full-band samples, in the channel's unit (the crest
  factor is a ratio); ``header.stamp`` is the tach pulse that ends the revolution;
* ``tach`` (``sensor_msgs/TimeReference``): once per pinion revolution;
* ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``): 1 Hz status, built by the node and the
  offline writer with :func:`diagnostics_message`;
* ``sim/truth`` (``diagnostic_msgs/DiagnosticArray``): the simulator's true state, published when
  it changes and repeated once a second, stamped with the sample it took effect at (built by
  :class:`~.diagnostics.TruthTracker`; transient local, depth 1: a late subscriber gets the
  state in force).

Time stamps. Sample ``k`` of a run was acquired at ``start_stamp_ns + k / sample_rate`` (exact
integer arithmetic, rounded to the nanosecond), whatever clock the start stamp comes from.

Dashboard levels. A dashboard (the project's, Foxglove, PlotJuggler) plots a few numbers per
revolution usefully; it cannot plot a 25.6 kHz stream, and means of a few samples (this node's
earlier dashboard streams, at 800 Hz) average away the mesh vibration and its peaks while
costing most of the node's messages. The levels are computed on the full band
(:mod:`~gear_vibration_sim.numerics.revolution_levels`); the waveform itself is only in the
block stream. A revolution's levels are published with the block in which it ends; the
revolution in progress when a run ends is never published.

Tach. A pulse is the instant the nominal pinion angle wraps from ``2 pi`` to 0, interpolated
linearly between the two samples around the wrap (exact for a constant speed between them). The
angle only grows, so a wrap is a sample whose angle is below its predecessor's; the predecessor of
a block's first sample is the previous block's last, so a wrap at a block boundary gives exactly one
pulse. The run starts at angle 0, which counts as a pulse at the first sample. Detection needs less
than half a revolution per sample, i.e. ``speed_rpm / 60 < sample_rate / 2``: 333 Hz at 20 000 rpm,
so any sample rate from 1 kHz up. ``header.stamp`` is the publish stamp, the instant the block that
reveals the pulse is complete (``(start_index + n) / sample_rate``), which is when the node
publishes it; ``time_ref`` is the pulse instant; ``source`` is ``"pinion"``.

QoS. Every publisher is reliable, keep-last, volatile (REP 2003: a reliable publisher serves both
reliable and best-effort subscribers, e.g. ``qos_profile_sensor_data``). The histories hold one
second of messages, the most the node publishes in one catch-up burst, so a reliable subscriber
that keeps up never loses a message even when the node catches up. The exception is ``sim/truth``:
transient local with depth 1, a latched state rather than a stream.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import PointCloud2, TimeReference

from gear_vibration_sim.bag.qos import OfferedQos
from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX, CHANNEL_NAMES, SENSOR_CHANNELS
from gear_vibration_sim.numerics.engine import SimulationBlock, StreamingEngine
from gear_vibration_sim.numerics.limits import MAX_SPEED_RPM
from gear_vibration_sim.numerics.revolution_levels import LEVEL_CHANNELS, RevolutionLevels
from gear_vibration_sim.units import NS_PER_S

from .block_cdr import BlockCdrEncoder
from .cdr import CDR_LITTLE_ENDIAN_HEADER

BLOCK_TOPIC = "vibration/block"
SENSOR_TOPIC = "vibration/sensors"
LEVELS_NAMESPACE = "dashboard/levels"
TACH_TOPIC = "tach"
DIAGNOSTICS_TOPIC = "/diagnostics"
TRUTH_TOPIC = "sim/truth"

def fleet_namespace(gearbox: int) -> str:
    """Namespace of gearbox ``gearbox`` (1-based) of a fleet: ``/gearbox1``, ``/gearbox2``... (the
    demo's, ``gear-sim run --gearboxes``'); its gearbox name is the namespace without the slash."""
    return f"/gearbox{gearbox}"


def level_topic(channel: str) -> str:
    """Topic of the per-revolution levels of ``channel``: ``dashboard/levels/<channel>``."""
    return f"{LEVELS_NAMESPACE}/{channel}"


#: The level topics, in the order of ``LEVEL_CHANNELS``.
LEVEL_TOPICS: tuple[str, ...] = tuple(level_topic(name) for name in LEVEL_CHANNELS)
TACH_SOURCE = "pinion"
#: Longest burst of messages the node publishes in one timer tick, in simulated seconds; every
#: history depth covers it.
BURST_S = 1.0

_TWO_PI = 2.0 * math.pi

_ANGLE_COLUMN = CHANNEL_INDEX["pinion_angle_rad"]
_SENSOR_COLUMNS = [CHANNEL_INDEX[name] for name in SENSOR_CHANNELS]


#: How long a reader of a sensor channel waits, while only a block stream of a gearbox is on the
#: graph, before it reads that stream (a simulator or a recording from before the sensor stream):
#: discovery may announce a simulator's block publisher before its sensor publisher.
SENSOR_FALLBACK_S = 2.0


def stream_topic(channel: str) -> str:
    """The topic a reader of ``channel`` subscribes to: the sensor stream if it carries the
    channel, else the block stream (a reader of the sensors receives about a quarter of the bytes)."""
    return SENSOR_TOPIC if channel in SENSOR_CHANNELS else BLOCK_TOPIC


def stream_to_read(channel: str, *, sensors_published: bool, sensorless_s: float) -> str:
    """The stream a live reader of ``channel`` reads: :func:`stream_topic`, except the block stream
    once a gearbox has published no sensor stream for :data:`SENSOR_FALLBACK_S` while it published
    its block stream (``sensorless_s``: for how long so far)."""
    topic = stream_topic(channel)
    if topic == SENSOR_TOPIC and not sensors_published and sensorless_s >= SENSOR_FALLBACK_S:
        return BLOCK_TOPIC
    return topic


@dataclass(frozen=True)
class TopicSpec:
    """One published topic: relative (or absolute) name, message class and offered QoS."""

    name: str
    msg_type: type
    qos: OfferedQos


def _reliable(depth: int) -> OfferedQos:
    return OfferedQos(depth=max(1, depth))


def topic_layout(sample_rate_hz: float, block_samples: int) -> tuple[TopicSpec, ...]:
    """Every topic the simulator publishes, with the QoS it offers.

    Parameters
    ----------
    sample_rate_hz : float
        Output sample rate.
    block_samples : int
        Samples per block message.
    """
    block_depth = math.ceil(BURST_S * sample_rate_hz / block_samples)
    per_revolution = _reliable(math.ceil(BURST_S * MAX_SPEED_RPM / 60.0))
    return (
        TopicSpec(BLOCK_TOPIC, PointCloud2, _reliable(block_depth)),
        TopicSpec(SENSOR_TOPIC, PointCloud2, _reliable(block_depth)),
        *(TopicSpec(topic, Vector3Stamped, per_revolution) for topic in LEVEL_TOPICS),
        TopicSpec(TACH_TOPIC, TimeReference, per_revolution),
        # rclpy's default depth, as diagnostic_updater publishers use.
        TopicSpec(DIAGNOSTICS_TOPIC, DiagnosticArray, _reliable(10)),
        TopicSpec(TRUTH_TOPIC, DiagnosticArray, OfferedQos(depth=1, durability="transient_local")),
    )


def published_topics() -> tuple[str, ...]:
    """Names of every topic the simulator publishes, as in :func:`topic_layout`."""
    return tuple(spec.name for spec in topic_layout(1.0, 1))


class Vector3StampedCdr:
    """Serialize many ``geometry_msgs/Vector3Stamped`` messages of one frame at once, with numpy
    instead of an rclpy object per message (the offline writer writes the bytes as they are).

    The layout is the one rclpy's serializer writes (CDR, little endian, XCDR1 alignment counted
    from the end of the 4-byte encapsulation header): ``int32 sec, uint32 nanosec, uint32 length,
    frame_id bytes + NUL``, zero padding to a multiple of 8, then ``x, y, z`` as float64.

    Parameters
    ----------
    frame_id : str
    """

    _VALUES = 3                                   # x, y, z

    def __init__(self, frame_id: str):
        frame = frame_id.encode("utf-8") + b"\0"
        body_header = 12 + len(frame)                 # sec, nanosec, string length, string
        values_offset = 4 + body_header + (-body_header % 8)
        self._dtype = np.dtype({
            "names": ["encapsulation", "sec", "nanosec", "frame_length", "frame", "values"],
            "formats": ["V4", "<i4", "<u4", "<u4", f"V{len(frame)}", ("<f8", (self._VALUES,))],
            "offsets": [0, 4, 8, 12, 16, values_offset],
            "itemsize": values_offset + 8 * self._VALUES})
        template = np.zeros((), self._dtype)
        template["encapsulation"] = CDR_LITTLE_ENDIAN_HEADER
        template["frame_length"] = len(frame)
        template["frame"] = frame
        self._template = template.tobytes()

    def encode(self, stamps_ns: list[int], values: np.ndarray) -> list[bytes]:
        """One serialized message per stamp (ns) and row of ``values``."""
        # Copies of the template's bytes: np.full would leave the padding uninitialised.
        records = np.frombuffer(bytearray(self._template * len(stamps_ns)), self._dtype)
        records["sec"], records["nanosec"] = np.divmod(np.array(stamps_ns, dtype=np.int64), NS_PER_S)
        records["values"] = values
        data = records.tobytes()
        size = self._dtype.itemsize
        return [data[offset:offset + size] for offset in range(0, len(data), size)]


class TimeReferenceCdr:
    """Serialize ``sensor_msgs/TimeReference`` messages of one frame and source without rclpy
    objects (building the message, its header and two ``Time`` objects costs more than the rest
    of a tach pulse). Layout as rclpy writes it: ``int32 sec, uint32 nanosec, uint32 length,
    frame_id bytes + NUL``, zero padding to a multiple of 4, ``time_ref`` (``int32, uint32``),
    then ``source`` as a string.

    Parameters
    ----------
    frame_id, source : str
    """

    _TIME = struct.Struct("<iI")

    def __init__(self, frame_id: str, source: str):
        frame = frame_id.encode("utf-8") + b"\0"
        body = 8 + 4 + len(frame)
        self._head = CDR_LITTLE_ENDIAN_HEADER + bytes(8) + struct.pack("<I", len(frame)) + frame \
            + bytes(-body % 4)
        source_bytes = source.encode("utf-8") + b"\0"
        self._tail = struct.pack("<I", len(source_bytes)) + source_bytes

    def encode(self, stamp_ns: int, time_ref_ns: int) -> bytes:
        """The message stamped ``stamp_ns`` (ns) whose ``time_ref`` is ``time_ref_ns`` (ns)."""
        message = bytearray(self._head)
        self._TIME.pack_into(message, 4, *divmod(stamp_ns, NS_PER_S))
        return bytes(message) + self._TIME.pack(*divmod(time_ref_ns, NS_PER_S)) + self._tail


class BlockSequenceError(GearSimError, ValueError):
    """A block given to :class:`MessageBuilder` does not continue the stream it is building."""


class MessageBuilder:
    """Turn consecutive sample blocks into the serialized messages of every topic.

    The node and the offline writer both use it, so live and recorded streams are the same. It
    keeps the state that spans blocks (the revolution in progress, the last pinion angle), so
    blocks must be given in order without gaps.

    Parameters
    ----------
    frame_id : str
        Gearbox name, written to every ``header.frame_id``.
    start_stamp_ns : int
        Stamp of sample 0 of the run, ns.
    sample_rate_hz : float
        Sample rate of the blocks.
    """

    def __init__(self, frame_id: str, start_stamp_ns: int, *, sample_rate_hz: float):
        self.frame_id = frame_id
        self.sample_rate_hz = float(sample_rate_hz)
        self.start_stamp_ns = int(start_stamp_ns)
        # Exact rational rate so stamps do not drift over long runs (k * 1e9 exceeds 2**53).
        rate = Fraction(self.sample_rate_hz)
        self._ns_numerator = NS_PER_S * rate.denominator
        self._ns_denominator = rate.numerator
        self._block_cdr = BlockCdrEncoder(frame_id, CHANNEL_NAMES)
        self._sensor_cdr = BlockCdrEncoder(frame_id, SENSOR_CHANNELS)
        self._tach_cdr = TimeReferenceCdr(frame_id, TACH_SOURCE)
        self._vector_cdr = Vector3StampedCdr(frame_id)
        self._levels = RevolutionLevels()
        self._next_index: int | None = None
        self._last_angle: float | None = None

    @classmethod
    def for_engine(cls, engine: StreamingEngine, frame_id: str, start_stamp_ns: int) -> "MessageBuilder":
        """A builder for the blocks of ``engine`` (its sample rate)."""
        return cls(frame_id, start_stamp_ns, sample_rate_hz=engine.sample_rate)

    def sample_stamp_ns(self, sample_index: int) -> int:
        """Acquisition stamp of sample ``sample_index``, ns (rounded to the ns)."""
        numerator = sample_index * self._ns_numerator
        return self.start_stamp_ns + (2 * numerator + self._ns_denominator) // (2 * self._ns_denominator)

    def build(self, block: SimulationBlock, *, levels: bool = True,
              state: bool = True) -> list[tuple[str, bytes, int]]:
        """The messages of one block: the block, its sensor channels, the levels of the
        revolutions it completes and its tach pulses.

        Parameters
        ----------
        block : SimulationBlock
            The block that follows the previous one given (any length).
        state : bool
            Whether to build the ``vibration/block`` message (every channel); the sensor
            message is always built.
        levels : bool
            Whether to compute the level topics' messages. Without them the revolution in
            progress is forgotten, so levels asked for again start with the next whole
            revolution.

        Returns
        -------
        list of (topic, data, stamp_ns)
            Relative topic name, the serialized (CDR) message, which ``Publisher.publish`` and
            :meth:`~gear_vibration_sim.bag.writer.BagWriter.write` take as it is (decode it with
            ``rclpy.serialization.deserialize_message`` and the type of :func:`topic_layout`),
            and its ``header.stamp`` in ns (the time an offline recording logs it at). The block
            comes first, then its sensor channels, then each level topic in time order, then the
            tach pulses.

        Raises
        ------
        BlockSequenceError
            If the block does not follow the previous one or has another sample rate.
        """
        return [(topic, data, stamp_ns)
                for topic, datas, stamps in self.build_batches(block, levels=levels, state=state)
                for data, stamp_ns in zip(datas, stamps)]

    def build_batches(self, block: SimulationBlock, *, levels: bool = True, state: bool = True,
                      ) -> list[tuple[str, list[bytes], list[int]]]:
        """The messages of :meth:`build`, in the same order, grouped by topic:
        ``(topic, datas, stamps_ns)`` per topic with messages in this block."""
        if block.sample_rate != self.sample_rate_hz:
            raise BlockSequenceError(f"block sample rate {block.sample_rate:g} Hz differs from the "
                             f"builder's {self.sample_rate_hz:g} Hz")
        if self._next_index is not None and block.start_index != self._next_index:
            raise BlockSequenceError(f"block starts at sample {block.start_index}, expected "
                             f"{self._next_index} (blocks must be contiguous)")
        self._next_index = block.start_index + len(block)
        if len(block) == 0:
            return []
        stamp_ns = self.sample_stamp_ns(block.start_index)
        batches = []
        if state:
            batches.append((BLOCK_TOPIC, [self._block_cdr.encode(block.columns, stamp_ns)], [stamp_ns]))
        batches.append((SENSOR_TOPIC, [self._sensor_cdr.encode(block.columns[:, _SENSOR_COLUMNS],
                                                               stamp_ns)], [stamp_ns]))
        positions, pulses_ns = self._pulses(block)
        if levels:
            revolutions = self._levels.add(block.columns, positions)
            # Revolution k ends at the pulse that starts revolution k + 1.
            ends_ns = pulses_ns[len(pulses_ns) - len(revolutions):]
            for channel, topic in enumerate(LEVEL_TOPICS if len(revolutions) else ()):
                batches.append((topic, self._vector_cdr.encode(ends_ns, revolutions[:, channel, :]),
                                ends_ns))
        else:
            self._levels.reset()
        if pulses_ns:
            publish_ns = self.sample_stamp_ns(block.start_index + len(block))
            batches.append((TACH_TOPIC, [self._tach_cdr.encode(publish_ns, instant_ns)
                                         for instant_ns in pulses_ns], [publish_ns] * len(pulses_ns)))
        return batches

    def _pulses(self, block: SimulationBlock) -> tuple[list[int], list[int]]:
        """Tach pulses in ``block``: the position of the first sample of each revolution that
        starts in it and the pulse instant (ns) before that sample."""
        angles = block.columns[:, _ANGLE_COLUMN]
        positions, pulse_ns = [], []
        if self._last_angle is None:
            if angles[0] == 0.0:
                positions.append(0)
                pulse_ns.append(self.sample_stamp_ns(block.start_index))
            before = angles[:-1]
            after_offset = 1
        else:
            before = np.concatenate([[self._last_angle], angles[:-1]])
            after_offset = 0
        after = angles[after_offset:]
        self._last_angle = float(angles[-1])
        sample_ns = NS_PER_S / self.sample_rate_hz
        for i in np.flatnonzero(after < before).tolist():
            position = after_offset + i
            a0, a1 = float(before[i]), float(after[i])
            fraction = (_TWO_PI - a0) / (a1 + _TWO_PI - a0)
            positions.append(position)
            previous_ns = self.sample_stamp_ns(block.start_index + position - 1)
            pulse_ns.append(previous_ns + round(fraction * sample_ns))
        return positions, pulse_ns
