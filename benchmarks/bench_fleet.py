"""Fleet scale: N gearboxes on this machine, the cost of each role, what is lost, whether alarms are right.

For each N of ``--gearboxes`` (default 1 2 4 8 16), for ``--seconds`` of real time on the ROS
clock:

* **simulators**: one process, ``gear-sim run --gearboxes N`` (one node per gearbox in one
  executor, ``/gearbox1`` .. ``/gearboxN``, seeds 1 .. N); the odd gearboxes get a 2 mm crack at
  ``--crack-onset-s`` of stream time (a ``--params-file`` section per node), the even ones stay
  healthy;
* **monitors**: one ``gear-monitor monitor`` process per gearbox, or with
  ``--monitor-processes P`` the gearboxes split into P processes of
  ``gear-monitor monitor --gearboxes n --first-gearbox k`` (P = 1: one for all), each monitor
  learning its baseline live (``--baseline-revolutions``, finished before the onset);
* **recorder**: one ``gear-monitor record`` of the whole fleet: every gearbox's
  ``vibration/sensors`` (what an installation records; ``--record blocks``: its
  ``vibration/block``, the model's whole state, instead), ``tach``, ``monitor/indicators``,
  ``monitor/alarm`` and ``/diagnostics`` (not the per-revolution level topics, which a dashboard
  plots);
* **dashboard**: one ``gear-monitor dashboard`` of the fleet, no page open (it learns each
  gearbox's baseline average from its first blocks, then follows statuses and alarms).

Started recorder, monitors, dashboard, simulators (so nothing published is missed once discovered); the
window starts when every simulator's status reports blocks. Per N it prints the CPU of each role
over the window (user + system time from ``/proc/<pid>/stat``, % of one core), the total per
gearbox as a multiple of the engine alone measured just before in this process (the same run's
baseline: the sensors' channels, 5 s of stream, thread CPU) and what the machine's other
processes used meanwhile (``/proc/stat``, this benchmark's own process excluded: the machine's
time, sampled at each clock tick, less the processes' own, which the scheduler counts exactly,
so only a value well above zero means other load; a few per cent either way is the two counts
disagreeing); their resident memory at the end (``VmRSS``); the worst real-time lag a simulator
reported; per gearbox the blocks published over the whole run (the simulator's last count, or
the last recorded block's number or the monitor's count if higher), received (the monitor's
``blocks_received``) and recorded (in the file), lost = published - received or - recorded,
and the stream gaps the monitors saw (a block lost mid-stream is one; those published before
a monitor had matched its simulator are not); the other topics' messages: tach pulses published
(the simulators' ``tach_published``, or what was recorded if more) and recorded, monitor windows
published (``monitor/indicators``, the monitors' ``windows``) and recorded, and the alarm and
``/diagnostics`` messages recorded; and
whether every cracked gearbox alarmed (WARN or ERROR after the onset) and no healthy one did.
``--plot FILE.png`` draws CPU against N (needs matplotlib). ``--block-duration-s S`` sets every
simulator's block duration (fewer, longer messages for the same samples) and ``--block-depth D``
its block history.

    python benchmarks/bench_fleet.py --gearboxes 1 2 4 8 16 --seconds 30 --plot fleet.png
    python benchmarks/bench_fleet.py --monitor-processes 1
    python benchmarks/bench_fleet.py --gearboxes 16 --seconds 1800 --rss-every-s 60 \
        --monitor-processes 1 --part-gb 4      # 30 minutes, memory every minute, 4 GB parts

``ROS_DOMAIN_ID`` is taken from ``--domain-id`` (default: the environment's, else 47); discovery
stays on this machine. ``--transport UDPv4`` sets Fast DDS's ``FASTDDS_BUILTIN_TRANSPORTS`` for
every process: no shared memory, so simulators, monitors and recorder (each its own process and
DDS participant) exchange everything over UDP, as they would on separate hosts.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from bench_dashboard import cpu_seconds

from gear_monitor.cli.demo import DOMAIN_ID_RANGE
from gear_monitor.cli.processes import ProcessGroup, ProcessSpec
from gear_monitor.messages.topics import ALARM_TOPIC, INDICATORS_TOPIC
from gear_vibration_sim.messages.topics import (
    BLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    SENSOR_TOPIC,
    TACH_TOPIC,
    fleet_namespace,
)
from gear_vibration_sim.numerics.limits import BLOCK_DURATION_RANGE_S

_CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
CRACK_DEPTH_MM = 2.0
#: ``--record`` choices: the stream of each gearbox the recorder records.
RECORDED_STREAMS = {"sensors": SENSOR_TOPIC, "blocks": BLOCK_TOPIC}
CRACK_ANGLE_DEG = 50.0
#: Longest wait for every simulator's first status (numba cache load, discovery), s.
STARTUP_TIMEOUT_S = 180.0


def machine_busy_seconds() -> float:
    """CPU seconds all processes of the machine have used (``/proc/stat``: all but idle, iowait)."""
    values = [int(v) for v in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
    return (sum(values[:8]) - values[3] - values[4]) / _CLOCK_TICKS


#: Stream simulated for the same-run baseline, blocks of the default length.
ENGINE_BASELINE_BLOCKS = 100


def engine_percent_per_gearbox() -> float:
    """The engine alone, as a fleet's simulator runs it (the sensors' channels, 50 ms blocks):
    % of one core per gearbox in real time, on this process's thread clock, measured now. The
    same run's baseline for the fleet's figures, as the machine's speed varies between hours."""
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.numerics.channels import SENSOR_CHANNELS
    from gear_vibration_sim.numerics.engine import StreamingEngine
    from gear_vibration_sim.numerics.limits import samples_per_block

    engine = StreamingEngine(load_gear_pair(), seed=1)
    block = samples_per_block(engine.sample_rate)
    engine.advance(block, channels=SENSOR_CHANNELS)          # compiled code loaded
    start = time.thread_time()
    for _ in range(ENGINE_BASELINE_BLOCKS):
        engine.advance(block, channels=SENSOR_CHANNELS)
    stream_s = ENGINE_BASELINE_BLOCKS * block / engine.sample_rate
    return 100.0 * (time.thread_time() - start) / stream_s


def rss_mb(pid: int) -> float:
    """Resident memory of a process, MB (``VmRSS`` of ``/proc/<pid>/status``)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def cracked(gearbox: int) -> bool:
    """The odd gearboxes get the crack."""
    return gearbox % 2 == 1


def params_file(path: Path, gearboxes: int, onset_s: float, block_depth: int | None,
                block_duration_s: float | None = None) -> Path:
    """A ``--params-file`` with the crack schedule of each cracked gearbox's node, and, if given,
    the depth of every block publisher's history (its documented QoS override) and the duration
    of every block."""
    lines = []
    for k in range(1, gearboxes + 1):
        settings = []
        if cracked(k):
            settings += [f"    crack_schedule_times_s: [{onset_s!r}]",
                         f"    crack_schedule_depths_mm: [{CRACK_DEPTH_MM!r}]",
                         f"    crack_schedule_angles_deg: [{CRACK_ANGLE_DEG!r}]"]
        if block_depth is not None:
            settings.append(f"    qos_overrides.{fleet_namespace(k)}/{BLOCK_TOPIC}.publisher.depth: "
                            f"{block_depth}")
        if block_duration_s is not None:
            settings.append(f"    block_duration_s: {block_duration_s!r}")
        if settings:
            lines += [f"{fleet_namespace(k)}/sim:", "  ros__parameters:", *settings]
    path.write_text("\n".join(lines) + "\n" if lines else "{}\n")
    return path


def fleet_processes(gearboxes: int, directory: Path, onset_s: float, baseline_revolutions: int,
                    monitor_processes: int | None, part_bytes: int | None = None,
                    block_depth: int | None = None, block_duration_s: float | None = None,
                    stream: str = SENSOR_TOPIC) -> list[ProcessSpec]:
    python = sys.executable
    namespaces = [fleet_namespace(k) for k in range(1, gearboxes + 1)]
    topics = [DIAGNOSTICS_TOPIC] + [f"{ns}/{topic}" for ns in namespaces for topic in (
        stream, TACH_TOPIC, INDICATORS_TOPIC, ALARM_TOPIC)]
    split = () if part_bytes is None else ("--max-bytes", str(part_bytes))
    specs = [ProcessSpec("recorder", (python, "-m", "gear_monitor.cli.record", "--output",
                                      str(directory / "fleet.mcap"), *split, "--topics", *topics))]
    baseline = ("-p", f"baseline_revolutions:={baseline_revolutions}")
    if monitor_processes is not None:
        # Contiguous groups as even as possible: gearboxes first .. first + size - 1 each.
        first = 1
        for k in range(monitor_processes):
            size = gearboxes // monitor_processes + (k < gearboxes % monitor_processes)
            specs.append(ProcessSpec(f"monitor{k + 1}", (
                python, "-m", "gear_monitor.cli.main", "monitor", "--gearboxes", str(size),
                "--first-gearbox", str(first), "--ros-args", *baseline)))
            first += size
    else:
        for k, ns in enumerate(namespaces, start=1):
            specs.append(ProcessSpec(f"monitor{k}", (
                python, "-m", "gear_monitor.cli.main", "monitor", "--ros-args", "-r", f"__ns:={ns}",
                "-p", f"gearbox_name:=gearbox{k}", *baseline)))
    # No page open: what a fleet costs while nobody watches (bench_dashboard.py measures a page).
    specs.append(ProcessSpec("dashboard", (python, "-m", "gear_monitor.cli.main", "dashboard",
                                           "--port", "0")))
    specs.append(ProcessSpec("simulators", (
        python, "-m", "gear_vibration_sim.cli.main", "run", "--gearboxes", str(gearboxes),
        "--ros-args", "-p", "seed:=0", "--params-file",
        str(params_file(directory / "fleet.yaml", gearboxes, onset_s, block_depth,
                        block_duration_s)))))
    return specs


class StatusWatch:
    """Latest simulator status values per gearbox, from ``/diagnostics`` (this process's own
    subscriber on its own context: 1 Hz per node, not counted in any role)."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile

        self.latest: dict[str, dict[str, str]] = {}
        self.worst_lag_s: dict[str, float] = {}
        self._window = False
        self._context = rclpy.Context()
        self._context.init()
        self._node = rclpy.create_node("bench_fleet_watch", context=self._context)
        self._node.create_subscription(DiagnosticArray, "/diagnostics", self._on_status,
                                       QoSProfile(depth=100))
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            while self._context.ok():
                self._executor.spin_once(timeout_sec=0.2)
        except Exception:     # the context shut down under the executor
            pass

    def _on_status(self, msg) -> None:
        for status in msg.status:
            if not status.name.startswith("gear_vibration_sim"):
                continue
            values = {pair.key: pair.value for pair in status.values}
            self.latest[status.hardware_id] = values
            if self._window and "lag_s" in values:
                self.worst_lag_s[status.hardware_id] = max(
                    self.worst_lag_s.get(status.hardware_id, 0.0), float(values["lag_s"]))

    def publishing(self, names: list[str]) -> bool:
        return all(int(self.latest.get(name, {}).get("blocks_published", 0)) > 0 for name in names)

    def start_window(self) -> None:
        self._window = True

    def close(self) -> None:
        self._executor.shutdown()
        self._node.destroy_node()
        self._context.try_shutdown()
        self._thread.join(5.0)


@dataclass
class Gearbox:
    published: int = 0
    recorded: int = 0
    first_recorded: int = 0      # blocks published before the recorder had discovered the simulator
    received: int = 0
    stream_events: int = 0
    alarm_states: list[tuple[float, str]] = field(default_factory=list)
    tach_published: int = 0      # the simulator's last count
    windows_published: int = 0   # monitor/indicators: the monitor's last count
    recorded_per_topic: dict[str, int] = field(default_factory=dict)   # relative topic -> messages
    tach_times_s: list[float] = field(default_factory=list)   # recorded pulses' time_ref
    tach_lost_mid_stream: int = 0                              # pulses missing between recorded ones


class RecordingTally:
    """Per gearbox, from the recording (one file, or split parts tallied as each is closed):
    blocks recorded (and the last block's number), the monitors' last counts, the alarm states
    with their stream times."""

    def __init__(self, gearboxes: int, stream: str = SENSOR_TOPIC):
        names = {f"gearbox{k}": k for k in range(1, gearboxes + 1)}
        self.gearboxes = {name: Gearbox() for name in names}
        self._blocks = {f"{fleet_namespace(k)}/{stream}": name for name, k in names.items()}
        self._alarms = {f"{fleet_namespace(k)}/monitor/alarm": name for name, k in names.items()}
        self._tach = {f"{fleet_namespace(k)}/{TACH_TOPIC}": name for name, k in names.items()}
        self._start_s: dict[str, float] = {}      # ROS time of each simulator's sample 0
        self.diagnostics = 0                      # /diagnostics messages recorded
        # Every recorded topic of a gearbox, for the messages recorded per topic.
        self._topics = {f"{fleet_namespace(k)}/{topic}": (name, topic) for name, k in names.items()
                        for topic in (stream, TACH_TOPIC, INDICATORS_TOPIC, ALARM_TOPIC)}

    def add(self, path: Path) -> None:
        """Tally one file (the parts in order)."""
        from gear_vibration_sim.bag.reader import BagReader
        from gear_vibration_sim.messages.block_cdr import decode_block

        result = self.gearboxes
        with BagReader(path) as reader:
            self._count_topics(reader)
            for message in reader.messages(list(self._blocks), deserialize=False):
                block = decode_block(message.message)
                name = self._blocks[message.topic]
                gearbox = result[name]
                if not gearbox.recorded:
                    self._stream_start(name, block)
                gearbox.recorded += 1
                number = round((block.column("sample_index")[-1] + 1) / block.n_samples)
                gearbox.published = max(gearbox.published, number)
            for message in reader.messages(["/diagnostics", *self._alarms]):
                if message.topic in self._alarms:
                    self._alarm_message(message)
                    continue
                for status in message.message.status:
                    values = {pair.key: pair.value for pair in status.values}
                    name = status.hardware_id
                    if name not in result:
                        continue
                    if status.name.startswith("gear_vibration_sim"):
                        result[name].published = max(result[name].published,
                                                      int(values.get("blocks_published", 0)))
                        result[name].tach_published = max(result[name].tach_published,
                                                          int(values.get("tach_published", 0)))
                    elif "blocks_received" in values:
                        result[name].received = max(result[name].received,
                                                    int(values["blocks_received"]))
                        result[name].windows_published = max(result[name].windows_published,
                                                             int(values.get("windows", 0)))
                        result[name].stream_events = max(result[name].stream_events,
                                                         int(values.get("stream_events", 0)))

    def add_closed_part(self, path: Path) -> None:
        """Tally a part that is not the last, cheaply, while the fleet runs: block counts from
        its summary, the first block of a gearbox's stream, its alarm messages (found through
        the chunk indexes). The statuses' counts only grow: the last part gives them."""
        from gear_vibration_sim.bag.reader import BagReader
        from gear_vibration_sim.messages.block_cdr import decode_block

        with BagReader(path) as reader:
            self._count_topics(reader)
            for topic, name in self._blocks.items():
                gearbox = self.gearboxes[name]
                count = reader.topics[topic].message_count if topic in reader.topics else 0
                if count and not gearbox.recorded:
                    first = next(iter(reader.messages([topic], deserialize=False)))
                    self._stream_start(name, decode_block(first.message))
                gearbox.recorded += count
            for message in reader.messages([t for t in self._alarms if t in reader.topics]):
                self._alarm_message(message)

    def _pulse_times(self, reader) -> None:
        """Keep each gearbox's recorded tach instants (their gaps show pulses lost mid-stream)."""
        for message in reader.messages([t for t in self._tach if t in reader.topics]):
            stamp = message.message.time_ref
            self.gearboxes[self._tach[message.topic]].tach_times_s.append(
                stamp.sec + stamp.nanosec * 1e-9)

    def _count_topics(self, reader) -> None:
        """Add a file's messages per gearbox topic, and of ``/diagnostics`` (from its summary),
        and the instants of its tach pulses."""
        self._pulse_times(reader)
        if DIAGNOSTICS_TOPIC in reader.topics:
            self.diagnostics += reader.topics[DIAGNOSTICS_TOPIC].message_count
        for topic, (name, relative) in self._topics.items():
            if topic in reader.topics:
                counts = self.gearboxes[name].recorded_per_topic
                counts[relative] = counts.get(relative, 0) + reader.topics[topic].message_count

    def _stream_start(self, name: str, block) -> None:
        """From a gearbox's first recorded block: the blocks published before it, and the ROS
        time of its simulator's sample 0."""
        self.gearboxes[name].first_recorded = round(block.column("sample_index")[0] / block.n_samples)
        self._start_s[name] = block.stamp_ns / 1e9 - float(block.column("time_s")[0])

    def _alarm_message(self, message) -> None:
        for status in message.message.status:
            name = status.hardware_id
            if name in self.gearboxes:
                values = {pair.key: pair.value for pair in status.values}
                # Stream time: s since the simulator's sample 0 (its crack schedule's clock).
                self.gearboxes[name].alarm_states.append(
                    (float(values.get("transition_time_s", "nan")) - self._start_s.get(name, 0.0),
                     values.get("state", "")))

    def result(self) -> dict[str, Gearbox]:
        for gearbox in self.gearboxes.values():
            # A block after the simulator's last status that the recorder missed may still have
            # reached the monitor.
            gearbox.published = max(gearbox.published, gearbox.received)
            # A pulse lost mid-stream leaves a gap of a whole number of revolutions (the speed
            # wanders by a few per cent at most); those before the first one recorded went out
            # before the recorder had matched the topic.
            intervals = np.diff(np.sort(gearbox.tach_times_s))
            if len(intervals):
                revolutions = np.rint(intervals / np.median(intervals))
                gearbox.tach_lost_mid_stream = int(np.sum(revolutions[revolutions > 1] - 1))
            gearbox.tach_times_s = []
        return self.gearboxes


def recording_parts(directory: Path) -> list[Path]:
    """The split parts ``fleet_<n>.mcap`` of a recording, in order."""
    return sorted(directory.glob("fleet_*.mcap"), key=lambda path: int(path.stem.split("_")[1]))


def run_fleet(gearboxes: int, seconds: float, onset_s: float, baseline_revolutions: int,
              monitor_processes: int | None, env: dict[str, str], keep: Path | None,
              rss_every_s: float = 60.0, part_bytes: int | None = None,
              block_depth: int | None = None, block_duration_s: float | None = None,
              stream: str = SENSOR_TOPIC) -> dict:
    engine_percent = engine_percent_per_gearbox()
    with tempfile.TemporaryDirectory(prefix=f"bench_fleet_{gearboxes}_") as name:
        directory = Path(name)
        group = ProcessGroup(fleet_processes(gearboxes, directory, onset_s, baseline_revolutions,
                                             monitor_processes, part_bytes, block_depth,
                                             block_duration_s, stream))
        tally, size_mb = RecordingTally(gearboxes, stream), 0.0

        def tally_parts(closed_only: bool) -> None:
            # A split recording is tallied part by part and each part deleted once read, so a
            # run may record more than the disk holds.
            nonlocal size_mb
            parts = recording_parts(directory)
            for part in parts[:-1] if closed_only else parts:
                if part == parts[-1]:
                    tally.add(part)
                else:
                    tally.add_closed_part(part)
                size_mb += part.stat().st_size / 1e6
                part.unlink()

        watch = StatusWatch()
        names = [f"gearbox{k}" for k in range(1, gearboxes + 1)]
        with open(directory / "nodes.log", "wb") as log:
            group.start(env, log)
            try:
                deadline = time.monotonic() + STARTUP_TIMEOUT_S
                while not watch.publishing(names):
                    if group.failed() or time.monotonic() > deadline:
                        raise RuntimeError(f"fleet of {gearboxes} did not start: {group.failed()}; "
                                           f"log {directory / 'nodes.log'}")
                    time.sleep(0.2)
                pids = {spec.name: process.pid for spec, process in zip(group.specs, group.processes)}
                watch.start_window()
                start_wall = time.monotonic()
                start_cpu = {role: cpu_seconds(pid) for role, pid in pids.items()}
                start_machine, start_own = machine_busy_seconds(), time.process_time()
                # RSS of every process every rss_every_s: does memory stay flat on a long run?
                rss_series = [(0.0, {role: rss_mb(pid) for role, pid in pids.items()})]
                while (left := seconds - (time.monotonic() - start_wall)) > 0:
                    time.sleep(min(rss_every_s, left))
                    rss_series.append((time.monotonic() - start_wall,
                                       {role: rss_mb(pid) for role, pid in pids.items()}))
                    if part_bytes is not None:
                        tally_parts(closed_only=True)
                wall = time.monotonic() - start_wall
                machine = 100.0 * (machine_busy_seconds() - start_machine) / wall
                own = 100.0 * (time.process_time() - start_own) / wall
                cpu = {role: 100.0 * (cpu_seconds(pid) - start_cpu[role]) / wall
                       for role, pid in pids.items()}
                others = machine - own - sum(cpu.values())
                rss = {role: rss_mb(pid) for role, pid in pids.items()}
                load = os.getloadavg()[0]
            finally:
                # The simulators first, then a monitor heartbeat (1 s) later the rest, so that
                # the monitors' last status counts every block they received.
                simulators = group.processes[-1]
                if simulators.poll() is None:
                    simulators.send_signal(signal.SIGINT)
                    simulators.wait(30.0)
                time.sleep(2.0)
                codes = group.stop()
                watch.close()
        if part_bytes is None:
            tally.add(directory / "fleet.mcap")
            size_mb = (directory / "fleet.mcap").stat().st_size / 1e6
        else:
            tally_parts(closed_only=False)
        counts = tally.result()
        if keep is not None:
            keep.mkdir(parents=True, exist_ok=True)
            (directory / "nodes.log").replace(keep / f"fleet_{gearboxes}.log")
    monitors = [role for role in cpu if role.startswith("monitor")]
    alarms_right = []
    for k, name in enumerate(names, start=1):
        raised = [t for t, state in counts[name].alarm_states if state in ("warn", "error")]
        alarms_right.append(bool(raised) and min(raised) >= onset_s if cracked(k) else not raised)
    return {
        "gearboxes": gearboxes, "seconds": wall, "exit_codes": codes, "file_mb": size_mb,
        "engine_percent_per_gearbox": engine_percent, "diagnostics_recorded": tally.diagnostics,
        "load_average_1min": load, "cpu_percent_others": others, "cpu_percent_benchmark": own,
        "cpu_percent": {"simulators": cpu["simulators"],
                        "monitors": sum(cpu[m] for m in monitors), "recorder": cpu["recorder"],
                        "dashboard": cpu["dashboard"]},
        "monitor_processes": len(monitors),
        "cpu_percent_per_monitor": sum(cpu[m] for m in monitors) / gearboxes,
        "rss_mb": {"simulators": rss["simulators"], "monitors": sum(rss[m] for m in monitors),
                   "recorder": rss["recorder"], "dashboard": rss["dashboard"]},
        "worst_lag_s": max(watch.worst_lag_s.values(), default=float("nan")),
        "rss_series_mb": [{"t_s": t, **values} for t, values in rss_series],
        "gearbox": {name: {"published": c.published, "received": c.received, "recorded": c.recorded,
                           "before_discovery": c.first_recorded,
                           "tach_published": c.tach_published,
                           "tach_lost_mid_stream": c.tach_lost_mid_stream,
                           "windows_published": c.windows_published,
                           "recorded_per_topic": c.recorded_per_topic,
                           "stream_events": c.stream_events, "cracked": cracked(k),
                           "alarm_right": right, "alarm_states": c.alarm_states}
                    for (k, name), c, right in zip(enumerate(names, start=1), counts.values(),
                                                   alarms_right)},
        "alarms_right": all(alarms_right),
    }


def print_result(result: dict) -> None:
    n = result["gearboxes"]
    cpu, rss = result["cpu_percent"], result["rss_mb"]
    total = sum(cpu.values())
    gearboxes = result["gearbox"].values()
    published = sum(g["published"] for g in gearboxes)
    recorded = sum(g["recorded"] for g in gearboxes)
    received = sum(g["received"] for g in gearboxes)
    print(f"N = {n:2d}: CPU % of a core over {result['seconds']:.1f} s: simulators {cpu['simulators']:5.1f}, "
          f"monitors {cpu['monitors']:5.1f} ({result['cpu_percent_per_monitor']:.1f} per gearbox, "
          f"{result['monitor_processes']} process(es)), "
          f"recorder {cpu['recorder']:5.1f}, dashboard {cpu['dashboard']:4.1f}; "
          f"total {total:5.1f} ({total / n:.1f} per gearbox, "
          f"{total / n / result['engine_percent_per_gearbox']:.1f}x the engine alone: "
          f"{result['engine_percent_per_gearbox']:.2f} % per gearbox just before)")
    print(f"        RSS MB: simulators {rss['simulators']:.0f}, monitors {rss['monitors']:.0f}, "
          f"recorder {rss['recorder']:.0f}, dashboard {rss['dashboard']:.0f}; worst simulator lag {result['worst_lag_s']:.3f} s; "
          f"file {result['file_mb']:.0f} MB; other processes of the machine {result['cpu_percent_others']:.0f} % "
          f"of a core, this benchmark {result['cpu_percent_benchmark']:.0f} % (load average "
          f"{result['load_average_1min']:.1f})")
    series = result["rss_series_mb"]
    if len(series) > 2:
        roles = [role for role in series[0] if role != "t_s"]
        print(f"        RSS MB over the run ({len(series)} samples, every "
              f"{series[1]['t_s'] - series[0]['t_s']:.0f} s): " + "; ".join(
                  f"{role} {series[0][role]:.0f} -> {series[-1][role]:.0f} (max "
                  f"{max(sample[role] for sample in series):.0f})" for role in roles))
    early = sum(g["before_discovery"] for g in gearboxes)
    gaps = sum(g["stream_events"] for g in gearboxes)
    # A block lost mid-stream is a gap the monitor reports (a stream event); those published
    # before a monitor had matched its simulator are not.
    print(f"        blocks published {published}, received by the monitors {received} (lost "
          f"{published - received}; stream gaps they saw: {gaps}), recorded {recorded} (lost "
          f"{published - recorded}: {early} before the recorder discovered the simulator, "
          f"{published - recorded - early} during the run); "
          f"alarms {'right' if result['alarms_right'] else 'WRONG'}")
    per_topic = {topic: sum(g["recorded_per_topic"].get(topic, 0) for g in gearboxes)
                 for topic in (TACH_TOPIC, INDICATORS_TOPIC, ALARM_TOPIC)}
    # The simulators' last status may come up to a second before they stop: what the recorder
    # has beyond it was published too.
    tach = sum(max(g["tach_published"], g["recorded_per_topic"].get(TACH_TOPIC, 0)) for g in gearboxes)
    windows = sum(g["windows_published"] for g in gearboxes)
    mid_stream = sum(g["tach_lost_mid_stream"] for g in gearboxes)
    lost = tach - per_topic[TACH_TOPIC]
    print(f"        {TACH_TOPIC}: published {tach}, recorded {per_topic[TACH_TOPIC]} (lost {lost}: "
          f"{lost - mid_stream} before the recorder had matched it, {mid_stream} during the run); "
          f"{INDICATORS_TOPIC}: published {windows}, recorded "
          f"{per_topic[INDICATORS_TOPIC]} (lost {windows - per_topic[INDICATORS_TOPIC]}); "
          f"{ALARM_TOPIC}: recorded {per_topic[ALARM_TOPIC]}; {DIAGNOSTICS_TOPIC}: recorded "
          f"{result['diagnostics_recorded']}")
    for name, g in result["gearbox"].items():
        if g["published"] != g["recorded"] or g["published"] != g["received"] or not g["alarm_right"]:
            states = ", ".join(f"{s}@{t:.1f}s" for t, s in g["alarm_states"])
            print(f"          {name} ({'cracked' if g['cracked'] else 'healthy'}): published "
                  f"{g['published']}, received {g['received']}, recorded {g['recorded']}, "
                  f"stream events {g['stream_events']}; alarm states {states or 'none'}")


def plot(results: list[dict], path: Path, monitor_processes: int | None) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = [r["gearboxes"] for r in results]
    figure, axis = plt.subplots(figsize=(7, 4.5))
    for role in ("simulators", "monitors", "recorder", "dashboard"):
        axis.plot(ns, [r["cpu_percent"][role] for r in results], "o-", label=role)
    axis.plot(ns, [sum(r["cpu_percent"].values()) for r in results], "ks-", label="total")
    axis.plot(ns, [r["cpu_percent_others"] for r in results], "x:", color="grey",
              label="other processes of the machine")
    axis.axhline(100 * (os.cpu_count() or 1), color="grey", linestyle="--",
                 label=f"{os.cpu_count()} cores")
    axis.set_xscale("log", base=2)
    axis.set_xticks(ns, [str(n) for n in ns])
    axis.set_xlabel("gearboxes")
    axis.set_ylabel("CPU, % of one core")
    layout = ("a monitor process per gearbox" if monitor_processes is None
              else "one monitor process" if monitor_processes == 1
              else f"{monitor_processes} monitor processes")
    axis.set_title(f"bench_fleet.py: CPU of each role against the fleet size\n(simulators in one "
                   f"process, {layout}, one recorder, one dashboard)")
    axis.legend()
    axis.grid(True, alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gearboxes", type=int, nargs="+", default=[1, 2, 4, 8, 16], metavar="N")
    parser.add_argument("--seconds", type=float, default=30.0, metavar="S",
                        help="measured real time per fleet size (default 30; at least 16)")
    parser.add_argument("--crack-onset-s", type=float, default=None, metavar="S",
                        help="stream time of the crack (default: half of --seconds, at least 12)")
    parser.add_argument("--baseline-revolutions", type=int, default=400, metavar="R",
                        help="revolutions of the monitors' live baseline (default 400, 10 s)")
    parser.add_argument("--monitor-processes", type=int, default=None, metavar="P",
                        help="split the monitors into P processes (1: all in one; default: one "
                             "per gearbox)")
    parser.add_argument("--domain-id", type=int, default=None)
    parser.add_argument("--transport", choices=("DEFAULT", "UDPv4", "SHM", "LARGE_DATA"),
                        default="DEFAULT", help="FASTDDS_BUILTIN_TRANSPORTS of every process")
    parser.add_argument("--rss-every-s", type=float, default=60.0, metavar="S",
                        help="sample every process's RSS this often (a long run: is memory flat?)")
    parser.add_argument("--plot", type=Path, metavar="FILE.png", help="draw CPU against N")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write every figure as JSON")
    parser.add_argument("--keep-logs", type=Path, metavar="DIR", help="keep the nodes' logs here")
    parser.add_argument("--part-gb", type=float, metavar="GB",
                        help="split the recording into parts of GB (recorder --max-bytes) and "
                             "tally, then delete, each part once closed: runs longer than the "
                             "disk holds (the parts are read while the fleet runs)")
    parser.add_argument("--block-depth", type=int, metavar="D",
                        help="history depth of every simulator's block publisher (default: the "
                             "simulator's, a second of blocks): how far a reader may fall behind")
    parser.add_argument("--record", choices=sorted(RECORDED_STREAMS), default="sensors",
                        help="each gearbox's stream the recorder records: its sensor channels "
                             "(default) or the model's whole state")
    parser.add_argument("--block-duration-s", type=float, metavar="S",
                        help="duration of every simulator's vibration/block message (default: "
                             "the simulator's): fewer, longer messages for the same samples")
    options = parser.parse_args()
    if options.monitor_processes is not None and not 1 <= options.monitor_processes <= min(
            options.gearboxes):
        parser.error(f"--monitor-processes must be 1 to the smallest --gearboxes, got "
                     f"{options.monitor_processes}")
    if options.block_depth is not None and not 1 <= options.block_depth <= 10000:
        parser.error(f"--block-depth must be 1 to 10000, got {options.block_depth}")
    low, high = BLOCK_DURATION_RANGE_S
    if options.block_duration_s is not None and not low <= options.block_duration_s <= high:
        parser.error(f"--block-duration-s must be {low:g} to {high:g}, got {options.block_duration_s}")
    low, high = DOMAIN_ID_RANGE
    if options.domain_id is not None and not low <= options.domain_id <= high:
        parser.error(f"--domain-id must be {low} to {high} (DDS ports), got {options.domain_id}")
    if options.part_gb is not None and not options.part_gb > 0:
        parser.error(f"--part-gb must be > 0, got {options.part_gb}")
    if options.seconds < 16:
        parser.error("--seconds must be at least 16 (baseline, crack, alarm)")
    onset = options.crack_onset_s or max(12.0, options.seconds / 2)
    if options.baseline_revolutions * 0.025 > onset - 1.0:
        parser.error(f"the baseline ({options.baseline_revolutions} revolutions at 2400 rpm) "
                     f"must end before the crack at {onset:g} s")
    env = dict(os.environ)
    env.update({"ROS_DOMAIN_ID": str(options.domain_id if options.domain_id is not None
                                     else os.environ.get("ROS_DOMAIN_ID", 47)),
                "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "PYTHONUNBUFFERED": "1",
                "FASTDDS_BUILTIN_TRANSPORTS": options.transport})
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    print(f"bench_fleet: {options.seconds:g} s per fleet, crack {CRACK_DEPTH_MM:g} mm on the odd "
          f"gearboxes at {onset:g} s, {os.cpu_count()} cores, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, "
          f"transport {options.transport}, block history "
          f"{options.block_depth or 'the simulator default'}, blocks of "
          f"{options.block_duration_s or 'the simulator default'} s, recording "
          f"{RECORDED_STREAMS[options.record]}",
          flush=True)
    results = []
    for n in options.gearboxes:
        result = run_fleet(n, options.seconds, onset, options.baseline_revolutions,
                           options.monitor_processes, env, options.keep_logs, options.rss_every_s,
                           None if options.part_gb is None else round(options.part_gb * 1e9),
                           options.block_depth, options.block_duration_s,
                           RECORDED_STREAMS[options.record])
        print_result(result)
        sys.stdout.flush()
        results.append(result)
    if options.json:
        options.json.write_text(json.dumps(results, indent=2))
    if options.plot:
        try:
            plot(results, options.plot, options.monitor_processes)
            print(f"plot: {options.plot}")
        except ImportError:
            print("plot: matplotlib is not installed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
