"""The demo's story: one line per event, every line stamped with the stream's own time, and the
summary counted from the recording (see :mod:`gear_monitor.cli.demo`)."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:
    from .demo import CrackSchedule

#: How the monitor's alarm states are told.
STATE_LABELS = {"learning": "learning", "ok": "OK", "warn": "WARN", "error": "ERROR",
                "baseline_not_applicable": "not judged"}
ALARM_STATES = ("warn", "error")


@dataclass
class GearboxStory:
    """What the launcher knows of one gearbox (see :class:`Story`)."""

    name: str
    schedule: CrackSchedule
    #: ROS time (s) of the simulator's sample 0: a stamp minus the block's ``time_s``.
    origin_s: float | None = None
    #: Stream time of the last sample received, s.
    last_time_s: float = 0.0
    #: Samples published: the last ``sample_index`` received + 1.
    samples: int = 0
    blocks: int = 0
    crack_steps_told: int = 0
    state: str = ""
    severity: int = 0
    alarms: int = 0
    highest: str = "ok"
    learning_quarter: int = -1


class Story:
    """The demo's terminal output: one line per event, in stream time (seconds since each
    simulator's first sample), no event told twice.

    The ``on_*`` methods take what the launcher's subscriptions decoded; they are called from
    the launcher node's thread, :meth:`tell` may be called from any thread.

    Parameters
    ----------
    schedules : mapping of str to CrackSchedule
        Gearbox name (``gearbox1`` ...) -> its crack schedule.
    write : callable, optional
        Where a line goes (default: ``print`` with flush).
    """

    def __init__(self, schedules, write=None):
        self.gearboxes = {name: GearboxStory(name, schedule) for name, schedule in schedules.items()}
        self._write = write or (lambda line: print(line, flush=True))
        self._lock = threading.Lock()

    def tell(self, time_s: float | None, gearbox: str, text: str) -> None:
        """One line: ``[  12.34 s] gearbox1: text`` (no time stamp when the time is unknown)."""
        stamp = "[   ...   ]" if time_s is None else f"[{time_s:7.2f} s]"
        with self._lock:
            self._write(f"{stamp} {gearbox}: {text}")

    def stream_time(self, gearbox: str, ros_time_s: float) -> float | None:
        origin = self.gearboxes[gearbox].origin_s
        return None if origin is None else ros_time_s - origin

    def on_block(self, gearbox: str, stamp_ns: int, first_time_s: float, last_time_s: float,
                 last_sample_index: int) -> None:
        """A block received: count it, tell the crack steps the stream has now reached."""
        story = self.gearboxes[gearbox]
        if story.origin_s is None:
            story.origin_s = stamp_ns / 1e9 - first_time_s
        story.blocks += 1
        story.samples = max(story.samples, last_sample_index + 1)
        story.last_time_s = max(story.last_time_s, last_time_s)
        schedule = story.schedule
        while (story.crack_steps_told < len(schedule.times_s)
               and schedule.times_s[story.crack_steps_told] <= last_time_s):
            i = story.crack_steps_told
            verb = "appears" if i == 0 else "grows"
            self.tell(schedule.times_s[i], gearbox, f"crack {verb}: {schedule.depths_mm[i]:g} mm "
                                                   f"at {schedule.angles_deg[i]:g} deg")
            story.crack_steps_told += 1

    def on_learning(self, gearbox: str, ros_time_s: float, collected: int, needed: int) -> None:
        """The monitor's learning progress: one line per quarter."""
        story = self.gearboxes[gearbox]
        quarter = min(4 * collected // max(needed, 1), 3)
        if quarter > story.learning_quarter:
            story.learning_quarter = quarter
            self.tell(self.stream_time(gearbox, ros_time_s), gearbox,
                      f"learning the baseline: {collected}/{needed} revolutions")

    def on_alarm(self, gearbox: str, values: dict[str, str], message: str,
                 ros_time_s: float) -> None:
        """A state published on ``<ns>/monitor/alarm`` (latched: the same state may come again)."""
        story = self.gearboxes[gearbox]
        state, previous = values.get("state", ""), values.get("previous_state", "")
        if state == story.state:
            return
        story.state = state
        try:
            ros_time_s = float(values["transition_time_s"])
        except (KeyError, ValueError):
            pass
        when = self.stream_time(gearbox, ros_time_s)
        reason = message.split(": ", 1)[1] if message.startswith(f"{state}: ") else message
        label, was = STATE_LABELS.get(state, state), STATE_LABELS.get(previous, previous)
        if state == "learning":
            return                      # the monitor started; the progress lines tell the rest
        if previous == "learning":
            self.tell(when, gearbox, f"baseline learned, monitoring: {label}")
            return
        if state in ALARM_STATES:
            severity = int(values.get("severity", "1") or 1)
            story.severity = max(story.severity, severity)
            story.alarms += 1
            if state == "error" or story.highest == "ok":
                story.highest = state
            fired = values.get("fired", "").replace(",", ", ") or "none"
            self.tell(when, gearbox, f"{label} (was {was}), severity {severity}, fired: {fired} "
                                     f"({reason})")
        else:
            self.tell(when, gearbox, f"{label} (was {was}): {reason}")

    def on_window(self, gearbox: str, ros_time_s: float, severity: int, score: float) -> None:
        """A window's verdict: tell each higher severity grade reached during an alarm."""
        story = self.gearboxes[gearbox]
        if story.state in ALARM_STATES and severity > story.severity:
            story.severity = severity
            self.tell(self.stream_time(gearbox, ros_time_s), gearbox,
                      f"severity {severity} reached (score {score:.3g})")


def _key_values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def watch(story: Story, stop: threading.Event) -> None:
    """Launcher node: feed :class:`Story` from the nodes' topics until ``stop`` is set."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2

    from gear_monitor.messages.status import status_name
    from gear_vibration_sim.messages.block_msg import msg_to_block

    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node("gear_demo_launcher", context=context)
    # Latched (the current state at once); a depth of 10 keeps two transitions a window apart
    # while the callbacks are busy with blocks.
    latched = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    monitors = {status_name(name): name for name in story.gearboxes}

    def seconds(stamp) -> float:
        return stamp.sec + stamp.nanosec * 1e-9

    def on_block(message: PointCloud2, gearbox: str) -> None:
        block = msg_to_block(message)
        times = block.column("time_s")
        story.on_block(gearbox, block.stamp_ns, float(times[0]), float(times[-1]),
                       int(block.column("sample_index")[-1]))

    def on_alarm(message: DiagnosticArray, gearbox: str) -> None:
        for status in message.status:
            story.on_alarm(gearbox, _key_values(status), status.message, seconds(message.header.stamp))

    def on_window(message: DiagnosticArray, gearbox: str) -> None:
        for status in message.status:
            values = _key_values(status)
            try:
                severity, score = int(values["severity"]), float(values["score"])
            except (KeyError, ValueError):
                continue
            story.on_window(gearbox, seconds(message.header.stamp), severity, score)

    def on_diagnostics(message: DiagnosticArray) -> None:
        for status in message.status:
            gearbox = monitors.get(status.name)
            if gearbox is None or not status.message.startswith("learning the baseline"):
                continue
            values = _key_values(status)
            try:
                collected, progress = int(values["baseline_revolutions"]), float(values["learning_progress"])
            except (KeyError, ValueError):
                continue
            if progress > 0.0:
                story.on_learning(gearbox, seconds(message.header.stamp), collected,
                                  round(collected / progress))

    blocks_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    for gearbox in story.gearboxes:
        def bind(callback, name=gearbox):
            return lambda message: callback(message, name)
        node.create_subscription(DiagnosticArray, f"/{gearbox}/monitor/alarm", bind(on_alarm), latched)
        node.create_subscription(DiagnosticArray, f"/{gearbox}/monitor/indicators", bind(on_window),
                                 reliable)
        node.create_subscription(PointCloud2, f"/{gearbox}/vibration/block", bind(on_block), blocks_qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, reliable)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def recorded_counts(path: Path, gearboxes: Sequence[str]) -> dict[str, tuple[int, int, int, int]]:
    """(blocks, samples, first sample_index, last sample_index + 1) of each gearbox's block
    topic in a recording, counted from the blocks."""
    from gear_vibration_sim.bag.reader import BagReader
    from gear_vibration_sim.messages.block_cdr import decode_block
    topics = {f"/{name}/vibration/block": name for name in gearboxes}
    counts = dict.fromkeys(gearboxes, (0, 0, 0, 0))
    with BagReader(path) as reader:
        for message in reader.messages(topics, deserialize=False):
            block = decode_block(message.message)
            blocks, samples, first, end = counts[topics[message.topic]]
            index = block.column("sample_index")
            if not blocks:
                first = int(index[0])
            counts[topics[message.topic]] = (blocks + 1, samples + block.n_samples, first,
                                             max(end, int(index[-1]) + 1))
    return counts


def print_summary(story: Story, output: Path, log: Path | None, wall_s: float, interrupted: bool) -> None:
    print(f"\nsummary after {wall_s:.1f} s{' (interrupted)' if interrupted else ''}:", flush=True)
    recorded = {}
    if output.exists():
        try:
            recorded = recorded_counts(output, list(story.gearboxes))
        except Exception as error:  # a damaged file must not hide the rest of the summary
            print(f"  the recording could not be read back: {error}")
    for name, gearbox in story.gearboxes.items():
        blocks, samples, first, end = recorded.get(name, (0, 0, 0, 0))
        # The recorder takes what reached it up to its stop, the launcher's own subscription
        # may have stopped a block earlier: published is at least what was recorded.
        published = max(gearbox.samples, end)
        lost = max(published - samples, 0)
        share = f"{100 * lost / published:.1f} %" if published else "-"
        alarms = (f"{gearbox.alarms} alarm transition(s), highest {STATE_LABELS[gearbox.highest]}, "
                  f"severity {gearbox.severity}" if gearbox.alarms else "no alarm")
        print(f"  {name}: {published} samples published ({gearbox.last_time_s:.1f} s of stream), "
              f"{samples} recorded in {blocks} blocks, lost {lost} ({share}); {alarms}")
        if first:
            print(f"    {name}: the first {first} samples were published before the recorder had "
                  "discovered the simulator")
        if lost > first:
            print(f"    {name}: the recorder missed {lost - first} samples during the run (a busy "
                  "machine: fewer gearboxes help); see the log")
    if output.exists():
        print(f"  file written: {output} ({output.stat().st_size / 1e6:.1f} MB); "
              f"gear-monitor info {output}")
    print(f"  log of the nodes: {log or 'on the terminal (--verbose)'}")
