"""ROS 2 node ``monitor``: the crack detector on the simulator's live block stream.

Run with ``ros2 run gear_monitor monitor [--ros-args --params-file config/monitor.yaml
-r __ns:=/gearbox1 -p baseline_file:=baseline.npz]`` or ``python -m gear_monitor.nodes.monitor_node``;
topics, QoS, parameters and states are described in ``docs/monitor.md``.

The module has two layers. :class:`StreamMonitor` holds everything between decoded messages and
the detector's verdicts (operating point, held blocks, stream time) and imports no node API, so
the offline analysis (:mod:`gear_monitor.offline.analysis`) runs exactly the same code on a recording.
:class:`MonitorNode` only subscribes, publishes and maps parameters.

Time. The detector is fed ROS time: sample ``k`` of a block is at ``header.stamp + time_s[k] -
time_s[0]``, so window ends and alarm transitions are ROS stamps (the simulator's clock), and a
looped replay or a restarted simulator shows up as a stream event (time or ``sample_index``
going back), after which the detector starts new windows.
"""

from __future__ import annotations

if __name__ == "__main__":      # run as a program: a Ctrl-C during the imports below exits 0
    from gear_vibration_sim.shutdown import exit_quietly_on_signals
    exit_quietly_on_signals()

import math
import time
from dataclasses import replace
from typing import Any, Iterable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from gear_monitor.detection.alarms import AlarmConfig, AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import Baseline, OperatingPoint, minimum_baseline_revolutions
from gear_monitor.detection.detector import (
    DetectorConfig,
    DetectorEvent,
    DetectorEventKind,
    Event,
    WindowResult,
    check_baseline,
)
from gear_monitor.detection.indicators import INDICATOR_NAMES
from gear_monitor.detection.interpolation import load_compiled_kernel
from gear_monitor.detection.pipeline import MonitorUpdate, StreamMonitor, monitor_state, window_values
from gear_monitor.detection.stream_events import StreamEvent
from gear_monitor.messages.status import reported_operating_point, status_name
from gear_monitor.messages.topics import ALARM_TOPIC, INDICATORS_TOPIC, WINDOW_LEVEL_TOPICS, window_levels
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.diagnostics import LEVELS, diagnostic_name, key_values
from gear_vibration_sim.messages.diagnostics_cdr import encode_diagnostic_array
from gear_vibration_sim.messages.stamps import time_msg
from gear_vibration_sim.messages.topics import (
    BLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    SENSOR_FALLBACK_S,
    SENSOR_TOPIC,
    Vector3StampedCdr,
    stream_to_read,
    stream_topic,
)
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.nodes.parameters import descriptor, integers_as_doubles
from gear_vibration_sim.nodes.runner import default_gearbox_name, spin_node
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.numerics.limits import MAX_SPEED_RPM, MAX_TORQUE_NM
from gear_vibration_sim.numerics.sample_block import BlockFormatError
from gear_vibration_sim.units import NS_PER_S

NODE_NAME = "monitor"

#: A status on ``/diagnostics`` at least this often even when no window completes, s.
HEARTBEAT_PERIOD_S = 1.0
#: How often the staleness of the stream is checked, s.
_CHECK_PERIOD_S = 0.25

#: States in which windows are judged (the alarm levels' names, see ``monitor_state``).
_JUDGED_STATES = frozenset(level.value for level in AlarmLevel)
#: Parameters of :class:`AlarmConfig` exposed by the node; changeable at run time.
_ALARM_PARAMETERS = ("k_warn", "k_error", "k_immediate", "clear_ratio", "raise_windows",
                     "clear_windows", "speed_tolerance_fraction", "torque_tolerance_fraction",
                     "indicators")
_DOUBLE_PARAMETERS = ("speed_rpm", "torque_Nm", "stale_timeout_s", "k_warn", "k_error",
                      "k_immediate", "clear_ratio", "speed_tolerance_fraction",
                      "torque_tolerance_fraction")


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
        gear_config = self._value("gear_config")
        # The mesh order of the regular signal is the monitored pinion's tooth count.
        self._mesh_order = load_gear_pair(gear_config or None).pinion.teeth
        config = self._detector_config({})
        baseline = self._load_baseline(config)
        self._monitor = StreamMonitor(config, baseline,
                                      operating_point=self._parameter_operating_point({}),
                                      hold_until_verdict=True)
        self._stale_timeout_s = self._value("stale_timeout_s")

        depth = self._value("queue_depth")
        reliable = dict(history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        volatile = QoSProfile(depth=depth, durability=DurabilityPolicy.VOLATILE, **reliable)
        self._diagnostics = self.create_publisher(
            DiagnosticArray, DIAGNOSTICS_TOPIC,
            QoSProfile(depth=10, durability=DurabilityPolicy.VOLATILE, **reliable))
        self._indicators = self.create_publisher(DiagnosticArray, INDICATORS_TOPIC, volatile)
        self._window_levels = {topic: self.create_publisher(Vector3Stamped, topic, volatile)
                               for topic in WINDOW_LEVEL_TOPICS}
        self._level_cdr = Vector3StampedCdr(self.gearbox_name)
        # Latched: a dashboard that starts later gets the current alarm state at once.
        self._alarm = self.create_publisher(
            DiagnosticArray, ALARM_TOPIC,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, **reliable))
        # Raw: a block is decoded from its CDR bytes without building an rclpy message first.
        self._block_qos = volatile
        self._sensorless_since: float | None = None    # since when only a block stream is published
        self._block_subscription = self._subscribe_blocks(stream_topic(config.channel))
        # Raw: every status of the fleet arrives here, for every monitor of a process; only the
        # messages that hold this gearbox's simulator status (its name, NUL-terminated in the
        # CDR) are deserialized.
        self._status_key = diagnostic_name(self.gearbox_name).encode() + b"\x00"
        self._status_subscription = self.create_subscription(
            DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_status_bytes,
            QoSProfile(depth=50, **reliable), raw=True)

        self.windows_published = 0
        self.stream_events = 0
        self.blocks_received = 0
        self._last_block_s: float | None = None
        self._last_status_s = -math.inf
        # The last window's level, message and values: what a heartbeat repeats while judging.
        self._last_window: tuple[bytes, str, dict[str, Any]] | None = None
        self._status_level: bytes | None = None
        self._state = ""
        self._alarm_state = ""
        self._bad_block_reported = False
        self.add_pre_set_parameters_callback(integers_as_doubles(_DOUBLE_PARAMETERS))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self.create_timer(_CHECK_PERIOD_S, self._check_stream)
        load_compiled_kernel()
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
             descriptor("The simulator's gearbox_name (its diagnostics hardware_id and blocks' "
                         "frame_id); default: the namespace, or 'gearbox', as the simulator's."
                         + fixed, read_only=True)),
            ("gear_config", "",
             descriptor("Gear-pair YAML of the monitored gearbox (its pinion's tooth count is the "
                         "mesh order of the regular signal); empty = the paper's Table 2, as the "
                         "simulator's gear_config." + fixed, read_only=True)),
            ("baseline_file", "",
             descriptor("Baseline .npz to monitor against (gear-monitor baseline); empty = learn "
                         "one from the first baseline_revolutions revolutions." + fixed,
                         read_only=True)),
            ("channel", defaults.channel,
             descriptor("Block channel monitored: " + ", ".join(CHANNEL_NAMES) + "." + fixed,
                         read_only=True)),
            ("points_per_revolution", defaults.points_per_revolution,
             descriptor("Angle points per resampled revolution." + fixed, read_only=True,
                         value_range=(minimum_points, 1 << 16), integer=True)),
            ("band_fraction", defaults.band_fraction,
             descriptor("Analysis band as a fraction of the sample rate: orders above it (the "
                         "acquisition's alias-free band, fs / 2.56 by default) are not analysed."
                         + fixed, read_only=True, value_range=(1e-3, 0.5))),
            ("window_revolutions", defaults.window_revolutions,
             descriptor("Revolutions per monitored window." + fixed, read_only=True,
                         value_range=(2, 100000), integer=True)),
            ("hop_revolutions", defaults.hop_revolutions,
             descriptor("Revolutions between window ends (a verdict every hop)." + fixed,
                         read_only=True, value_range=(1, 100000), integer=True)),
            ("baseline_revolutions", defaults.baseline_revolutions,
             descriptor("Healthy revolutions learned into the baseline, at least "
                         "window + 9 hops." + fixed, read_only=True,
                         value_range=(minimum_baseline_revolutions(2, 1), 10**7), integer=True)),
            ("settle_revolutions", defaults.settle_revolutions,
             descriptor("Revolutions skipped after the start and after each stream "
                         "discontinuity." + fixed, read_only=True, value_range=(0, 10**7),
                         integer=True)),
            ("queue_depth", 100,
             descriptor("History depth of the block subscription (100 = 5 s of 50 ms "
                         "blocks)." + fixed, read_only=True, value_range=(1, 100000),
                         integer=True)),
            ("speed_rpm", 0.0,
             descriptor("Pinion speed of the operating point, rpm; 0 = take speed and torque "
                         "from the simulator's status on /diagnostics.",
                         value_range=(0.0, MAX_SPEED_RPM))),
            ("torque_Nm", 0.0,
             descriptor("Torque of the operating point, N m (used when speed_rpm > 0).",
                         value_range=(0.0, MAX_TORQUE_NM))),
            ("stale_timeout_s", 2.0,
             descriptor("Seconds without a block after which the status is STALE.",
                         value_range=(0.1, 3600.0))),
            ("k_warn", alarm.k_warn,
             descriptor("WARN threshold, baseline spreads.", value_range=(1e-6, 1e6))),
            ("k_error", alarm.k_error,
             descriptor("ERROR threshold, baseline spreads (> k_warn).",
                         value_range=(1e-6, 1e6))),
            ("k_immediate", alarm.k_immediate,
             descriptor("Score at which one window raises ERROR at once (>= k_error).",
                         value_range=(1e-6, 1e12))),
            ("clear_ratio", alarm.clear_ratio,
             descriptor("Clear thresholds as a fraction of the raise thresholds.",
                         value_range=(1e-6, 1.0))),
            ("raise_windows", alarm.raise_windows,
             descriptor("Consecutive windows over a threshold that raise its level.",
                         value_range=(1, 10000), integer=True)),
            ("clear_windows", alarm.clear_windows,
             descriptor("Consecutive windows under a clear threshold that lower the level.",
                         value_range=(1, 10000), integer=True)),
            ("speed_tolerance_fraction", alarm.speed_tolerance_fraction,
             descriptor("Relative speed difference from the baseline's beyond which it does "
                         "not apply.", value_range=(0.0, 1.0))),
            ("torque_tolerance_fraction", alarm.torque_tolerance_fraction,
             descriptor("Relative torque difference from the baseline's beyond which it does "
                         "not apply.", value_range=(0.0, 1.0))),
            ("indicators", list(alarm.indicators),
             descriptor("Indicators whose z-scores raise alarms, among "
                         + ", ".join(INDICATOR_NAMES) + ".")),
        ]
        for name, default, parameter_descriptor in declarations:
            self.declare_parameter(name, default, parameter_descriptor)

    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _alarm_config(self, changes: Mapping[str, Any]) -> AlarmConfig:
        return AlarmConfig(**{name: changes.get(name, self._value(name))
                              for name in _ALARM_PARAMETERS})

    def _detector_config(self, changes: Mapping[str, Any]) -> DetectorConfig:
        return DetectorConfig(
            channel=self._value("channel"),
            points_per_revolution=self._value("points_per_revolution"),
            band_fraction=self._value("band_fraction"),
            baseline_revolutions=self._value("baseline_revolutions"),
            settle_revolutions=self._value("settle_revolutions"),
            window_revolutions=self._value("window_revolutions"),
            hop_revolutions=self._value("hop_revolutions"),
            components=replace(DetectorConfig().components, mesh_order=self._mesh_order),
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

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a change as a whole, then apply it; a rejected change changes nothing.

        rclpy calls this once per ``set_parameters_atomically`` request, but once per parameter
        of a plain ``set_parameters`` request: only the atomic request is all or nothing."""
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
            self._last_window = None            # the windows start again
            if self._monitor.reconfigure(config):
                self.get_logger().warning("alarm settings changed: baseline learning restarts")
            self.get_logger().info("alarm settings changed: windows and alarm level start again")
            self._publish_alarm_state("alarm settings changed")
        return SetParametersResult(successful=True)

    # -- callbacks ------------------------------------------------------------------------------
    def _on_status_bytes(self, data: bytes) -> None:
        if self._status_key in data:
            self._on_status(deserialize_message(data, DiagnosticArray))

    def _on_status(self, msg: DiagnosticArray) -> None:
        try:
            operating_point = reported_operating_point(msg, self.gearbox_name)
        except ParameterError as error:
            self.get_logger().warning(f"ignoring the simulator's status: {error}",
                                      throttle_duration_sec=10.0)
            return
        if operating_point is not None:
            self._publish_update(self._monitor.on_reported_operating_point(operating_point))

    def _on_block(self, data: bytes) -> None:
        self.blocks_received += 1
        try:
            update = self._monitor.on_block(decode_block(data))
        except BlockFormatError as error:
            if not self._bad_block_reported:
                self.get_logger().error(f"ignoring blocks: {error}")
                self._bad_block_reported = True
            return
        self._last_block_s = time.monotonic()
        self._publish_update(update)

    def _publish_update(self, update: MonitorUpdate) -> None:
        """Log the events and publish every completed window, at once (no extra hop)."""
        for event in update.events:
            self._log_event(event)
            if isinstance(event, StreamEvent):
                self._last_window = None        # the windows start again
        # Numeric copies for plotting: built and published only while subscribed.
        heard = {topic: publisher for topic, publisher in self._window_levels.items()
                 if update.results and publisher.get_subscription_count()}
        for result in update.results:
            self.windows_published += 1
            self._last_window = (self._level_of(result.level), self._window_message(result),
                                 window_values(result))
            level, message, values = self._last_window
            status = self._status(level, message, {**values, **self._common_values()})
            stamp_ns = round(result.end_time_s * NS_PER_S)
            self._indicators.publish(_status_array(stamp_ns, status))
            if heard:
                for topic, message in window_levels(result, status.level[0], self._level_cdr, stamp_ns):
                    if topic in heard:
                        heard[topic].publish(message)
            # /diagnostics at the rate of diagnostic_updater, and at once when the level moves:
            # every monitor and recorder of the fleet receives it (each window is on
            # monitor/indicators).
            if (status.level != self._status_level
                    or time.monotonic() - self._last_status_s >= HEARTBEAT_PERIOD_S):
                self._publish_status(status)
        bad = [e for e in update.events if isinstance(e, DetectorEvent)
               and e.kind is DetectorEventKind.BAD_DATA]
        if update.events:
            transitions = [e for e in update.events if isinstance(e, AlarmTransition)]
            self._publish_alarm_state(transitions[-1] if transitions else
                                      bad[-1].message if bad else "baseline learned")
        if bad and self._monitor.detector.bad_samples:
            # At once, not at the next heartbeat: the monitor is blind from now on.
            self._publish_status(self._status(self._bad_data_level(), self._bad_data_message(),
                                              {"state": "bad_data", **self._common_values()}))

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

    def _subscribe_blocks(self, topic: str):
        self._block_topic = topic
        return self.create_subscription(PointCloud2, topic, self._on_block, self._block_qos, raw=True)

    def _follow_stream(self, now: float) -> None:
        """Read the sensor stream when it carries the monitored channel, but the block stream
        while only that one is published (a simulator or a recording from before the sensor
        stream), and back when the sensors appear (``topics.stream_to_read``)."""
        channel = self._monitor.detector.config.channel
        if (self._block_topic == stream_topic(channel) and self._last_block_s is not None
                and now - self._last_block_s < SENSOR_FALLBACK_S):
            self._sensorless_since = None        # its own stream flows: nothing to look up
            return
        sensors = self.count_publishers(SENSOR_TOPIC) > 0
        if sensors or self.count_publishers(BLOCK_TOPIC) == 0:
            self._sensorless_since = None
        elif self._sensorless_since is None:
            self._sensorless_since = now
        topic = stream_to_read(channel, sensors_published=sensors, sensorless_s=(
            0.0 if self._sensorless_since is None else now - self._sensorless_since))
        if topic != self._block_topic:
            self.destroy_subscription(self._block_subscription)
            self._block_subscription = self._subscribe_blocks(topic)
            self.get_logger().info(f"reading {self._block_subscription.topic_name}")

    def _check_stream(self) -> None:
        """Publish STALE as soon as the stream stops, and a status at least every second."""
        now = time.monotonic()
        self._follow_stream(now)
        state = self._stream_state(now)
        became_stale = state == "stale" and self._state != "stale"
        self._state = state
        if not became_stale and now - self._last_status_s < HEARTBEAT_PERIOD_S:
            return
        level, message = self._heartbeat(state, now)
        values = {"state": state, **self._common_values()}
        if self._last_window is not None and state in _JUDGED_STATES:
            # Judging: the heartbeat repeats the last window's verdict and evidence.
            level, message, window = self._last_window
            values = {**window, **values}
        self._publish_status(self._status(level, message, values))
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
        if state == "bad_data":
            return self._bad_data_level(), self._bad_data_message()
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
                "mesh_order": self._mesh_order,
                "windows": self.windows_published, "stream_events": self.stream_events,
                "blocks_received": self.blocks_received,
                "blocks_dropped": self._monitor.blocks_dropped,
                "bad_samples": detector.bad_samples, "bad_samples_total": detector.bad_samples_total}

    def _bad_data_level(self) -> bytes:
        """WARN while blind (ERROR stays ERROR): bad data must never read as health."""
        level = self._monitor.detector.level
        return LEVELS[level.diagnostic_level] if level is AlarmLevel.ERROR else DiagnosticStatus.WARN

    def _bad_data_message(self) -> str:
        detector = self._monitor.detector
        return (f"bad_data: {detector.bad_samples} samples of {detector.config.channel}, the "
                f"shaft angle or the time non-finite or out of range since the last judged "
                f"window; not judged")

    @staticmethod
    def _level_of(level: AlarmLevel | None) -> bytes:
        return DiagnosticStatus.STALE if level is None else LEVELS[level.diagnostic_level]

    @staticmethod
    def _window_message(result: WindowResult) -> str:
        if result.level is AlarmLevel.NOT_APPLICABLE:
            return "baseline not applicable at this operating point"
        fired = f", fired: {', '.join(result.fired)}" if result.fired else ""
        return (f"{result.level.value}: score {result.score:.3g}, severity {result.severity}"
                f"{fired}")

    def _status(self, level: bytes, message: str, values: Mapping[str, Any]) -> DiagnosticStatus:
        return DiagnosticStatus(level=level, name=status_name(self.gearbox_name), message=message,
                                hardware_id=self.gearbox_name, values=key_values(values))

    def _publish_status(self, status: DiagnosticStatus) -> None:
        self._last_status_s, self._status_level = time.monotonic(), status.level
        self._diagnostics.publish(_status_array(self.get_clock().now().nanoseconds, status))

    def _publish_alarm_state(self, cause: AlarmTransition | str) -> None:
        """Publish the alarm state on the latched topic when it changed (or at the start)."""
        detector = self._monitor.detector
        state = monitor_state(detector)
        if state == self._alarm_state:
            return
        values: dict[str, Any] = {"state": state, "previous_state": self._alarm_state or "none"}
        if isinstance(cause, AlarmTransition):
            stamp_ns = round(cause.time_s * NS_PER_S)
            message = cause.reason
            values.update(severity=cause.severity, fired=",".join(cause.fired),
                          fired_count=len(cause.fired))
        else:
            stamp_ns = self.get_clock().now().nanoseconds
            message = cause
            values.update(severity=0, fired="", fired_count=0)
        values["transition_time_s"] = f"{stamp_ns / NS_PER_S:.9f}"
        self._alarm_state = state
        level = self._bad_data_level() if state == "bad_data" else self._level_of(detector.level)
        status = self._status(level, f"{state}: {message}", values)
        self._alarm.publish(_status_array(stamp_ns, status))


def _status_array(stamp_ns: int, status: DiagnosticStatus) -> bytes:
    """The serialized ``DiagnosticArray`` of ``status`` stamped ``stamp_ns``."""
    return encode_diagnostic_array(DiagnosticArray(header=Header(stamp=time_msg(stamp_ns)),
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
    from gear_vibration_sim.shutdown import end_process
    end_process(main())
