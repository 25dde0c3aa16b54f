"""ROS 2 node ``monitor``: the crack detector on the simulator's live block stream.

Run with ``ros2 run gear_monitor monitor [--ros-args --params-file config/monitor.yaml
-r __ns:=/gearbox1 -p baseline_file:=baseline.npz]`` or ``python -m gear_monitor.monitor_node``;
topics, QoS, parameters and states are described in ``docs/monitor.md``.

The module has two layers. :class:`StreamMonitor` holds everything between decoded messages and
the detector's verdicts (operating point, held blocks, stream time) and imports no node API, so
the offline analysis (:mod:`gear_monitor.analysis`) runs exactly the same code on a recording.
:class:`MonitorNode` only subscribes, publishes and maps parameters.

Time. The detector is fed ROS time: sample ``k`` of a block is at ``header.stamp + time_s[k] -
time_s[0]``, so window ends and alarm transitions are ROS stamps (the simulator's clock), and a
looped replay or a restarted simulator shows up as a stream event (time or ``sample_index``
going back), after which the detector starts new windows.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gear_vibration_sim.block_msg import BlockFormatError, SampleBlock, msg_to_block
from gear_vibration_sim.channels import CHANNEL_NAMES
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.sim_node import default_gearbox_name, publishing_until_shutdown, spin_node
from gear_vibration_sim.topics import BLOCK_TOPIC, DIAGNOSTICS_TOPIC, diagnostic_name, time_msg

from .alarms import AlarmConfig, AlarmLevel, AlarmTransition
from .baseline import Baseline, OperatingPoint, minimum_baseline_revolutions
from .detector import (CrackDetector, DetectorConfig, DetectorEvent, Event, WindowResult,
                       check_baseline)
from .indicators import INDICATOR_NAMES
from .synchronous import StreamEvent, StreamEventKind

NODE_NAME = "monitor"
INDICATORS_TOPIC = "monitor/indicators"
ALARM_TOPIC = "monitor/alarm"

#: Longest stretch of samples held while no operating point is known, s; older blocks are dropped.
MAX_HELD_S = 5.0
#: A status on ``/diagnostics`` at least this often even when no window completes, s.
HEARTBEAT_PERIOD_S = 1.0
#: How often the staleness of the stream is checked, s.
_CHECK_PERIOD_S = 0.25
_NS_PER_S = 1_000_000_000

_LEVEL_BYTES = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
                3: DiagnosticStatus.STALE}

#: Parameters of :class:`AlarmConfig` exposed by the node; changeable at run time.
_ALARM_PARAMETERS = ("k_warn", "k_error", "k_immediate", "clear_ratio", "raise_windows",
                     "clear_windows", "speed_tolerance_fraction", "torque_tolerance_fraction",
                     "indicators")
_DOUBLE_PARAMETERS = ("speed_rpm", "torque_Nm", "stale_timeout_s", "k_warn", "k_error",
                      "k_immediate", "clear_ratio", "speed_tolerance_fraction",
                      "torque_tolerance_fraction")


def status_name(gearbox: str) -> str:
    """``DiagnosticStatus.name`` of the monitor of ``gearbox``."""
    return f"gear_monitor: {gearbox}"


def reported_operating_point(msg: DiagnosticArray, gearbox: str) -> OperatingPoint | None:
    """The operating point in the simulator's status for ``gearbox``, if ``msg`` holds one.

    The simulator's status is the one named :func:`gear_vibration_sim.topics.diagnostic_name`
    with ``hardware_id`` = the gearbox, with KeyValues ``speed_rpm`` and ``torque_Nm``; the
    monitor's own status (same ``hardware_id``) is not it.

    Raises
    ------
    ParameterError
        If the status has the keys but their values are not a valid operating point.
    """
    wanted = diagnostic_name(gearbox)
    for status in msg.status:
        if status.name != wanted or status.hardware_id != gearbox:
            continue
        values = {kv.key: kv.value for kv in status.values}
        if "speed_rpm" not in values or "torque_Nm" not in values:
            continue
        try:
            speed, torque = float(values["speed_rpm"]), float(values["torque_Nm"])
        except ValueError:
            raise ParameterError("speed_rpm/torque_Nm", (values["speed_rpm"], values["torque_Nm"]),
                                 f"numbers in the status {wanted!r}") from None
        return OperatingPoint(speed, torque)
    return None


@dataclass(frozen=True)
class MonitorUpdate:
    """What one message produced: window verdicts and events, in time order within each list."""

    results: list[WindowResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)

    def extend(self, other: MonitorUpdate) -> None:
        """Append ``other``'s results and events."""
        self.results.extend(other.results)
        self.events.extend(other.events)


@dataclass(frozen=True)
class _Columns:
    """The four columns the detector needs from one or more consecutive blocks."""

    sample_index: np.ndarray
    time_s: np.ndarray
    angle_rad: np.ndarray
    values: np.ndarray

    @property
    def duration_s(self) -> float:
        """Samples times their step (0 for fewer than two samples)."""
        n = self.time_s.size
        return 0.0 if n < 2 else n * abs(float(self.time_s[1] - self.time_s[0]))

    def followed_by(self, other: _Columns) -> bool:
        """Whether ``other`` continues these samples (next index, later time)."""
        return (not self.time_s.size or not other.time_s.size
                or (other.sample_index[0] == self.sample_index[-1] + 1
                    and other.time_s[0] > self.time_s[-1]))


class StreamMonitor:
    """Decoded blocks and simulator statuses in, crack-detector verdicts out (no node).

    Blocks received while no operating point is known (at the start, before the simulator's
    first 1 Hz status, and after a simulator restart, when its settings may have changed) are
    held, up to :data:`MAX_HELD_S` of samples, and judged once a status arrives; older ones are
    dropped. An operating point given by the caller is used throughout instead.

    Parameters
    ----------
    config : DetectorConfig
        Detector parameters.
    baseline : Baseline, optional
        Monitor against this baseline from the start instead of learning one.
    gearbox : str
        Gearbox whose simulator status gives the operating point.
    operating_point : OperatingPoint, optional
        Fixed operating point (statuses are then ignored).
    batch_samples : int
        Feed the detector once at least this many samples are collected (offline, where one call
        per ten blocks costs half as much as one per block); 0 feeds every block at once.

    Raises
    ------
    BaselineMismatchError
        If ``baseline`` was not learned with ``config``'s channel, points and window.
    """

    def __init__(self, config: DetectorConfig, baseline: Baseline | None = None, *, gearbox: str,
                 operating_point: OperatingPoint | None = None, batch_samples: int = 0):
        self._detector = CrackDetector(config, baseline)
        self.gearbox = gearbox
        self._fixed = operating_point
        self._reported: OperatingPoint | None = None
        self._held: list[_Columns] = []
        self._batch: list[_Columns] = []
        self._batch_samples = batch_samples
        #: The last block fed, to find discontinuities before they share a batch.
        self._previous: _Columns | None = None
        self.blocks_dropped = 0

    @property
    def detector(self) -> CrackDetector:
        """The detector (replaced by :meth:`reconfigure`)."""
        return self._detector

    @property
    def operating_point(self) -> OperatingPoint | None:
        """The operating point blocks are judged under now (``None``: blocks are held)."""
        return self._fixed if self._fixed is not None else self._reported

    @property
    def blocks_held(self) -> int:
        """Blocks waiting for an operating point."""
        return len(self._held)

    def set_operating_point(self, operating_point: OperatingPoint | None) -> MonitorUpdate:
        """Use a fixed operating point, or (``None``) the simulator's statuses again."""
        update = self._flush()
        self._fixed = operating_point
        update.extend(self._release())
        return update

    def reconfigure(self, config: DetectorConfig) -> bool:
        """Use new detector parameters with the baseline in use; the windows start again.

        Returns
        -------
        bool
            True if baseline revolutions being learned were dropped (no baseline yet).
        """
        baseline = self._detector.baseline
        dropped = baseline is None and self._detector.learning_progress[0] > 0
        self._detector = CrackDetector(config, baseline)
        return dropped

    def on_status(self, msg: DiagnosticArray) -> MonitorUpdate:
        """Take the operating point from the simulator's status for this gearbox, if any.

        Raises
        ------
        ParameterError
            If the status holds an invalid operating point.
        """
        operating_point = reported_operating_point(msg, self.gearbox)
        if operating_point is None or self._fixed is not None:
            return MonitorUpdate()
        update = self._flush() if operating_point != self._reported else MonitorUpdate()
        self._reported = operating_point
        update.extend(self._release())
        return update

    def on_block(self, block: SampleBlock) -> MonitorUpdate:
        """Judge one block (or hold it while no operating point is known).

        Raises
        ------
        BlockFormatError
            If the block lacks a column the detector needs.
        """
        columns = self._columns(block)
        if self.operating_point is None:
            self._hold(columns)
            return MonitorUpdate()
        last = self._batch[-1] if self._batch else self._previous
        if last is not None and not last.followed_by(columns):
            # A discontinuity is fed on its own, as live: after a restart the blocks that
            # follow wait for the new run's status instead of sharing a batch with it.
            update = self._flush()
            self._batch.append(columns)
            update.extend(self._flush())
            return update
        self._batch.append(columns)
        if sum(c.time_s.size for c in self._batch) < self._batch_samples:
            return MonitorUpdate()
        return self._flush()

    def finish(self) -> MonitorUpdate:
        """Feed the samples still batched (end of a recording)."""
        return self._flush()

    def _columns(self, block: SampleBlock) -> _Columns:
        channel = self._detector.config.channel
        try:
            index, times, angle, values = (block.column(name) for name in (
                "sample_index", "time_s", "pinion_angle_rad", channel))
        except KeyError as error:
            raise BlockFormatError(error.args[0]) from None
        start_s = block.stamp_ns / _NS_PER_S
        return _Columns(index, start_s + (times - times[0]) if times.size else times, angle, values)

    def _hold(self, columns: _Columns) -> None:
        self._held.append(columns)
        while sum(c.duration_s for c in self._held) > MAX_HELD_S:
            self._held.pop(0)
            self.blocks_dropped += 1

    def _release(self) -> MonitorUpdate:
        """Judge the held blocks once an operating point is known."""
        update = MonitorUpdate()
        while self._held and self.operating_point is not None:
            self._batch.append(self._held.pop(0))
            update.extend(self._flush())
        return update

    def _flush(self) -> MonitorUpdate:
        if not self._batch:
            return MonitorUpdate()
        parts, self._batch = self._batch, []
        self._previous = parts[-1]
        if len(parts) == 1:
            columns = parts[0]
        else:
            columns = _Columns(*(np.concatenate([getattr(p, name) for p in parts])
                                 for name in ("sample_index", "time_s", "angle_rad", "values")))
        output = self._detector.feed(columns.time_s, columns.angle_rad, columns.values,
                                     operating_point=self.operating_point,
                                     sample_index=columns.sample_index)
        restarted = any(isinstance(e, StreamEvent) and e.kind is StreamEventKind.RESTART
                        for e in output.events)
        if restarted and self._fixed is None:
            # A restarted simulator may run at other settings: wait for its next status.
            self._reported = None
        return MonitorUpdate(list(output.results), list(output.events))


def monitor_state(detector: CrackDetector) -> str:
    """``learning`` before a baseline exists, else the alarm level's name (``ok``, ``warn``...)."""
    level = detector.level
    return "learning" if level is None else level.value


def diagnostic_values(values: Mapping[str, Any]) -> list[KeyValue]:
    """KeyValues with numbers as text that plotting tools read as numbers (6 significant digits;
    integers in full; NaN as ``nan``)."""
    def text(value: Any) -> str:
        if isinstance(value, (bool, np.bool_)):
            return str(int(value))
        if isinstance(value, (int, np.integer)):
            return str(int(value))
        if isinstance(value, (float, np.floating)):
            return f"{float(value):.6g}"
        return str(value)
    return [KeyValue(key=key, value=text(value)) for key, value in values.items()]


def window_values(result: WindowResult) -> dict[str, Any]:
    """The KeyValues of one window: each indicator and its z-score, score, severity, fired."""
    values: dict[str, Any] = {}
    for name, value in result.indicators.as_dict().items():
        values[name] = value
    for name, value in result.z_scores.as_dict().items():
        values[f"{name}_z"] = value
    values.update(score=result.score, severity=result.severity, fired=",".join(result.fired),
                  fired_count=len(result.fired), speed_rpm_measured=result.speed_rpm)
    return values


def _descriptor(description: str, *, read_only: bool = False,
                value_range: tuple[float, float] | None = None, integer: bool = False
                ) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if value_range is not None and integer:
        descriptor.integer_range = [IntegerRange(from_value=int(value_range[0]),
                                                 to_value=int(value_range[1]))]
    elif value_range is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(value_range[0]), to_value=float(value_range[1]))]
    return descriptor


class MonitorNode(Node):
    """Watch one gearbox's block stream for a crack (see ``docs/monitor.md``).

    Parameters
    ----------
    **node_options
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).

    Raises
    ------
    GearSimError
        A parameter is out of range (:class:`ParameterError`), the baseline file is unreadable
        (:class:`~gear_monitor.errors.BaselineFileError`) or does not fit the parameters
        (:class:`~gear_monitor.errors.BaselineMismatchError`).
    rclpy.exceptions.ParameterException
        A parameter override has the wrong type or is outside its descriptor's range.
    """

    def __init__(self, **node_options: Any):
        super().__init__(NODE_NAME, **node_options)
        self._declare_parameters()
        self.gearbox_name = self._value("gearbox_name")
        config = self._detector_config({})
        baseline = self._load_baseline(config)
        self._monitor = StreamMonitor(config, baseline, gearbox=self.gearbox_name,
                                      operating_point=self._parameter_operating_point({}))
        self._stale_timeout_s = self._value("stale_timeout_s")

        depth = self._value("queue_depth")
        reliable = dict(history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        volatile = QoSProfile(depth=depth, durability=DurabilityPolicy.VOLATILE, **reliable)
        self._diagnostics = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC,
            QoSProfile(depth=10, durability=DurabilityPolicy.VOLATILE, **reliable))
        self._indicators = self.create_publisher(DiagnosticArray, INDICATORS_TOPIC, volatile)
        # Latched: a dashboard that starts later gets the current alarm state at once.
        self._alarm = self.create_publisher(
            DiagnosticArray, ALARM_TOPIC,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, **reliable))
        self._block_subscription = self.create_subscription(
            PointCloud2, BLOCK_TOPIC, self._on_block, volatile)
        self._status_subscription = self.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_status, QoSProfile(depth=50, **reliable))

        self.windows_published = 0
        self.stream_events = 0
        self._last_block_s: float | None = None
        self._last_status_s = -math.inf
        self._state = ""
        self._alarm_state = ""
        self._bad_block_reported = False
        self.add_pre_set_parameters_callback(self._accept_integers_for_doubles)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self.create_timer(_CHECK_PERIOD_S, self._check_stream)
        self._publish_alarm_state("monitor started")
        source = ("parameters" if self._monitor.operating_point is not None
                  else f"the status '{diagnostic_name(self.gearbox_name)}' on {DIAGNOSTICS_TOPIC}")
        self.get_logger().info(
            f"{self.gearbox_name}: monitoring {config.channel} on "
            f"{self._block_subscription.topic_name}, window {config.window_revolutions} / hop "
            f"{config.hop_revolutions} revolutions, "
            + (f"baseline from {self._value('baseline_file')}" if baseline is not None else
               f"learning a baseline of {config.baseline_revolutions} revolutions")
            + f"; operating point from {source}")

    # -- parameters -----------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        fixed = " Read-only: fixed for the run."
        defaults = DetectorConfig()
        alarm = defaults.alarm
        minimum_points = defaults.components.minimum_points()
        declarations = [
            ("gearbox_name", default_gearbox_name(self.get_namespace()),
             _descriptor("The simulator's gearbox_name (its diagnostics hardware_id and blocks' "
                         "frame_id); default: the namespace, or 'gearbox', as the simulator's."
                         + fixed, read_only=True)),
            ("baseline_file", "",
             _descriptor("Baseline .npz to monitor against (gear-monitor baseline); empty = learn "
                         "one from the first baseline_revolutions revolutions." + fixed,
                         read_only=True)),
            ("channel", defaults.channel,
             _descriptor("Block channel monitored: " + ", ".join(CHANNEL_NAMES) + "." + fixed,
                         read_only=True)),
            ("points_per_revolution", defaults.points_per_revolution,
             _descriptor("Angle points per resampled revolution." + fixed, read_only=True,
                         value_range=(minimum_points, 1 << 16), integer=True)),
            ("window_revolutions", defaults.window_revolutions,
             _descriptor("Revolutions per monitored window." + fixed, read_only=True,
                         value_range=(2, 100000), integer=True)),
            ("hop_revolutions", defaults.hop_revolutions,
             _descriptor("Revolutions between window ends (a verdict every hop)." + fixed,
                         read_only=True, value_range=(1, 100000), integer=True)),
            ("baseline_revolutions", defaults.baseline_revolutions,
             _descriptor("Healthy revolutions learned into the baseline, at least "
                         "window + 9 hops." + fixed, read_only=True,
                         value_range=(minimum_baseline_revolutions(2, 1), 10**7), integer=True)),
            ("settle_revolutions", defaults.settle_revolutions,
             _descriptor("Revolutions skipped after the start and after each stream "
                         "discontinuity." + fixed, read_only=True, value_range=(0, 10**7),
                         integer=True)),
            ("queue_depth", 100,
             _descriptor("History depth of the block subscription (100 = 5 s of 50 ms "
                         "blocks)." + fixed, read_only=True, value_range=(1, 100000),
                         integer=True)),
            ("speed_rpm", 0.0,
             _descriptor("Pinion speed of the operating point, rpm; 0 = take speed and torque "
                         "from the simulator's status on /diagnostics.",
                         value_range=(0.0, 20000.0))),
            ("torque_Nm", 0.0,
             _descriptor("Torque of the operating point, N m (used when speed_rpm > 0).",
                         value_range=(0.0, 1.0e4))),
            ("stale_timeout_s", 2.0,
             _descriptor("Seconds without a block after which the status is STALE.",
                         value_range=(0.1, 3600.0))),
            ("k_warn", alarm.k_warn,
             _descriptor("WARN threshold, baseline spreads.", value_range=(1e-6, 1e6))),
            ("k_error", alarm.k_error,
             _descriptor("ERROR threshold, baseline spreads (> k_warn).",
                         value_range=(1e-6, 1e6))),
            ("k_immediate", alarm.k_immediate,
             _descriptor("Score at which one window raises ERROR at once (>= k_error).",
                         value_range=(1e-6, 1e12))),
            ("clear_ratio", alarm.clear_ratio,
             _descriptor("Clear thresholds as a fraction of the raise thresholds.",
                         value_range=(1e-6, 1.0))),
            ("raise_windows", alarm.raise_windows,
             _descriptor("Consecutive windows over a threshold that raise its level.",
                         value_range=(1, 10000), integer=True)),
            ("clear_windows", alarm.clear_windows,
             _descriptor("Consecutive windows under a clear threshold that lower the level.",
                         value_range=(1, 10000), integer=True)),
            ("speed_tolerance_fraction", alarm.speed_tolerance_fraction,
             _descriptor("Relative speed difference from the baseline's beyond which it does "
                         "not apply.", value_range=(0.0, 1.0))),
            ("torque_tolerance_fraction", alarm.torque_tolerance_fraction,
             _descriptor("Relative torque difference from the baseline's beyond which it does "
                         "not apply.", value_range=(0.0, 1.0))),
            ("indicators", list(alarm.indicators),
             _descriptor("Indicators whose z-scores raise alarms, among "
                         + ", ".join(INDICATOR_NAMES) + ".")),
        ]
        for name, default, descriptor in declarations:
            self.declare_parameter(name, default, descriptor)

    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _alarm_config(self, changes: Mapping[str, Any]) -> AlarmConfig:
        return AlarmConfig(**{name: changes.get(name, self._value(name))
                              for name in _ALARM_PARAMETERS})

    def _detector_config(self, changes: Mapping[str, Any]) -> DetectorConfig:
        return DetectorConfig(
            channel=self._value("channel"),
            points_per_revolution=self._value("points_per_revolution"),
            baseline_revolutions=self._value("baseline_revolutions"),
            settle_revolutions=self._value("settle_revolutions"),
            window_revolutions=self._value("window_revolutions"),
            hop_revolutions=self._value("hop_revolutions"),
            alarm=self._alarm_config(changes))

    def _parameter_operating_point(self, changes: Mapping[str, Any]) -> OperatingPoint | None:
        speed = changes.get("speed_rpm", self._value("speed_rpm"))
        if speed == 0.0:
            return None
        return OperatingPoint(speed, changes.get("torque_Nm", self._value("torque_Nm")))

    def _load_baseline(self, config: DetectorConfig) -> Baseline | None:
        path = self._value("baseline_file")
        if not path:
            return None
        baseline = Baseline.load(path)
        check_baseline(baseline, config)
        return baseline

    @staticmethod
    def _accept_integers_for_doubles(parameters: list[Parameter]) -> list[Parameter]:
        """``ros2 param set ... k_warn 6`` sends an integer; take it as the double it means."""
        return [Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                if p.name in _DOUBLE_PARAMETERS and p.type_ == Parameter.Type.INTEGER else p
                for p in parameters]

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a change as a whole, then apply it; a rejected change changes nothing."""
        changes = {p.name: p.value for p in parameters}
        try:
            config = self._detector_config(changes)
            operating_point = self._parameter_operating_point(changes)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._stale_timeout_s = changes.get("stale_timeout_s", self._stale_timeout_s)
        if "speed_rpm" in changes or "torque_Nm" in changes:
            self._publish_update(self._monitor.set_operating_point(operating_point))
        if any(name in changes for name in _ALARM_PARAMETERS):
            if self._monitor.reconfigure(config):
                self.get_logger().warning("alarm settings changed: baseline learning restarts")
            self.get_logger().info("alarm settings changed: windows and alarm level start again")
            self._publish_alarm_state("alarm settings changed")
        return SetParametersResult(successful=True)

    # -- callbacks ------------------------------------------------------------------------------
    def _on_status(self, msg: DiagnosticArray) -> None:
        try:
            update = self._monitor.on_status(msg)
        except ParameterError as error:
            self.get_logger().warning(f"ignoring the simulator's status: {error}",
                                      throttle_duration_sec=10.0)
            return
        self._publish_update(update)

    def _on_block(self, msg: PointCloud2) -> None:
        try:
            update = self._monitor.on_block(msg_to_block(msg))
        except BlockFormatError as error:
            if not self._bad_block_reported:
                self.get_logger().error(f"ignoring blocks: {error}")
                self._bad_block_reported = True
            return
        self._last_block_s = time.monotonic()
        self._publish_update(update)

    def _publish_update(self, update: MonitorUpdate) -> None:
        """Log the events and publish every completed window, at once (no extra hop)."""
        with publishing_until_shutdown(self.context):
            for event in update.events:
                self._log_event(event)
            for result in update.results:
                self.windows_published += 1
                status = self._status(self._level_of(result.level), self._window_message(result),
                                      {**window_values(result), **self._common_values()})
                stamp = time_msg(round(result.end_time_s * _NS_PER_S))
                self._indicators.publish(DiagnosticArray(header=Header(stamp=stamp),
                                                         status=[status]))
                self._publish_status(status)
            if update.events:
                transitions = [e for e in update.events if isinstance(e, AlarmTransition)]
                self._publish_alarm_state(transitions[-1] if transitions else "baseline learned")

    def _log_event(self, event: Event) -> None:
        logger = self.get_logger()
        if isinstance(event, StreamEvent):
            self.stream_events += 1
            logger.info(f"{event.message}: windows start again")
        elif isinstance(event, DetectorEvent):
            logger.info(event.message)
        elif event.level is AlarmLevel.ERROR:
            logger.error(event.message)
        elif event.level is AlarmLevel.WARN:
            logger.warning(event.message)
        else:
            logger.info(event.message)

    def _check_stream(self) -> None:
        """Publish STALE as soon as the stream stops, and a status at least every second."""
        now = time.monotonic()
        state = self._stream_state(now)
        became_stale = state == "stale" and self._state != "stale"
        self._state = state
        if not became_stale and now - self._last_status_s < HEARTBEAT_PERIOD_S:
            return
        level, message = self._heartbeat(state, now)
        with publishing_until_shutdown(self.context):
            self._publish_status(self._status(level, message, {"state": state,
                                                               **self._common_values()}))
        if became_stale and self._last_block_s is not None:
            self.get_logger().warning(message)

    def _stream_state(self, now: float) -> str:
        if self._last_block_s is None or now - self._last_block_s > self._stale_timeout_s:
            return "stale"
        if self._monitor.operating_point is None:
            return "waiting_for_operating_point"
        return monitor_state(self._monitor.detector)

    # -- messages -------------------------------------------------------------------------------
    def _heartbeat(self, state: str, now: float) -> tuple[bytes, str]:
        if state == "stale":
            since = ("yet" if self._last_block_s is None
                     else f"for {now - self._last_block_s:.1f} s")
            topic = self._block_subscription.topic_name
            return DiagnosticStatus.STALE, f"no blocks on {topic} {since}"
        if state == "waiting_for_operating_point":
            message = (f"waiting for the operating point ('{diagnostic_name(self.gearbox_name)}' "
                       f"on {DIAGNOSTICS_TOPIC}, or set speed_rpm): {self._monitor.blocks_held} "
                       f"blocks held, {self._monitor.blocks_dropped} dropped")
            return (DiagnosticStatus.WARN if self._monitor.blocks_dropped else DiagnosticStatus.OK,
                    message)
        detector = self._monitor.detector
        if state == "learning":
            collected, needed = detector.learning_progress
            return DiagnosticStatus.OK, f"learning the baseline: {collected}/{needed} revolutions"
        return self._level_of(detector.level), f"{state}: waiting for the next window"

    def _common_values(self) -> dict[str, Any]:
        detector = self._monitor.detector
        collected, needed = detector.learning_progress
        operating_point = self._monitor.operating_point
        return {"learning_progress": collected / needed, "baseline_revolutions": collected,
                "speed_rpm": math.nan if operating_point is None else operating_point.speed_rpm,
                "torque_Nm": math.nan if operating_point is None else operating_point.torque_Nm,
                "windows": self.windows_published, "stream_events": self.stream_events,
                "blocks_dropped": self._monitor.blocks_dropped}

    @staticmethod
    def _level_of(level: AlarmLevel | None) -> bytes:
        return DiagnosticStatus.STALE if level is None else _LEVEL_BYTES[level.diagnostic_level]

    @staticmethod
    def _window_message(result: WindowResult) -> str:
        if result.level is AlarmLevel.NOT_APPLICABLE:
            return "baseline not applicable at this operating point"
        fired = f", fired: {', '.join(result.fired)}" if result.fired else ""
        return (f"{result.level.value}: score {result.score:.3g}, severity {result.severity}"
                f"{fired}")

    def _status(self, level: bytes, message: str, values: Mapping[str, Any]) -> DiagnosticStatus:
        return DiagnosticStatus(level=level, name=status_name(self.gearbox_name), message=message,
                                hardware_id=self.gearbox_name, values=diagnostic_values(values))

    def _publish_status(self, status: DiagnosticStatus) -> None:
        self._last_status_s = time.monotonic()
        stamp = time_msg(self.get_clock().now().nanoseconds)
        self._diagnostics.publish(DiagnosticArray(header=Header(stamp=stamp), status=[status]))

    def _publish_alarm_state(self, cause: AlarmTransition | str) -> None:
        """Publish the alarm state on the latched topic when it changed (or at the start)."""
        detector = self._monitor.detector
        state = monitor_state(detector)
        if state == self._alarm_state:
            return
        values: dict[str, Any] = {"state": state, "previous_state": self._alarm_state or "none"}
        if isinstance(cause, AlarmTransition):
            stamp_ns = round(cause.time_s * _NS_PER_S)
            message = cause.reason
            values.update(severity=cause.severity, fired=",".join(cause.fired),
                          fired_count=len(cause.fired))
        else:
            stamp_ns = self.get_clock().now().nanoseconds
            message = cause
            values.update(severity=0, fired="", fired_count=0)
        values["transition_time_s"] = f"{stamp_ns / _NS_PER_S:.9f}"
        self._alarm_state = state
        status = self._status(self._level_of(detector.level), f"{state}: {message}", values)
        with publishing_until_shutdown(self.context):
            self._alarm.publish(DiagnosticArray(header=Header(stamp=time_msg(stamp_ns)),
                                                status=[status]))


def run(args: Sequence[str] | None = None, overrides: Iterable[Parameter] = ()) -> int:
    """Run the node until SIGINT or SIGTERM; returns the exit status (0, or 2 on a bad setting).

    Parameters
    ----------
    args : sequence of str, optional
        Command line for ``rclpy.init`` (``--ros-args ...``); default ``sys.argv``.
    overrides : iterable of Parameter
        Parameter overrides (they win over ``--ros-args -p`` and parameter files).
    """
    return spin_node(lambda: MonitorNode(parameter_overrides=list(overrides)), NODE_NAME, args)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run gear_monitor monitor``; returns the exit status."""
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
