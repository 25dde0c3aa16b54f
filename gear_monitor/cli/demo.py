"""Start simulator, monitor and recorder together and tell what happens: ``gear-monitor demo``.

ROS 2's ``launch`` is not installable from PyPI, so this module starts the nodes as separate
processes (as ``ros2 launch`` would), one simulator and one monitor per gearbox, each gearbox in
its own namespace (``/gearbox1`` ...), and one recorder for all of them. Their own output (ROS
log lines) goes to a log file beside the recording (to the terminal with ``--verbose``).

The launcher itself is a small node that tells the run's story
(:class:`gear_monitor.cli.demo_story.Story`), one line per
event, every line stamped with the stream's own time: seconds since the simulator's first sample
(its blocks' ``time_s``, the same origin ``gear-monitor analyze`` counts from on the recording):
the baseline's learning progress (the monitor's status on ``/diagnostics``), each crack step of
the schedule once the stream has reached it, each alarm transition (``<ns>/monitor/alarm``:
state, previous state, severity, indicators fired) and each higher severity grade a window
reaches (``<ns>/monitor/indicators``). It counts each simulator's samples from the
``sample_index`` of the blocks it receives on ``<ns>/vibration/block`` (the data itself). At the
end it reads the recording back and prints, per gearbox, what was published, what was recorded
and the difference (lost), and the alarms raised.

It stops ``--duration-s`` after every simulator has sent samples (the first run after an install
spends up to a minute compiling the numba kernels before the first sample), or on Ctrl-C /
SIGTERM: the nodes get SIGINT (then SIGTERM, then SIGKILL if they hang), the recorder last, so
that its file is closed with everything in it.

Private by default: the children and the launcher run with ``ROS_AUTOMATIC_DISCOVERY_RANGE=
LOCALHOST`` (unless the variable is set) on ROS domain :data:`DEFAULT_DOMAIN_ID` (unless
``--domain-id`` or ``ROS_DOMAIN_ID`` says otherwise), so that nodes on other machines of the
network neither see nor set the demo's topics and parameters.

Fleet scenarios (``--gearboxes N``), gearbox ``k`` cycling through:

1. healthy, then a growing crack at 50 deg: 0.5, 1.0, 1.5, 2.0 mm at ``onset + i * step``;
2. healthy throughout (the control);
3. healthy, then a small 0.5 mm crack at 50 deg from the onset on;
4. healthy, then the same growth as 1 but at a 20 deg crack angle.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from gear_monitor.dashboard import DEFAULT_PORT
from gear_vibration_sim.cli.commands import Command
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.limits import MAX_FLEET_GEARBOXES
from gear_vibration_sim.numerics.operating import DEMO_PROFILE, OperatingProfile
from gear_vibration_sim.validation import require_int, require_range

from .demo_story import Story, print_summary, watch
from .processes import ProcessGroup, ProcessSpec

#: Depths (mm) of the growing crack of scenarios 1 and 4.
GROWTH_DEPTHS_MM = (0.5, 1.0, 1.5, 2.0)
SCENARIOS = ("growing crack, 50 deg", "healthy", "0.5 mm crack, 50 deg", "growing crack, 20 deg")
#: How long the simulators may take to report their first samples before the demo gives up.
STARTUP_TIMEOUT_S = 120.0
#: Interval of the "still starting" lines while the simulators compile, s.
STARTUP_NOTICE_S = 15.0
#: Folder of the recordings and logs when ``--out`` is not given (created if missing).
DEFAULT_FOLDER = Path("gear_demo")
#: ROS domain of the demo unless ``--domain-id`` or ``ROS_DOMAIN_ID`` gives one: not the default
#: 0 that every other ROS 2 program on the network joins.
DEFAULT_DOMAIN_ID = 42
#: ROS domain IDs that map to valid DDS ports on Linux.
DOMAIN_ID_RANGE = (0, 232)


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


def demo_processes(gearboxes: int, onset_s: float, step_s: float, output: Path, overwrite: bool,
                   baseline_revolutions: int | None, seed: int,
                   extra: Sequence[ProcessSpec] = ()) -> list[ProcessSpec]:
    """The recorder, then a monitor per gearbox, then ``extra`` (e.g. a dashboard), then a
    simulator per gearbox (started in that order, so that nothing the simulators publish is
    missed)."""
    from gear_monitor.messages.topics import MONITOR_TOPICS
    from gear_vibration_sim.messages.run_writer import absolute_topic
    from gear_vibration_sim.messages.topics import fleet_namespace, published_topics

    python = sys.executable
    namespaces = [fleet_namespace(k) for k in range(1, gearboxes + 1)]
    topics = sorted({absolute_topic(ns, topic) for ns in namespaces
                     for topic in (*published_topics(), *MONITOR_TOPICS)})
    record = [python, "-m", "gear_monitor.cli.record", "--output", str(output), "--topics", *topics]
    if overwrite:
        record.append("--overwrite")
    specs = [ProcessSpec("recorder", tuple(record))]
    for k, ns in enumerate(namespaces, start=1):
        # Through the CLI, whose Ctrl-C handling covers the imports (a demo stopped early).
        monitor = [python, "-m", "gear_monitor.cli.main", "monitor", "--ros-args", "-r", f"__ns:={ns}",
                   "-p", f"gearbox_name:=gearbox{k}"]
        if baseline_revolutions is not None:
            monitor += ["-p", f"baseline_revolutions:={baseline_revolutions}"]
        specs.append(ProcessSpec(f"monitor{k}", tuple(monitor)))
    specs.extend(extra)
    for k, ns in enumerate(namespaces, start=1):
        sim = [python, "-m", "gear_vibration_sim.cli.run", "--ros-args", "-r", f"__ns:={ns}",
               "-p", f"gearbox_name:=gearbox{k}", "-p", f"seed:={seed + k}",
               *scenario_schedule(k, onset_s, step_s).ros_arguments(), *profile_arguments(DEMO_PROFILE)]
        specs.append(ProcessSpec(f"sim{k}", tuple(sim)))
    return specs


def default_output() -> Path:
    """``gear_demo/demo_<UTC time>.mcap`` in the working directory."""
    return DEFAULT_FOLDER / time.strftime("demo_%Y%m%dT%H%M%SZ.mcap", time.gmtime())


def network_settings(domain_id: int | None, environ=os.environ) -> dict[str, str]:
    """The ROS variables the demo runs with: ``--domain-id``, else ``ROS_DOMAIN_ID``, else
    :data:`DEFAULT_DOMAIN_ID`; ``ROS_AUTOMATIC_DISCOVERY_RANGE`` as set, else ``LOCALHOST``."""
    if domain_id is None:
        given = environ.get("ROS_DOMAIN_ID", "").strip()
        try:
            domain_id = int(given) if given else DEFAULT_DOMAIN_ID
        except ValueError:
            raise ParameterError("ROS_DOMAIN_ID", given, "an integer in [0, 232]") from None
        name = "ROS_DOMAIN_ID"
    else:
        name = "--domain-id"
    require_int(name, domain_id, *DOMAIN_ID_RANGE)
    return {"ROS_DOMAIN_ID": str(domain_id),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") or "LOCALHOST"}


def dashboard_process(port: int, baseline_revolutions: int | None) -> ProcessSpec:
    """The live dashboard, started before the simulators so that it learns its baseline average
    from the healthy start of the run."""
    command = [sys.executable, "-m", "gear_monitor.nodes.dashboard_node", "--ros-args",
               "-p", f"port:={port}"]
    if baseline_revolutions is not None:
        command += ["-p", f"baseline_revolutions:={baseline_revolutions}"]
    return ProcessSpec("dashboard", tuple(command))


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
    parser.add_argument("-o", "--out", "--output", dest="output", type=Path, default=None,
                        metavar="FILE.mcap",
                        help=f"recording to write (default {DEFAULT_FOLDER}/demo_<UTC time>.mcap, the "
                             "folder created if missing); the nodes' log goes beside it, FILE.log")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing recording")
    parser.add_argument("--seed", type=int, default=0, help="noise seeds are seed + gearbox number")
    parser.add_argument("--domain-id", type=int, default=None, metavar="ID",
                        help=f"ROS domain of the demo's nodes (default: ROS_DOMAIN_ID if set, else "
                             f"{DEFAULT_DOMAIN_ID}); discovery stays on this machine unless "
                             "ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise")
    parser.add_argument("--dashboard-port", type=int, default=DEFAULT_PORT, metavar="PORT",
                        help=f"port of the live dashboard on 127.0.0.1 (default {DEFAULT_PORT}; "
                             "0 = no dashboard)")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="show the nodes' own output (ROS log lines) on the terminal instead of "
                             "the log file")


def _prepare_output(output: Path, overwrite: bool) -> Path:
    """Create the recording's folder; returns the log file's path. Refuses to replace files."""
    log = output.with_suffix(".log")
    for path in (output, log):
        if path.exists() and not overwrite:
            raise ParameterError("--out/--output", str(path), "a file that does not exist yet (or --overwrite)")
    try:
        output.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ParameterError("--out/--output", str(output),
                             f"a file in a folder that exists or can be created ({error.strerror})") from None
    return log


def run(options: argparse.Namespace) -> int:
    """Run the demo; returns the exit status."""
    from gear_vibration_sim.shutdown import stop_on_signals
    duration = require_range("--duration-s", options.duration_s, 1.0, 86400.0, unit="s")
    gearboxes = require_int("--gearboxes", options.gearboxes, 1, MAX_FLEET_GEARBOXES)
    onset = require_range("--crack-onset-s", options.crack_onset_s, 0.0, unit="s")
    step = require_range("--crack-step-s", options.crack_step_s, 0.0, low_open=True, unit="s")
    if options.baseline_revolutions is not None:
        require_int("--baseline-revolutions", options.baseline_revolutions, 1)
    network = network_settings(options.domain_id)
    output = options.output or default_output()
    log_path = _prepare_output(output, options.overwrite)
    port = require_int("--dashboard-port", options.dashboard_port, 0, 65535)
    dashboard = [] if port == 0 else [dashboard_process(port, options.baseline_revolutions)]
    specs = demo_processes(gearboxes, onset, step, output, options.overwrite, options.baseline_revolutions,
                           options.seed, extra=dashboard)
    schedules = {f"gearbox{k}": scenario_schedule(k, onset, step) for k in range(1, gearboxes + 1)}
    print(f"gear-monitor demo: {gearboxes} gearbox(es), {duration:g} s, recording to {output}", flush=True)
    print(f"  private: ROS_DOMAIN_ID={network['ROS_DOMAIN_ID']}, ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{network['ROS_AUTOMATIC_DISCOVERY_RANGE']} (watch with the same variables, e.g. "
          f"ROS_DOMAIN_ID={network['ROS_DOMAIN_ID']} ros2 topic echo /gearbox1/monitor/alarm)", flush=True)
    for name, schedule in schedules.items():
        plan = ", ".join(f"{d:g} mm at {a:g} deg from {t:g} s" for t, d, a in
                         zip(schedule.times_s, schedule.depths_mm, schedule.angles_deg)) or "healthy"
        print(f"  /{name}: {plan}", flush=True)
    if port:
        print(f"  live dashboard: http://127.0.0.1:{port}/ (open it in a browser)", flush=True)
    print("  times below: seconds since each simulator's first sample (the stream's own time, as "
          "gear-monitor analyze reports it)", flush=True)
    print("starting the nodes; the simulator compiles its kernels on the first run after an install "
          "(up to a minute)...", flush=True)

    # The launcher's own node joins the same private network as its children.
    os.environ.update(network)
    env = {**os.environ, **network, "PYTHONUNBUFFERED": "1"}
    story = Story(schedules)
    stop = threading.Event()
    watcher = threading.Thread(target=watch, args=(story, stop), daemon=True)
    group = ProcessGroup(specs)
    started = time.monotonic()
    log = None if options.verbose else open(log_path, "w" if options.overwrite else "x")
    try:
        with stop_on_signals() as signalled:
            try:
                watcher.start()
                group.start(env, log)
                running_since = None                  # when samples had come from every simulator
                never_started = False
                next_notice = started + STARTUP_NOTICE_S
                while not signalled:
                    now = time.monotonic()
                    failed = group.failed()
                    if failed:
                        print(f"gear-monitor demo: a node exited early: {failed} (see {log_path})",
                              file=sys.stderr)
                        break
                    if running_since is None and all(g.samples > 0 for g in story.gearboxes.values()):
                        running_since = now
                        first = min(g.last_time_s for g in story.gearboxes.values())
                        story.tell(first, "all", f"simulators running (after {now - started:.0f} s of "
                                                 "start-up)")
                    if running_since is None and now >= next_notice:
                        print(f"  still starting after {now - started:.0f} s (compiling the "
                              "simulator, first run only)...", flush=True)
                        next_notice += STARTUP_NOTICE_S
                    if running_since is None and now - started > STARTUP_TIMEOUT_S:
                        print(f"gear-monitor demo: no samples from the simulators after "
                              f"{STARTUP_TIMEOUT_S:g} s (see {log_path})", file=sys.stderr)
                        never_started = True
                        break
                    if running_since is not None and now - running_since >= duration:
                        break
                    time.sleep(0.2)
                interrupted = bool(signalled)
            finally:
                print("stopping the nodes (simulators first, recorder last) and reading the "
                      "recording back...", flush=True)
                codes = group.stop()
                stop.set()
                watcher.join(5.0)
    finally:
        if log is not None:
            log.close()
    print_summary(story, output, None if options.verbose else log_path, time.monotonic() - started, interrupted)
    bad = {name: code for name, code in codes.items() if code not in (0, None)}
    if bad:
        print(f"  nodes that did not exit cleanly: {bad} (see {log_path})", file=sys.stderr)
    return 1 if bad or never_started else 0


COMMAND = Command(
    "simulator, monitor and recorder together, with a crack-growth scenario", add_arguments,
    lambda options, argv: run(options),
    epilog="examples:\n"
           "  gear-monitor demo\n"
           "  gear-monitor demo --gearboxes 4 --duration-s 60 --crack-onset-s 20 -o fleet.mcap\n"
           "  gear-monitor demo --domain-id 7 --verbose\n\n"
           f"The recording and the nodes' log go to {DEFAULT_FOLDER}/ in the working directory unless -o "
           "names another file.\nThe demo is private by default: ROS_DOMAIN_ID "
           f"{DEFAULT_DOMAIN_ID} (or ROS_DOMAIN_ID / --domain-id),\nROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
           "(unless set).")
