"""ROS 2 node ``dashboard``: the fleet's live state in a browser, ``http://127.0.0.1:8765/``.

Run with ``gear-monitor dashboard [--port P] [--host H]``, ``ros2 run gear_monitor dashboard`` or
``python -m gear_monitor.nodes.dashboard_node [--ros-args -p port:=8765]``; the page, the data
path and the security rules are described in ``docs/dashboard.md``.

Gearboxes are found by their topics: every ``<ns>/vibration/sensors`` or ``<ns>/vibration/block``
(``sensor_msgs/PointCloud2``) on the graph, in any namespace, is a gearbox, checked every second.
For each the node subscribes to ``<ns>/monitor/indicators`` and the latched
``<ns>/monitor/alarm``; ``/diagnostics`` gives the simulator's true state and the monitor's
status. Every message is taken as raw CDR and read without rclpy message objects (statuses by
:func:`~gear_vibration_sim.messages.diagnostics_cdr.decode_statuses`, blocks by
:func:`~gear_vibration_sim.messages.block_cdr.decode_block`). A gearbox's blocks (its sensor
stream, or its block stream if the channel shown is not a sensor's or no sensor stream is
published) are subscribed to while the baseline average shown is learned from the stream's start,
and after that only while a page shows that gearbox. The web server
(:mod:`gear_monitor.dashboard.server`) runs in a thread of this process and reads what the
callbacks store in a :class:`~gear_monitor.dashboard.fleet.Fleet`.
"""

from __future__ import annotations

if __name__ == "__main__":      # run as a program: a Ctrl-C during the imports below exits 0
    from gear_vibration_sim.shutdown import exit_quietly_on_signals
    exit_quietly_on_signals()

import time
from typing import Any, Iterable, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from gear_monitor.dashboard import DEFAULT_HOST, DEFAULT_PORT
from gear_monitor.dashboard.fleet import Fleet
from gear_monitor.dashboard.reduction import DashboardConfig
from gear_monitor.dashboard.server import DashboardServer, is_loopback
from gear_monitor.detection.baseline import Baseline
from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.interpolation import load_compiled_kernel
from gear_monitor.errors import MonitorError
from gear_monitor.messages.topics import ALARM_TOPIC, INDICATORS_TOPIC
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.diagnostics_cdr import (
    DiagnosticsFormatError,
    Status,
    decode_statuses,
)
from gear_vibration_sim.messages.topics import (
    BLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    SENSOR_TOPIC,
    stream_to_read,
)
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.nodes.parameters import descriptor, integers_as_doubles
from gear_vibration_sim.nodes.runner import default_gearbox_name, spin_node
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.numerics.sample_block import BlockFormatError

NODE_NAME = "dashboard"
BLOCK_TYPE = "sensor_msgs/msg/PointCloud2"
#: How often the graph is searched for new gearboxes, s.
DISCOVERY_PERIOD_S = 1.0
#: How often the node checks which gearboxes the pages show, s.
VIEW_CHECK_PERIOD_S = 0.5
#: How long a gearbox's blocks stay subscribed after the last page stopped showing it, s.
UNVIEWED_GRACE_S = 5.0
_DOUBLES = ("update_rate_hz", "stale_timeout_s", "history_s", "k_warn", "k_error")


class DashboardError(MonitorError):
    """The dashboard cannot serve (its address cannot be bound)."""


class DashboardNode(Node):
    """Subscribe to every gearbox's topics and serve the dashboard page (see the module doc).

    Raises
    ------
    GearSimError
        A parameter is out of range (:class:`ParameterError`), the baseline file is unreadable
        or the address cannot be bound (:class:`DashboardError`).
    """

    def __init__(self, **node_options: Any):
        super().__init__(NODE_NAME, **node_options)
        self._declare_parameters()
        value = self._value
        pair = load_gear_pair(value("gear_config") or None)
        config = DashboardConfig(
            channel=value("channel"), pinion_teeth=pair.pinion.teeth,
            waveform_columns=value("waveform_columns"), spectrum_bins=value("spectrum_bins"),
            points_per_revolution=value("points_per_revolution"),
            window_revolutions=value("window_revolutions"),
            settle_revolutions=value("settle_revolutions"),
            baseline_revolutions=value("baseline_revolutions"))
        if not value("k_error") > value("k_warn"):
            raise ParameterError("k_error", value("k_error"), f"> k_warn = {value('k_warn'):g}")
        self.fleet = Fleet(config, stale_timeout_s=value("stale_timeout_s"),
                           history_s=value("history_s"),
                           thresholds=(value("k_warn"), value("k_error")),
                           baseline_average=self._baseline_average(config))
        self.server = DashboardServer(self.fleet, value("host"), value("port"),
                                      update_rate_hz=value("update_rate_hz"),
                                      log=self.get_logger().info)
        reliable = dict(history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        self._block_qos = QoSProfile(depth=20, durability=DurabilityPolicy.VOLATILE, **reliable)
        self._indicator_qos = QoSProfile(depth=50, durability=DurabilityPolicy.VOLATILE, **reliable)
        self._alarm_qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, **reliable)
        self._gearbox_subscriptions: dict[str, list] = {}
        self._block_subscriptions: dict[str, Any] = {}
        self._last_viewed_s: dict[str, float] = {}
        self._found_s: dict[str, float] = {}
        self._bad_block_reported = False
        self._bad_status_reported = False
        self.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                 QoSProfile(depth=50, **reliable), raw=True)
        self.add_pre_set_parameters_callback(integers_as_doubles(_DOUBLES))
        try:
            self.server.start()
        except OSError as error:
            raise DashboardError(f"cannot serve on {value('host')}:{value('port')}: "
                                 f"{error.strerror or error}") from None
        if not is_loopback(self.server.host):
            self.get_logger().warning(
                f"serving on {self.server.host}, not only this machine: anyone who can reach "
                f"port {self.server.port} sees the fleet (the page is read-only)")
        self.get_logger().info(f"dashboard at {self.server.url}")
        load_compiled_kernel()      # before the first gearbox's blocks (see its docstring)
        self._discover()
        self.create_timer(DISCOVERY_PERIOD_S, self._discover)
        self.create_timer(VIEW_CHECK_PERIOD_S, self._follow_views)

    # -- parameters -----------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        fixed = " Read-only: fixed for the run."
        defaults = DashboardConfig()
        monitor = DetectorConfig()
        declarations = [
            ("host", DEFAULT_HOST, descriptor(
                "Address the web server binds; anything but loopback is warned about." + fixed,
                read_only=True)),
            ("port", DEFAULT_PORT, descriptor("TCP port of the web server (0 = any free one)."
                                              + fixed, read_only=True, value_range=(0, 65535),
                                              integer=True)),
            ("update_rate_hz", 10.0, descriptor("Pushes to each page per second." + fixed,
                                                read_only=True, value_range=(1.0, 60.0))),
            ("stale_timeout_s", 3.0, descriptor(
                "Seconds without a block, window or simulator status after which a gearbox "
                "shows STALE." + fixed,
                read_only=True, value_range=(0.1, 3600.0))),
            ("history_s", 300.0, descriptor("Span of the z-score chart, s." + fixed,
                                            read_only=True, value_range=(10.0, 86400.0))),
            ("k_warn", monitor.alarm.k_warn, descriptor(
                "WARN threshold drawn on the z-score chart (the monitor's k_warn)." + fixed,
                read_only=True, value_range=(1e-6, 1e6))),
            ("k_error", monitor.alarm.k_error, descriptor(
                "ERROR threshold drawn on the z-score chart (the monitor's k_error)." + fixed,
                read_only=True, value_range=(1e-6, 1e6))),
            ("gear_config", "", descriptor(
                "Gear-pair YAML of the simulators (its pinion tooth count places the mesh "
                "harmonics); empty = the paper's Table 2." + fixed, read_only=True)),
            ("channel", defaults.channel, descriptor(
                "Block channel shown: " + ", ".join(CHANNEL_NAMES) + "." + fixed,
                read_only=True)),
            ("waveform_columns", defaults.waveform_columns, descriptor(
                "Min/max columns of the one-second waveform." + fixed, read_only=True,
                value_range=(10, 10000), integer=True)),
            ("spectrum_bins", defaults.spectrum_bins, descriptor(
                "Most spectrum values sent (peak of each group of FFT bins)." + fixed,
                read_only=True, value_range=(10, 100000), integer=True)),
            ("points_per_revolution", defaults.points_per_revolution, descriptor(
                "Angle points of the synchronous average." + fixed, read_only=True,
                value_range=(8, 1 << 16), integer=True)),
            ("window_revolutions", defaults.window_revolutions, descriptor(
                "Revolutions in the synchronous average shown." + fixed, read_only=True,
                value_range=(1, 100000), integer=True)),
            ("settle_revolutions", defaults.settle_revolutions, descriptor(
                "Revolutions skipped before the baseline average is learned." + fixed,
                read_only=True, value_range=(0, 10**7), integer=True)),
            ("baseline_revolutions", defaults.baseline_revolutions, descriptor(
                "Revolutions averaged into the baseline shown (without baseline_file)." + fixed,
                read_only=True, value_range=(1, 10**7), integer=True)),
            ("baseline_file", "", descriptor(
                "Monitor baseline .npz whose average is shown as the baseline; empty = learn "
                "one from each stream's start." + fixed, read_only=True)),
        ]
        for name, default, parameter_descriptor in declarations:
            self.declare_parameter(name, default, parameter_descriptor)

    def _value(self, name: str) -> Any:
        return self.get_parameter(name).value

    def _baseline_average(self, config: DashboardConfig):
        path = self._value("baseline_file")
        if not path:
            return None
        baseline = Baseline.load(path)
        if baseline.average.size != config.points_per_revolution:
            raise ParameterError("points_per_revolution", config.points_per_revolution,
                                 f"{baseline.average.size} (the baseline file's)")
        if baseline.channel != config.channel:
            raise ParameterError("channel", config.channel, f"{baseline.channel!r} (the baseline file's)")
        return baseline.average

    # -- discovery and callbacks ----------------------------------------------------------------
    def _discover(self) -> None:
        suffixes = ("/" + SENSOR_TOPIC, "/" + BLOCK_TOPIC)
        for topic, types in self.get_topic_names_and_types():
            suffix = next((suffix for suffix in suffixes if topic.endswith(suffix)), None)
            if suffix is None or BLOCK_TYPE not in types:
                continue
            namespace = topic[:-len(suffix)]
            if namespace in self._gearbox_subscriptions:
                continue
            self.fleet.add(namespace, default_gearbox_name(namespace))
            self._found_s[namespace] = time.monotonic()
            self._gearbox_subscriptions[namespace] = [
                self.create_subscription(DiagnosticArray, f"{namespace}/{INDICATORS_TOPIC}",
                                         self._indicators_callback(namespace), self._indicator_qos,
                                         raw=True),
                self.create_subscription(DiagnosticArray, f"{namespace}/{ALARM_TOPIC}",
                                         self._alarm_callback(namespace), self._alarm_qos,
                                         raw=True)]
            self.get_logger().info(f"found gearbox {namespace or '/'}")

    def _follow_views(self) -> None:
        """Subscribe to the blocks of the gearboxes a page shows or whose baseline average is
        being learned, and only those: receiving one gearbox's 20 kHz block stream costs a few
        percent of a core."""
        viewed = self.fleet.namespaces_needing_blocks()
        now = time.monotonic()
        for namespace in viewed:
            self._last_viewed_s[namespace] = now
            topic = None if namespace in self._block_subscriptions else self._stream_of(namespace, now)
            if topic is not None:
                self.fleet.restart_stream(namespace)
                self._block_subscriptions[namespace] = self.create_subscription(
                    PointCloud2, topic, self._block_callback(namespace), self._block_qos, raw=True)
        for namespace in list(self._block_subscriptions):
            if now - self._last_viewed_s.get(namespace, now) > UNVIEWED_GRACE_S:
                self.destroy_subscription(self._block_subscriptions.pop(namespace))

    def _stream_of(self, namespace: str, now: float) -> str | None:
        """The stream of ``namespace`` to read (``topics.stream_to_read``, counting the time
        without a sensor stream from when the gearbox was found), or none while its sensor
        stream, not yet published, may still come."""
        sensors = self.count_publishers(f"{namespace}/{SENSOR_TOPIC}") > 0
        topic = stream_to_read(self.fleet.config.channel, sensors_published=sensors,
                               sensorless_s=now - self._found_s[namespace])
        if topic == SENSOR_TOPIC and not sensors:
            return None                 # not published yet: wait for it, or for the fallback
        return f"{namespace}/{topic}"

    def _block_callback(self, namespace: str):
        def on_block(data: bytes) -> None:
            try:
                self.fleet.on_block(namespace, decode_block(data))
            except BlockFormatError as error:
                self.fleet.bad_blocks += 1
                if not self._bad_block_reported:
                    self.get_logger().error(f"ignoring blocks of {namespace or '/'}: {error}")
                    self._bad_block_reported = True
        return on_block

    def _statuses(self, data: bytes, topic: str) -> tuple[int, list[Status]]:
        """The stamp and statuses of a raw ``DiagnosticArray`` (none if it is not one)."""
        try:
            return decode_statuses(data)
        except DiagnosticsFormatError as error:
            if not self._bad_status_reported:
                self.get_logger().error(f"ignoring a message on {topic}: {error}")
                self._bad_status_reported = True
            return 0, []

    def _indicators_callback(self, namespace: str):
        topic = f"{namespace}/{INDICATORS_TOPIC}"

        def on_indicators(data: bytes) -> None:
            stamp_ns, statuses = self._statuses(data, topic)
            for status in statuses:
                self.fleet.on_indicators(namespace, stamp_ns, status.level, status.message,
                                         status.values)
        return on_indicators

    def _alarm_callback(self, namespace: str):
        topic = f"{namespace}/{ALARM_TOPIC}"

        def on_alarm(data: bytes) -> None:
            received = time.time()
            stamp_ns, statuses = self._statuses(data, topic)
            for status in statuses:
                self.fleet.on_alarm(namespace, stamp_ns, status.level, status.message,
                                    status.values, received)
        return on_alarm

    def _on_diagnostics(self, data: bytes) -> None:
        for status in self._statuses(data, DIAGNOSTICS_TOPIC)[1]:
            self.fleet.on_status(status.hardware_id, status.name, status.level, status.message,
                                 status.values)

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def run(args: Sequence[str] | None = None, overrides: Iterable[Parameter] = ()) -> int:
    """Run the node until SIGINT or SIGTERM; returns the exit status (0, or 2 on a bad setting).

    Parameters
    ----------
    args : sequence of str, optional
        Command line for ``rclpy.init`` (``--ros-args ...``); default ``sys.argv``.
    overrides : iterable of Parameter
        Parameter overrides (they win over ``--ros-args -p`` and parameter files).
    """
    return spin_node(lambda: DashboardNode(parameter_overrides=list(overrides)), NODE_NAME, args)


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run gear_monitor dashboard``; returns the exit status."""
    return run(args)


if __name__ == "__main__":
    from gear_vibration_sim.shutdown import end_process
    end_process(main())
