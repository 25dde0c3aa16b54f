"""The simulator's topics and the messages it publishes, built from sample blocks (no node here).

Topic names are relative, so ``--ros-args -r __ns:=/gearbox1`` moves all of them except
``/diagnostics`` (absolute, as diagnostic aggregators expect):

* ``vibration/block`` (``sensor_msgs/PointCloud2``): every channel of one block (see
  :mod:`.block_msg`), stamped with the first sample's acquisition time;
* ``dashboard/pinion_accel``, ``dashboard/gear_accel`` (``geometry_msgs/AccelStamped``):
  ``linear.x``, ``linear.y`` in m/s^2, ``angular.z`` in rad/s^2;
* ``dashboard/pinion_displacement``, ``dashboard/gear_displacement``
  (``geometry_msgs/Vector3Stamped``): ``x``, ``y`` in m, ``z`` = torsional vibration as the
  displacement ``r_b * theta`` on the base circle, in m;
* ``dashboard/mesh`` (``geometry_msgs/Vector3Stamped``): ``x`` = mesh deflection delta in m,
  ``y`` = mesh force in N, ``z`` = mesh stiffness in N/m;
* ``tach`` (``sensor_msgs/TimeReference``): once per pinion revolution;
* ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``): 1 Hz status, built by the node and the
  offline writer with :func:`diagnostics_message`;
* ``sim/truth`` (``diagnostic_msgs/DiagnosticArray``): the simulator's true state, published when
  it changes and repeated once a second, stamped with the sample it took effect at (built by
  :class:`~.diagnostics.TruthTracker`; transient local, depth 1: a late subscriber gets the
  state in force).

Time stamps. Sample ``k`` of a run was acquired at ``start_stamp_ns + k / sample_rate`` (exact
integer arithmetic, rounded to the nanosecond), whatever clock the start stamp comes from.

Dashboard decimation. The dashboard streams carry the mean of each group of ``D = sample_rate /
dashboard_rate`` consecutive samples (``D`` must be a whole number), stamped with the centre of
the group, ``(first + (D - 1) / 2) / sample_rate``, where a moving mean has its delay. The mean is
the anti-alias filter of the decimation: its response has nulls at multiples of the dashboard rate,
which are exactly the frequencies that would fold onto 0 Hz, so a dashboard never shows a steady
alias of the mesh vibration (picking every ``D``-th sample would: at 2400 rpm the 1 kHz mesh
frequency would become a constant). What it shows is the content below about half the dashboard
rate (-3.9 dB at ``dashboard_rate / 2``); the full band is only in the block stream. Groups may
straddle blocks; the last incomplete group of a run is never published.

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
from geometry_msgs.msg import AccelStamped, Vector3Stamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2, TimeReference

from gear_vibration_sim.errors import GearSimError, ParameterError
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX, CHANNEL_NAMES
from gear_vibration_sim.numerics.engine import SimulationBlock, StreamingEngine
from gear_vibration_sim.numerics.limits import MAX_SPEED_RPM
from gear_vibration_sim.units import NS_PER_S

from .block_cdr import BlockCdrEncoder

BLOCK_TOPIC = "vibration/block"
PINION_ACCEL_TOPIC = "dashboard/pinion_accel"
GEAR_ACCEL_TOPIC = "dashboard/gear_accel"
PINION_DISPLACEMENT_TOPIC = "dashboard/pinion_displacement"
GEAR_DISPLACEMENT_TOPIC = "dashboard/gear_displacement"
MESH_TOPIC = "dashboard/mesh"
TACH_TOPIC = "tach"
DIAGNOSTICS_TOPIC = "/diagnostics"
TRUTH_TOPIC = "sim/truth"

def fleet_namespace(gearbox: int) -> str:
    """Namespace of gearbox ``gearbox`` (1-based) of a fleet: ``/gearbox1``, ``/gearbox2``... (the
    demo's, ``gear-sim run --gearboxes``'); its gearbox name is the namespace without the slash."""
    return f"/gearbox{gearbox}"


TACH_SOURCE = "pinion"
DEFAULT_DASHBOARD_RATE_HZ = 800.0
#: Longest burst of messages the node publishes in one timer tick, in simulated seconds; every
#: history depth covers it.
BURST_S = 1.0

_TWO_PI = 2.0 * math.pi

# Columns averaged for the dashboard, in this order: 3 per wheel's acceleration, 3 per wheel's
# displacement (theta scaled by the base radius after averaging), then the mesh.
_DASHBOARD_CHANNELS = (
    "pinion_x_acc_m_s2", "pinion_y_acc_m_s2", "pinion_theta_acc_rad_s2",
    "gear_x_acc_m_s2", "gear_y_acc_m_s2", "gear_theta_acc_rad_s2",
    "pinion_x_m", "pinion_y_m", "pinion_theta_rad",
    "gear_x_m", "gear_y_m", "gear_theta_rad",
    "mesh_deflection_m", "mesh_force_N", "mesh_stiffness_N_m",
)
_DASHBOARD_COLUMNS = np.array([CHANNEL_INDEX[name] for name in _DASHBOARD_CHANNELS])
_PINION_THETA, _GEAR_THETA = 8, 11
_ANGLE_COLUMN = CHANNEL_INDEX["pinion_angle_rad"]


@dataclass(frozen=True)
class TopicSpec:
    """One published topic: relative (or absolute) name, message class and offered QoS."""

    name: str
    msg_type: type
    qos: QoSProfile


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1, depth),
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def topic_layout(sample_rate_hz: float, block_samples: int,
                 dashboard_rate_hz: float) -> tuple[TopicSpec, ...]:
    """Every topic the simulator publishes, with the QoS it offers.

    Parameters
    ----------
    sample_rate_hz : float
        Output sample rate.
    block_samples : int
        Samples per block message.
    dashboard_rate_hz : float
        Rate of the dashboard streams.
    """
    block_depth = math.ceil(BURST_S * sample_rate_hz / block_samples)
    dashboard_depth = math.ceil(BURST_S * dashboard_rate_hz)
    tach_depth = math.ceil(BURST_S * MAX_SPEED_RPM / 60.0)
    dashboard = _reliable(dashboard_depth)
    return (
        TopicSpec(BLOCK_TOPIC, PointCloud2, _reliable(block_depth)),
        TopicSpec(PINION_ACCEL_TOPIC, AccelStamped, dashboard),
        TopicSpec(GEAR_ACCEL_TOPIC, AccelStamped, dashboard),
        TopicSpec(PINION_DISPLACEMENT_TOPIC, Vector3Stamped, dashboard),
        TopicSpec(GEAR_DISPLACEMENT_TOPIC, Vector3Stamped, dashboard),
        TopicSpec(MESH_TOPIC, Vector3Stamped, dashboard),
        TopicSpec(TACH_TOPIC, TimeReference, _reliable(tach_depth)),
        # rclpy's default depth, as diagnostic_updater publishers use.
        TopicSpec(DIAGNOSTICS_TOPIC, DiagnosticArray, _reliable(10)),
        TopicSpec(TRUTH_TOPIC, DiagnosticArray, QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL)),
    )


def dashboard_decimation(sample_rate_hz: float, dashboard_rate_hz: float) -> int:
    """Samples per dashboard message, ``sample_rate / dashboard_rate``.

    Raises
    ------
    ParameterError
        Unless the dashboard rate divides the sample rate into a whole number >= 1.
    """
    if not (isinstance(dashboard_rate_hz, (int, float)) and math.isfinite(dashboard_rate_hz)
            and 0.0 < dashboard_rate_hz <= sample_rate_hz):
        raise ParameterError("dashboard_rate_hz", dashboard_rate_hz,
                             f"(0, {sample_rate_hz:g}] Hz (at most sample_rate_hz)")
    ratio = sample_rate_hz / dashboard_rate_hz
    decimation = round(ratio)
    if abs(ratio - decimation) > 1e-9 * ratio:
        raise ParameterError("dashboard_rate_hz", dashboard_rate_hz,
                             f"sample_rate_hz / n for a whole n ({sample_rate_hz:g} Hz / "
                             f"{decimation} = {sample_rate_hz / decimation:g} Hz)")
    return decimation


class StampedVectorsCdr:
    """Serialize many ``Vector3Stamped`` or ``AccelStamped`` messages of one frame at once.

    The dashboard makes 5000 messages per second. Made as rclpy objects and published, they cost
    about 16 % of a core; serialized here with numpy and published as bytes, about 6 %. The layout
    is the one rclpy's serializer writes (CDR, little endian, XCDR1 alignment counted from the
    end of the 4-byte encapsulation header): ``int32 sec, uint32 nanosec, uint32 length, frame_id
    bytes + NUL``, zero padding to a multiple of 8, then the float64 fields in declaration order
    (``x, y, z``, or ``linear.x .. angular.z``).

    Parameters
    ----------
    frame_id : str
    n_values : int
        3 for ``Vector3Stamped``, 6 for ``AccelStamped``.
    """

    _ENCAPSULATION = b"\x00\x01\x00\x00"          # CDR little endian, no options

    def __init__(self, frame_id: str, n_values: int):
        frame = frame_id.encode("utf-8") + b"\0"
        body_header = 12 + len(frame)                 # sec, nanosec, string length, string
        values_offset = 4 + body_header + (-body_header % 8)
        self._dtype = np.dtype({
            "names": ["encapsulation", "sec", "nanosec", "frame_length", "frame", "values"],
            "formats": ["V4", "<i4", "<u4", "<u4", f"V{len(frame)}", ("<f8", (n_values,))],
            "offsets": [0, 4, 8, 12, 16, values_offset],
            "itemsize": values_offset + 8 * n_values})
        self._template = np.zeros((), self._dtype)
        self._template["encapsulation"] = self._ENCAPSULATION
        self._template["frame_length"] = len(frame)
        self._template["frame"] = frame

    def encode(self, stamps_ns: list[int], values: np.ndarray) -> list[bytes]:
        """One serialized message per stamp (ns) and row of ``values``."""
        records = np.full(len(stamps_ns), self._template, self._dtype)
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
        self._head = StampedVectorsCdr._ENCAPSULATION + bytes(8) + struct.pack("<I", len(frame)) + frame \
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
    keeps the state that spans blocks (the incomplete dashboard group, the last pinion angle), so
    blocks must be given in order without gaps.

    Parameters
    ----------
    frame_id : str
        Gearbox name, written to every ``header.frame_id``.
    dashboard_rate_hz : float
        Rate of the dashboard streams; must divide ``sample_rate_hz`` (see
        :func:`dashboard_decimation`).
    start_stamp_ns : int
        Stamp of sample 0 of the run, ns.
    sample_rate_hz : float
        Sample rate of the blocks.
    pinion_base_radius_m, gear_base_radius_m : float
        Base radii ``r_b`` that turn the torsional vibration angles into the displacements of the
        dashboard's ``z`` (``r_b theta``, m, along the line of action).

    Raises
    ------
    ParameterError
        If the dashboard rate does not divide the sample rate.
    """

    def __init__(self, frame_id: str, dashboard_rate_hz: float, start_stamp_ns: int, *,
                 sample_rate_hz: float, pinion_base_radius_m: float, gear_base_radius_m: float):
        self.frame_id = frame_id
        self.sample_rate_hz = float(sample_rate_hz)
        self.decimation = dashboard_decimation(self.sample_rate_hz, dashboard_rate_hz)
        self.start_stamp_ns = int(start_stamp_ns)
        # Exact rational rate so stamps do not drift over long runs (k * 1e9 exceeds 2**53).
        rate = Fraction(self.sample_rate_hz)
        self._ns_numerator = NS_PER_S * rate.denominator
        self._ns_denominator = rate.numerator
        self._displacement_scale = np.ones(len(_DASHBOARD_CHANNELS))
        self._displacement_scale[_PINION_THETA] = pinion_base_radius_m
        self._displacement_scale[_GEAR_THETA] = gear_base_radius_m
        self._block_cdr = BlockCdrEncoder(frame_id, CHANNEL_NAMES)
        self._tach_cdr = TimeReferenceCdr(frame_id, TACH_SOURCE)
        self._accel_cdr = StampedVectorsCdr(frame_id, 6)
        self._vector_cdr = StampedVectorsCdr(frame_id, 3)
        self._next_index: int | None = None
        self._last_angle: float | None = None
        self._pending = np.empty((0, len(_DASHBOARD_CHANNELS)))
        self._pending_start = 0

    @classmethod
    def for_engine(cls, engine: StreamingEngine, frame_id: str, dashboard_rate_hz: float,
                   start_stamp_ns: int) -> "MessageBuilder":
        """A builder for the blocks of ``engine`` (its sample rate and base radii)."""
        return cls(frame_id, dashboard_rate_hz, start_stamp_ns, sample_rate_hz=engine.sample_rate,
                   pinion_base_radius_m=engine.dynamics.r_bp, gear_base_radius_m=engine.dynamics.r_bg)

    @property
    def dashboard_rate_hz(self) -> float:
        """Actual rate of the dashboard streams."""
        return self.sample_rate_hz / self.decimation

    def sample_stamp_ns(self, sample_index: int) -> int:
        """Acquisition stamp of sample ``sample_index``, ns."""
        return self._half_index_stamp_ns(2 * sample_index)

    def _half_index_stamp_ns(self, half_index: int) -> int:
        """Stamp of the instant ``half_index / 2`` samples into the run, rounded to the ns."""
        numerator = half_index * self._ns_numerator
        denominator = 2 * self._ns_denominator
        return self.start_stamp_ns + (2 * numerator + denominator) // (2 * denominator)

    def build(self, block: SimulationBlock) -> list[tuple[str, bytes, int]]:
        """The messages of one block: the block, its dashboard messages and tach pulses.

        Parameters
        ----------
        block : SimulationBlock
            The block that follows the previous one given (any length).

        Returns
        -------
        list of (topic, data, stamp_ns)
            Relative topic name, the serialized (CDR) message, which ``Publisher.publish`` and
            :meth:`~gear_vibration_sim.mcap_io.BagWriter.write` take as it is (decode it with
            ``rclpy.serialization.deserialize_message`` and the type of :func:`topic_layout`),
            and its ``header.stamp`` in ns (the time an offline recording logs it at). The block
            comes first, then each dashboard topic in time order, then the tach pulses.

        Raises
        ------
        BlockSequenceError
            If the block does not follow the previous one or has another sample rate.
        """
        return [(topic, data, stamp_ns) for topic, datas, stamps in self.build_batches(block)
                for data, stamp_ns in zip(datas, stamps)]

    def build_batches(self, block: SimulationBlock) -> list[tuple[str, list[bytes], list[int]]]:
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
        batches = [(BLOCK_TOPIC, [self._block_cdr.encode(block.columns, stamp_ns)], [stamp_ns])]
        batches += self._dashboard_messages(block)
        tach = self._tach_messages(block)
        if tach:
            batches.append((TACH_TOPIC, [data for _, data, _ in tach], [stamp for _, _, stamp in tach]))
        return [batch for batch in batches if batch[1]]

    def _dashboard_messages(self, block: SimulationBlock) -> list[tuple[str, list[bytes], list[int]]]:
        rows = block.columns[:, _DASHBOARD_COLUMNS]
        if len(self._pending):
            rows = np.concatenate([self._pending, rows])
        else:
            self._pending_start = block.start_index
        decimation = self.decimation
        groups = len(rows) // decimation
        grouped = rows[:groups * decimation].reshape(groups, decimation, rows.shape[1])
        # Summed in sample order: numpy's mean picks its summation order by array shape, and the
        # means must not depend on how the run is cut into blocks.
        means = grouped[:, 0, :].copy()
        for offset in range(1, decimation):
            means += grouped[:, offset, :]
        means *= self._displacement_scale / decimation
        first_index = self._pending_start
        self._pending = rows[groups * decimation:].copy()
        self._pending_start = first_index + groups * decimation
        stamps = [self._half_index_stamp_ns(2 * (first_index + group * decimation) + decimation - 1)
                  for group in range(groups)]
        accelerations = np.zeros((groups, 6))          # linear x, y, z, angular x, y, z
        batches = []
        for topic, columns in ((PINION_ACCEL_TOPIC, slice(0, 3)), (GEAR_ACCEL_TOPIC, slice(3, 6))):
            accelerations[:, [0, 1, 5]] = means[:, columns]
            batches.append((topic, self._accel_cdr.encode(stamps, accelerations), stamps))
        for topic, columns in ((PINION_DISPLACEMENT_TOPIC, slice(6, 9)),
                               (GEAR_DISPLACEMENT_TOPIC, slice(9, 12)), (MESH_TOPIC, slice(12, 15))):
            batches.append((topic, self._vector_cdr.encode(stamps, means[:, columns]), stamps))
        return batches

    def _tach_messages(self, block: SimulationBlock) -> list[tuple[str, bytes, int]]:
        angles = block.columns[:, _ANGLE_COLUMN]
        pulse_ns = []
        if self._last_angle is None:
            if angles[0] == 0.0:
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
            previous_index = block.start_index + after_offset + i - 1
            a0, a1 = float(before[i]), float(after[i])
            fraction = (_TWO_PI - a0) / (a1 + _TWO_PI - a0)
            pulse_ns.append(self.sample_stamp_ns(previous_index) + round(fraction * sample_ns))
        publish_ns = self.sample_stamp_ns(block.start_index + len(block))
        return [(TACH_TOPIC, self._tach_cdr.encode(publish_ns, instant_ns), publish_ns)
                for instant_ns in pulse_ns]
