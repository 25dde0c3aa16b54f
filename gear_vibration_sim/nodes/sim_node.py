"""ROS 2 node ``sim``: the gear pair's vibration, published in real time by a StreamingEngine.

Run with ``ros2 run gear_vibration_sim sim [--ros-args --params-file config/sim.yaml
-r __ns:=/gearbox1 -p speed_rpm:=3000.0]`` or ``python -m gear_vibration_sim.cli.run``. Topics
and messages: :mod:`gear_vibration_sim.messages.topics`; parameters, QoS and diagnostics:
``docs/ros_interface.md``.

Pacing. Sample ``k`` is stamped ``start + k / sample_rate`` on the ROS clock (system time, or
``/clock`` with ``use_sim_time``; with simulated time the run starts at the first clock reading
that is not zero). A timer at the block period publishes, at each tick, every whole block that the
clock says is complete: ``floor(elapsed * sample_rate / block_samples)`` blocks since the start,
minus those already published. Counting from the clock rather than from ticks keeps the sample
count equal to elapsed time x rate (within one block) whatever the timer's jitter, catches up
after a stall, and never drops or repeats a sample. One tick publishes at most one second of
blocks, so the executor keeps serving parameter requests while the node catches up.

Changes. Speed, torque, noise and crack set through parameters take effect at the next block,
continuously (the engine keeps its state; the torque is ramped). A crack schedule changes the
crack at given simulated times, exactly at the sample of that time (the block is simulated in
two parts), and the node then updates ``crack_depth_mm`` and ``crack_angle_deg`` so that they
always show the crack in force.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos_overriding_options import QoSOverridingOptions

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.diagnostics import TruthTracker, diagnostics_message, operating_point
from gear_vibration_sim.messages.diagnostics_cdr import encode_diagnostic_array
from gear_vibration_sim.messages.topics import (
    BLOCK_TOPIC,
    BURST_S,
    DIAGNOSTICS_TOPIC,
    LEVEL_TOPICS,
    SENSOR_TOPIC,
    TACH_TOPIC,
    TRUTH_TOPIC,
    MessageBuilder,
    topic_layout,
)
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.channels import SENSOR_CHANNELS
from gear_vibration_sim.numerics.crack_schedule import CrackChange, crack_schedule, validated_crack
from gear_vibration_sim.numerics.engine import SimulationBlock, StreamingEngine
from gear_vibration_sim.numerics.limits import (
    BLOCK_DURATION_RANGE_S,
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_NOISE_STD,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    MAX_SAMPLE_RATE_HZ,
    MAX_SEED,
    MAX_SPEED_RPM,
    MAX_TORQUE_NM,
    MIN_SAMPLE_RATE_HZ,
    MIN_SPEED_RPM,
    check_noise_std,
    check_speed_rpm,
    check_torque_nm,
    random_seed,
    samples_per_block,
)
from gear_vibration_sim.numerics.operating import OperatingProfile
from gear_vibration_sim.units import NS_PER_S

from .parameters import descriptor, integers_as_doubles
from .qos import rclpy_profile
from .runner import default_gearbox_name

NODE_NAME = "sim"
#: Read-only parameters of the operating profile (``operating.OperatingProfile``'s fields).
PROFILE_PARAMETERS = ("speed_wander_fraction", "speed_wander_time_s", "speed_jitter_fraction",
                      "speed_jitter_time_s", "torque_band_fraction", "torque_time_s")
DEFAULT_CRACK_ANGLE_DEG = 50.0
DIAGNOSTICS_PERIOD_S = 1.0


# Double parameters (an integer set at run time is taken as the double it means), the schedule
# arrays, and every parameter the set-parameters callback applies.
_DOUBLE_PARAMETERS = ("speed_rpm", "torque_Nm", "crack_depth_mm", "crack_angle_deg", "noise_std",
                      "sample_rate_hz", "block_duration_s") + PROFILE_PARAMETERS
_SCHEDULE_PARAMETERS = ("crack_schedule_times_s", "crack_schedule_depths_mm",
                        "crack_schedule_angles_deg")
_RUNTIME_PARAMETERS = ("speed_rpm", "torque_Nm", "noise_std", "crack_depth_mm", "crack_angle_deg",
                       "cracked_tooth") + _SCHEDULE_PARAMETERS


@dataclass(frozen=True)
class RuntimeSettings:
    """The operating point the parameters ask for (validated)."""

    speed_rpm: float
    torque_Nm: float
    noise_std: float
    crack: RootCrack
    schedule: tuple[CrackChange, ...]


def blocks_due(elapsed_ns: int, sample_rate: Fraction, block_samples: int) -> int:
    """Whole blocks complete ``elapsed_ns`` after the start (exact; 0 before the start)."""
    if elapsed_ns <= 0:
        return 0
    return (elapsed_ns * sample_rate.numerator) // (sample_rate.denominator * NS_PER_S * block_samples)


class SimNode(Node):
    """Publish the vibration of one simulated gearbox in real time (see the module docstring).

    Parameters
    ----------
    seed_offset : int
        Added to a given ``seed`` parameter (not to -1, which draws a random seed): gearbox ``k``
        of a fleet hosted in one process (``gear-sim run --gearboxes N``) and of the demo runs
        with ``seed + k``, so one ``-p seed:=S`` for the whole process gives each its own noise.
    **node_options
        Passed to :class:`rclpy.node.Node` (``namespace``, ``context``, ``parameter_overrides``, ...).

    Raises
    ------
    GearSimError
        A parameter is out of range (:class:`ParameterError`) or the gear config is unreadable.
    rclpy.exceptions.ParameterException
        A parameter override has the wrong type or is outside its descriptor's range.
    """

    def __init__(self, *, seed_offset: int = 0, **node_options: Any):
        super().__init__(NODE_NAME, **node_options)
        self._declare_parameters()
        pair = load_gear_pair(self._value("gear_config") or None)
        self._declare_runtime_parameters(pair.pinion.teeth)

        self.gearbox_name = self._value("gearbox_name")
        seed = self._value("seed")
        self.seed = random_seed() if seed == -1 else seed + seed_offset
        if self.seed > MAX_SEED:
            raise ParameterError("seed", seed, f"[-1, {MAX_SEED - seed_offset}] for gearbox "
                                 f"{seed_offset} of a fleet (seed + {seed_offset} <= {MAX_SEED})")
        sample_rate_hz = self._value("sample_rate_hz")
        # The engine checks speed, torque, noise, profile and the crack, with the parameters' names.
        self.operating_profile = OperatingProfile(**{name: self._value(name) for name in PROFILE_PARAMETERS})
        self._engine = StreamingEngine(
            pair, sample_rate_hz=sample_rate_hz, seed=self.seed, speed_rpm=self._value("speed_rpm"),
            torque_Nm=self._value("torque_Nm"), noise_std=self._value("noise_std"),
            crack=RootCrack.from_mm_deg(self._value("crack_depth_mm"), self._value("crack_angle_deg"),
                                        self._value("cracked_tooth")),
            profile=self.operating_profile)
        self._profile = self._engine.mesh_stiffness_model.pinion_profile
        self.block_samples = samples_per_block(sample_rate_hz, self._value("block_duration_s"))
        self.block_duration_s = self.block_samples / sample_rate_hz
        self._rate = Fraction(sample_rate_hz)
        self._block_period_ns = round(self.block_duration_s * NS_PER_S)
        self._max_blocks_per_tick = max(1, math.ceil(BURST_S * sample_rate_hz / self.block_samples))

        self._settings = self._runtime_settings({})
        self._crack = self._settings.crack
        self._pending_changes = list(self._settings.schedule)

        # Data topics accept the standard start-up overrides of history, depth and reliability
        # (-p qos_overrides./gearbox1/vibration/block.publisher.depth:=100).
        self._topic_publishers = {
            spec.name: self.create_publisher(
                spec.msg_type, spec.name, rclpy_profile(spec.qos),
                qos_overriding_options=None if spec.name in (DIAGNOSTICS_TOPIC, TRUTH_TOPIC)
                else QoSOverridingOptions.with_default_policies())
            for spec in topic_layout(sample_rate_hz, self.block_samples)}
        self._builder: MessageBuilder | None = None
        self._truth = TruthTracker(self.gearbox_name, self.seed)
        self._due_truth: list[DiagnosticArray] = []

        self.blocks_published = 0
        self.tach_published = 0
        self.samples_published = 0
        self.overruns = 0
        self._start_ns: int | None = None
        self._worst_lag_s = 0.0
        self._overruns_reported = 0
        self._cpu_mark = (time.monotonic(), time.process_time())

        self.add_pre_set_parameters_callback(integers_as_doubles(_DOUBLE_PARAMETERS, _SCHEDULE_PARAMETERS))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # The start is read before the timer exists, so tick k finds exactly k blocks due.
        now_ns = self.get_clock().now().nanoseconds
        if now_ns > 0:
            self._start(now_ns)
        self._block_timer = self.create_timer(self.block_duration_s, self._publish_due_blocks)
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self.get_logger().info(
            f"{self.gearbox_name}: {self.block_samples} samples x {sample_rate_hz:g} Hz per block "
            f"on {self._topic_publishers[SENSOR_TOPIC].topic_name} (and the whole state on "
            f"{self._topic_publishers[BLOCK_TOPIC].topic_name} while subscribed), seed {self.seed}")

    # -- parameters -----------------------------------------------------------------------------
    def _declare(self, name: str, default: Any, description: str, *, read_only: bool = False,
                 value_range: tuple[float, float] | None = None) -> None:
        self.declare_parameter(name, default, descriptor(
            description, read_only=read_only, value_range=value_range,
            integer=isinstance(default, int)))

    def _declare_parameters(self) -> None:
        """The structural parameters, read-only after start."""
        fixed = " Read-only: fixed for the run."
        self._declare("gear_config", "", "Gear-pair YAML file; empty = the paper's Table 2 "
                      "(share/gear_vibration_sim/config/paper_table2.yaml)." + fixed, read_only=True)
        self._declare("gearbox_name", default_gearbox_name(self.get_namespace()),
                      "header.frame_id of every message and diagnostics hardware_id; default: "
                      "the namespace, or 'gearbox'." + fixed, read_only=True)
        # Up to half the engine's default internal rate: at the internal rate itself the engine
        # has no decimation filter to design and fails.
        self._declare("sample_rate_hz", DEFAULT_SAMPLE_RATE_HZ, "Output sample rate, Hz." + fixed,
                      read_only=True, value_range=(MIN_SAMPLE_RATE_HZ, MAX_SAMPLE_RATE_HZ))
        self._declare("block_duration_s", DEFAULT_BLOCK_DURATION_S,
                      "Duration of one vibration/block message, s (rounded to whole samples)." + fixed,
                      read_only=True, value_range=BLOCK_DURATION_RANGE_S)
        self._declare("seed", -1, "Seed of the measurement noise and of the operating profile; -1 = a "
                      "random seed (logged)." + fixed, read_only=True, value_range=(-1, MAX_SEED))
        # The operating profile (OperatingProfile's fields): speed wander and jitter, torque band.
        defaults = OperatingProfile()
        for name, description, high in (
                ("speed_wander_fraction", "Half width of the slow speed wander, fraction of speed_rpm "
                                          "(0 = none).", 0.1),
                ("speed_wander_time_s", "Correlation time of the speed wander, s.", 1000.0),
                ("speed_jitter_fraction", "Half width of the fast speed jitter, fraction of speed_rpm "
                                          "(0 = none).", 0.05),
                ("speed_jitter_time_s", "Correlation time of the speed jitter, s.", 1000.0),
                ("torque_band_fraction", "Half width of the torque variation, fraction of torque_Nm "
                                         "(0 = none).", 0.5),
                ("torque_time_s", "Correlation time of the torque variation, s.", 1000.0)):
            self._declare(name, getattr(defaults, name), description + fixed, read_only=True,
                          value_range=(0.0, high))

    def _declare_runtime_parameters(self, pinion_teeth: int) -> None:
        """The operating point, changeable at run time."""
        self._declare("speed_rpm", DEFAULT_SPEED_RPM,
                      f"Pinion speed, rpm, [{MIN_SPEED_RPM:g}, {MAX_SPEED_RPM:g}].",
                      value_range=(MIN_SPEED_RPM, MAX_SPEED_RPM))
        self._declare("torque_Nm", DEFAULT_TORQUE_NM, "Pinion torque, N m; changes are ramped.",
                      value_range=(0.0, MAX_TORQUE_NM))
        self._declare("noise_std", DEFAULT_NOISE_STD,
                      "Measurement noise, fraction of each channel's healthy RMS (0 = none).",
                      value_range=(0.0, 1.0))
        self._declare("crack_depth_mm", 0.0,
                      "Root crack depth, mm (0 = healthy); at most the depth whose tip reaches the "
                      "tooth centre line (2.38 mm at 50 deg for Table 2).",
                      value_range=(0.0, math.inf))
        self._declare("crack_angle_deg", DEFAULT_CRACK_ANGLE_DEG,
                      "Angle between crack and tooth centre line, deg, (0, 90].",
                      value_range=(0.0, 90.0))
        self._declare("cracked_tooth", 0, "Index of the cracked pinion tooth.",
                      value_range=(0, pinion_teeth - 1))
        schedule = (" Set the schedule parameters together (set_parameters_atomically); a new "
                    "schedule replaces the changes still to come.")
        for name, description in (
                ("crack_schedule_times_s", "Simulated times (s since the start) at which the crack "
                                           "changes; unset = no schedule."),
                ("crack_schedule_depths_mm", "Crack depth from each schedule time on, mm."),
                ("crack_schedule_angles_deg", "Crack angle from each schedule time on, deg; unset = "
                                              "crack_angle_deg.")):
            # Typed declaration: an empty list cannot carry a type in ROS 2, so 'no schedule' is
            # an unset parameter.
            self.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                   ParameterDescriptor(description=description + schedule))

    def _value(self, name: str) -> Any:
        """A parameter's value; None for an unset schedule array."""
        return self.get_parameter_or(name, Parameter(name, Parameter.Type.NOT_SET)).value

    def _runtime_settings(self, changes: Mapping[str, Any]) -> RuntimeSettings:
        """The settings of the current parameters with ``changes`` applied, validated."""
        values = {name: changes.get(name, self._value(name)) for name in _RUNTIME_PARAMETERS}
        tooth = values["cracked_tooth"]
        return RuntimeSettings(
            speed_rpm=check_speed_rpm(values["speed_rpm"]),
            torque_Nm=check_torque_nm(values["torque_Nm"]),
            noise_std=check_noise_std(values["noise_std"]),
            crack=validated_crack(values["crack_depth_mm"], values["crack_angle_deg"], tooth,
                                  self._profile),
            schedule=crack_schedule(
                values["crack_schedule_times_s"] or (), values["crack_schedule_depths_mm"] or (),
                values["crack_schedule_angles_deg"] or (), default_angle_deg=values["crack_angle_deg"],
                tooth=tooth, sample_rate_hz=self._engine.sample_rate, profile=self._profile))

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a change as a whole, then apply it to the engine before the next block.

        rclpy calls this once per ``set_parameters_atomically`` request, but once per parameter
        of a plain ``set_parameters`` request: only the atomic request is all or nothing."""
        try:
            settings = self._runtime_settings({p.name: p.value for p in parameters})
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        self._apply(settings)
        return SetParametersResult(successful=True)

    def _apply(self, settings: RuntimeSettings) -> None:
        engine, old = self._engine, self._settings
        if settings.speed_rpm != old.speed_rpm:
            engine.set_speed(settings.speed_rpm)
        if settings.torque_Nm != old.torque_Nm:
            engine.set_torque(settings.torque_Nm)
        if settings.noise_std != old.noise_std:
            engine.set_noise(settings.noise_std)
        if settings.crack != self._crack:
            engine.set_crack(settings.crack)
            self._crack = settings.crack
        if settings.schedule != old.schedule:
            self._pending_changes = [change for change in settings.schedule
                                     if change.sample_index >= engine.samples_emitted]
        self._settings = settings

    # -- publishing -----------------------------------------------------------------------------
    def _start(self, now_ns: int) -> None:
        self._start_ns = now_ns
        self._builder = MessageBuilder.for_engine(self._engine, self.gearbox_name, now_ns)

    def _next_block(self, channels: tuple[str, ...] | None) -> SimulationBlock:
        """Simulate one block of ``channels`` (``None``: all; see ``StreamingEngine.advance``),
        changing the crack mid-block where the schedule says."""
        engine = self._engine
        end = engine.samples_emitted + self.block_samples
        parts, applied = [], None
        self._observe_truth(engine.samples_emitted)
        while self._pending_changes and self._pending_changes[0].sample_index < end:
            applied = self._pending_changes.pop(0)
            if applied.sample_index > engine.samples_emitted:
                parts.append(engine.advance(applied.sample_index - engine.samples_emitted,
                                            channels=channels))
            engine.set_crack(applied.crack)
            self._crack = applied.crack
            self._observe_truth(applied.sample_index)
        parts.append(engine.advance(end - engine.samples_emitted, channels=channels))
        if applied is not None:
            self._show_crack_in_parameters(applied)
        return SimulationBlock.concatenate(parts)

    def _observe_truth(self, sample_index: int) -> None:
        """Queue a ``sim/truth`` message if the engine's state changed before ``sample_index``."""
        truth = self._truth.observe(self._engine, sample_index, self._builder.sample_stamp_ns(sample_index))
        if truth is not None:
            self._due_truth.append(truth)

    def _show_crack_in_parameters(self, change: CrackChange) -> None:
        """Make crack_depth_mm / crack_angle_deg show the crack the schedule put in force (the
        values as given, so the callback finds the crack unchanged)."""
        result = self.set_parameters_atomically([
            Parameter("crack_depth_mm", Parameter.Type.DOUBLE, change.depth_mm),
            Parameter("crack_angle_deg", Parameter.Type.DOUBLE, change.angle_deg)])
        if not result.successful:
            self.get_logger().warning(f"crack parameters not updated: {result.reason}")

    def _publish_due_blocks(self) -> None:
        clock = self.get_clock()
        tick_ns = clock.now().nanoseconds
        if self._start_ns is None:
            if tick_ns > 0:         # simulated time: the clock has started
                self._start(tick_ns)
                # Tick k must come k periods after the start, not on the grid of the timer's
                # creation at time 0, or every block would wait for a later tick.
                self._block_timer.reset()
            return
        due = blocks_due(tick_ns - self._start_ns, self._rate, self.block_samples) - self.blocks_published
        # The whole state and the level topics are built and published only while subscribed
        # (a volatile message no subscription has matched reaches nobody), and the engine
        # measures only the sensors' channels unless one of them is; the sensor stream, what
        # the monitors read, always.
        unheard = {topic for topic in (BLOCK_TOPIC, *LEVEL_TOPICS)
                   if self._topic_publishers[topic].get_subscription_count() == 0}
        state, levels = BLOCK_TOPIC not in unheard, not unheard.issuperset(LEVEL_TOPICS)
        channels = None if state or levels else SENSOR_CHANNELS
        for _ in range(min(due, self._max_blocks_per_tick)):
            block = self._next_block(channels)
            # The state first: a subscriber knows what a block shows when the block arrives.
            for truth in self._due_truth:
                self._topic_publishers[TRUTH_TOPIC].publish(encode_diagnostic_array(truth))
            self._due_truth.clear()
            for topic, msg, _ in self._builder.build(block, state=state, levels=levels):
                if topic not in unheard:
                    self._topic_publishers[topic].publish(msg)
                    self.tach_published += topic == TACH_TOPIC
            self.blocks_published += 1
            self.samples_published += len(block)
        end_ns = clock.now().nanoseconds
        if end_ns - tick_ns > self._block_period_ns:
            self.overruns += 1
        if due > 0:
            self._worst_lag_s = max(self._worst_lag_s, self._lag_s(end_ns, self.blocks_published))

    def _lag_s(self, now_ns: int, blocks: int) -> float:
        """How long after block ``blocks - 1`` was complete on the clock ``now_ns`` is."""
        return (now_ns - self._builder.sample_stamp_ns(blocks * self.block_samples)) / NS_PER_S

    def _publish_diagnostics(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        wall, cpu = time.monotonic(), time.process_time()
        cpu_percent = 100.0 * (cpu - self._cpu_mark[1]) / max(wall - self._cpu_mark[0], 1e-9)
        self._cpu_mark = (wall, cpu)
        # The worst publication delay since the last report, or the delay of a block that is due
        # and not yet published (a stalled node).
        lag_s = 0.0 if self._start_ns is None else max(
            self._worst_lag_s, self._lag_s(now_ns, self.blocks_published + 1), 0.0)
        recent_overruns = self.overruns - self._overruns_reported
        self._worst_lag_s, self._overruns_reported = 0.0, self.overruns
        if self._start_ns is None:
            level, message = DiagnosticStatus.OK, "waiting for the clock (use_sim_time)"
        elif lag_s > self.block_duration_s:
            level, message = DiagnosticStatus.WARN, f"behind real time by {lag_s:.3g} s"
        elif recent_overruns:
            level, message = DiagnosticStatus.WARN, f"{recent_overruns} overrun(s) in the last second"
        else:
            level, message = DiagnosticStatus.OK, "running in real time"
        values = {"lag_s": lag_s, "overruns": self.overruns, "blocks_published": self.blocks_published,
                  "samples_published": self.samples_published, "tach_published": self.tach_published,
                  **operating_point(self._engine),
                  "cpu_percent": cpu_percent, "seed": self.seed}
        self._topic_publishers[DIAGNOSTICS_TOPIC].publish(encode_diagnostic_array(
            diagnostics_message(now_ns, self.gearbox_name, level, message, values)))
        if self._truth.latest is not None:
            self._topic_publishers[TRUTH_TOPIC].publish(encode_diagnostic_array(self._truth.latest))
