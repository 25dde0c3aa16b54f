"""Start simulator, monitor and recorder together and watch them: ``gear-monitor demo``.

ROS 2's ``launch`` is not installable from PyPI, so this module starts the nodes as separate
processes (as ``ros2 launch`` would), one simulator and one monitor per gearbox, each gearbox in
its own namespace (``/gearbox1`` ...), and one recorder for all of them. The launcher itself is a
small node that prints every alarm transition as it is published on ``<ns>/monitor/alarm`` and
counts each simulator's samples from the ``sample_index`` of the blocks it receives on
``<ns>/vibration/block`` (the data itself: the 1 Hz ``/diagnostics`` counts lag by up to a
second, and a block the launcher misses on a busy machine does not make the count short). It
stops ``--duration-s`` after every simulator has sent samples (the first run after an install
spends several seconds compiling the numba kernels before the first sample), or on Ctrl-C / SIGTERM: the nodes get SIGINT (then SIGTERM, then SIGKILL if they hang), the recorder
last, so that its file is closed with everything in it.

Fleet scenarios (``--gearboxes N``), gearbox ``k`` cycling through:

1. healthy, then a growing crack at 50 deg: 0.5, 1.0, 1.5, 2.0 mm at ``onset + i * step``;
2. healthy throughout (the control);
3. healthy, then a small 0.5 mm crack at 50 deg from the onset on;
4. healthy, then the same growth as 1 but at a 20 deg crack angle.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from gear_vibration_sim.cli.commands import Command
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.operating import DEMO_PROFILE, OperatingProfile
from gear_vibration_sim.validation import require_int, require_range

#: Depths (mm) of the growing crack of scenarios 1 and 4.
GROWTH_DEPTHS_MM = (0.5, 1.0, 1.5, 2.0)
SCENARIOS = ("growing crack, 50 deg", "healthy", "0.5 mm crack, 50 deg", "growing crack, 20 deg")
STOP_TIMEOUT_S = 10.0
#: How long the simulators may take to report their first samples before the demo gives up.
STARTUP_TIMEOUT_S = 120.0


@dataclass(frozen=True)
class CrackSchedule:
    """Crack changes of one simulator, at simulated times since its start."""

    times_s: tuple[float, ...]
    depths_mm: tuple[float, ...]
    angles_deg: tuple[float, ...]

    def ros_arguments(self) -> list[str]:
        if not self.times_s:
            return []
        def as_list(values):   # double arrays: every element needs its decimal point
            return "[" + ",".join(repr(float(v)) for v in values) + "]"
        return ["-p", f"crack_schedule_times_s:={as_list(self.times_s)}",
                "-p", f"crack_schedule_depths_mm:={as_list(self.depths_mm)}",
                "-p", f"crack_schedule_angles_deg:={as_list(self.angles_deg)}"]


def scenario_schedule(gearbox: int, onset_s: float, step_s: float) -> CrackSchedule:
    """Crack schedule of fleet member ``gearbox`` (1-based), see the module docstring."""
    kind = (gearbox - 1) % len(SCENARIOS)
    growth = tuple(onset_s + i * step_s for i in range(len(GROWTH_DEPTHS_MM)))
    if kind == 0:
        return CrackSchedule(growth, GROWTH_DEPTHS_MM, (50.0,) * len(growth))
    if kind == 1:
        return CrackSchedule((), (), ())
    if kind == 2:
        return CrackSchedule((onset_s,), (0.5,), (50.0,))
    return CrackSchedule(growth, GROWTH_DEPTHS_MM, (20.0,) * len(growth))


def profile_arguments(profile: OperatingProfile) -> list[str]:
    """The simulator node's parameters of an operating profile (its fields, as doubles)."""
    return [argument for name in ("speed_wander_fraction", "speed_wander_time_s", "speed_jitter_fraction",
                                  "speed_jitter_time_s", "torque_band_fraction", "torque_time_s")
            for argument in ("-p", f"{name}:={float(getattr(profile, name))!r}")]


@dataclass(frozen=True)
class ProcessSpec:
    """One node process: a name for the log and its command line."""

    name: str
    argv: tuple[str, ...]


def demo_processes(gearboxes: int, onset_s: float, step_s: float, output: Path, overwrite: bool,
                   baseline_revolutions: int | None, seed: int) -> list[ProcessSpec]:
    """The recorder, then a monitor and a simulator per gearbox (started in that order, so
    that nothing the simulators publish is missed)."""
    python = sys.executable
    namespaces = [f"/gearbox{k}" for k in range(1, gearboxes + 1)]
    topics = ["/diagnostics"] + [f"{ns}/{topic}" for ns in namespaces for topic in (
        "vibration/block", "tach", "dashboard/pinion_accel", "dashboard/gear_accel",
        "dashboard/pinion_displacement", "dashboard/gear_displacement", "dashboard/mesh",
        "monitor/indicators", "monitor/alarm")]
    record = [python, "-m", "gear_monitor.cli.record", "--output", str(output), "--topics", *topics]
    if overwrite:
        record.append("--overwrite")
    specs = [ProcessSpec("recorder", tuple(record))]
    for k, ns in enumerate(namespaces, start=1):
        monitor = [python, "-m", "gear_monitor.nodes.monitor_node", "--ros-args", "-r", f"__ns:={ns}",
                   "-p", f"gearbox_name:=gearbox{k}"]
        if baseline_revolutions is not None:
            monitor += ["-p", f"baseline_revolutions:={baseline_revolutions}"]
        specs.append(ProcessSpec(f"monitor{k}", tuple(monitor)))
    for k, ns in enumerate(namespaces, start=1):
        sim = [python, "-m", "gear_vibration_sim.cli.run", "--ros-args", "-r", f"__ns:={ns}",
               "-p", f"gearbox_name:=gearbox{k}", "-p", f"seed:={seed + k}",
               *scenario_schedule(k, onset_s, step_s).ros_arguments(), *profile_arguments(DEMO_PROFILE)]
        specs.append(ProcessSpec(f"sim{k}", tuple(sim)))
    return specs


class ProcessGroup:
    """Child processes started together and stopped in reverse order."""

    def __init__(self, specs: Sequence[ProcessSpec]):
        self.specs = list(specs)
        self.processes: list[subprocess.Popen] = []

    def start(self) -> None:
        for spec in self.specs:
            # Children ignore the terminal's Ctrl-C (own session): the launcher stops them itself,
            # in order.
            self.processes.append(subprocess.Popen(spec.argv, start_new_session=True))

    def failed(self) -> list[tuple[str, int]]:
        """Children that have exited by themselves, with their exit codes."""
        return [(spec.name, p.returncode) for spec, p in zip(self.specs, self.processes)
                if p.poll() is not None]

    def stop(self) -> dict[str, int]:
        """SIGINT every child (simulators first, recorder last); escalate if one hangs."""
        codes = {}
        for spec, process in reversed(list(zip(self.specs, self.processes))):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    process.terminate()
                    try:
                        process.wait(STOP_TIMEOUT_S)
                    except subprocess.TimeoutExpired:
                        process.kill()
                        process.wait()
            codes[spec.name] = process.returncode
        return codes


def _watch(gearboxes: int, stop: threading.Event, alarms: list, samples: dict, started: float) -> None:
    """Launcher node: print alarm transitions as they are published; count the samples published."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2

    from gear_vibration_sim.messages.block_msg import msg_to_block

    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node("gear_demo_launcher", context=context)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    last_level: dict[str, str] = {}

    def on_alarm(message: DiagnosticArray, gearbox: str) -> None:
        for status in message.status:
            level = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}.get(int.from_bytes(status.level, "little"), "?")
            if last_level.get(gearbox, "OK") == level:
                continue
            last_level[gearbox] = level
            wall = time.monotonic() - started
            alarms.append((wall, gearbox, level, status.message))
            print(f"[{wall:7.2f} s] {gearbox}: {level}: {status.message}", flush=True)

    def on_block(message: PointCloud2, gearbox: str) -> None:
        # Samples are numbered from 0: the block's last index + 1 have been published.
        last = int(msg_to_block(message).column("sample_index")[-1]) + 1
        samples[gearbox] = max(samples.get(gearbox, 0), last)

    blocks_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    for k in range(1, gearboxes + 1):
        node.create_subscription(DiagnosticArray, f"/gearbox{k}/monitor/alarm",
                                 lambda m, g=f"gearbox{k}": on_alarm(m, g), latched)
        node.create_subscription(PointCloud2, f"/gearbox{k}/vibration/block",
                                 lambda m, g=f"gearbox{k}": on_block(m, g), blocks_qos)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def default_output_name() -> str:
    return time.strftime("demo_%Y%m%dT%H%M%SZ.mcap", time.gmtime())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gear-monitor demo``."""
    parser.add_argument("--duration-s", type=float, default=45.0, metavar="S",
                        help="how long to run once every simulator is publishing (default 45)")
    parser.add_argument("--gearboxes", type=int, default=1, metavar="N",
                        help="gearboxes side by side, each in its namespace /gearboxK (default 1)")
    parser.add_argument("--crack-onset-s", type=float, default=15.0, metavar="S",
                        help="simulated time at which the first crack appears (default 15, after the "
                             "monitor has learned its baseline)")
    parser.add_argument("--crack-step-s", type=float, default=5.0, metavar="S",
                        help="time between the crack's growth steps 0.5 -> 2.0 mm (default 5)")
    parser.add_argument("--baseline-revolutions", type=int, default=None, metavar="K",
                        help="healthy revolutions the monitors learn from (default: the monitor's, 400)")
    parser.add_argument("-o", "--output", type=Path, default=None, metavar="FILE.mcap",
                        help="recording (default demo_<UTC time>.mcap)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing recording")
    parser.add_argument("--seed", type=int, default=0, help="noise seeds are seed + gearbox number")


def run(options: argparse.Namespace) -> int:
    """Run the demo; returns the exit status."""
    from gear_vibration_sim.nodes.runner import stop_on_signals
    duration = require_range("--duration-s", options.duration_s, 1.0, 86400.0, unit="s")
    gearboxes = require_int("--gearboxes", options.gearboxes, 1, 16)
    onset = require_range("--crack-onset-s", options.crack_onset_s, 0.0, unit="s")
    step = require_range("--crack-step-s", options.crack_step_s, 0.0, low_open=True, unit="s")
    if options.baseline_revolutions is not None:
        require_int("--baseline-revolutions", options.baseline_revolutions, 1)
    output = options.output or Path(default_output_name())
    if output.exists() and not options.overwrite:
        raise ParameterError("--output", str(output), "a file that does not exist yet (or --overwrite)")
    specs = demo_processes(gearboxes, onset, step, output, options.overwrite, options.baseline_revolutions,
                           options.seed)
    print(f"gear-monitor demo: {gearboxes} gearbox(es), {duration:g} s, ROS_DOMAIN_ID="
          f"{os.environ.get('ROS_DOMAIN_ID', '0')}, recording to {output}", flush=True)
    for k in range(1, gearboxes + 1):
        schedule = scenario_schedule(k, onset, step)
        plan = ", ".join(f"{d:g} mm at {a:g} deg from {t:g} s" for t, d, a in
                         zip(schedule.times_s, schedule.depths_mm, schedule.angles_deg)) or "healthy"
        print(f"  /gearbox{k}: {plan}", flush=True)

    stop = threading.Event()
    alarms: list = []
    samples: dict = {}
    started = time.monotonic()
    watcher = threading.Thread(target=_watch, args=(gearboxes, stop, alarms, samples, started), daemon=True)
    group = ProcessGroup(specs)
    with stop_on_signals() as signalled:
        try:
            watcher.start()
            group.start()
            running_since = None                  # when samples had come from every simulator
            never_started = False
            while not signalled:
                now = time.monotonic()
                failed = group.failed()
                if failed:
                    print(f"gear-monitor demo: a node exited early: {failed}", file=sys.stderr)
                    break
                if running_since is None and all(samples.get(f"gearbox{k}", 0) > 0 for k in range(1, gearboxes + 1)):
                    running_since = now
                    print(f"[{now - started:7.2f} s] simulators running", flush=True)
                if running_since is None and now - started > STARTUP_TIMEOUT_S:
                    print(f"gear-monitor demo: no samples from the simulators after {STARTUP_TIMEOUT_S:g} s",
                          file=sys.stderr)
                    never_started = True
                    break
                if running_since is not None and now - running_since >= duration:
                    break
                time.sleep(0.2)
            interrupted = bool(signalled)
        finally:
            codes = group.stop()
            stop.set()
            watcher.join(5.0)

    print(f"\nsummary after {time.monotonic() - started:.1f} s{' (interrupted)' if interrupted else ''}:")
    for k in range(1, gearboxes + 1):
        print(f"  gearbox{k}: {samples.get(f'gearbox{k}', 0)} samples published")
    if alarms:
        print("  alarms:")
        for wall, gearbox, level, message in alarms:
            print(f"    {wall:7.2f} s  {gearbox}  {level}: {message}")
    else:
        print("  alarms: none")
    if output.exists():
        from gear_vibration_sim.bag.reader import BagReader
        reader = BagReader(output)
        print(f"  file written: {output} ({output.stat().st_size / 1e6:.1f} MB, {reader.message_count} messages, "
              f"{len(reader.topics)} topics)")
    bad = {name: code for name, code in codes.items() if code not in (0, None)}
    if bad:
        print(f"  nodes that did not exit cleanly: {bad}", file=sys.stderr)
    return 1 if bad or never_started else 0


COMMAND = Command(
    "simulator, monitor and recorder together, with a crack-growth scenario", add_arguments,
    lambda options, argv: run(options),
    epilog="examples:\n"
           "  gear-monitor demo\n"
           "  gear-monitor demo --gearboxes 4 --duration-s 60 --crack-onset-s 20 -o fleet.mcap")
