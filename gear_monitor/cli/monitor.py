"""Crack-monitor subcommands of ``gear-monitor``: ``monitor``, ``analyze``, ``baseline``, ``fig13``.

:data:`COMMANDS` maps each name to its :class:`~gear_vibration_sim.cli.commands.Command`, which
``gear_monitor.cli.main`` includes: ``run(options, argv) -> exit status`` takes the parsed
options and the whole command line (``rclpy.init`` reads its ``--ros-args`` part) and raises
:class:`~gear_vibration_sim.errors.GearSimError` for the CLI to print. The options are added from
light modules only; the node, the detector and the analysis (numpy, scipy, numba, rclpy) are
imported by the command that runs.

monitor
    The ``monitor`` node (:mod:`gear_monitor.nodes.monitor_node`).
analyze
    The crack detector over a recording (:mod:`gear_monitor.offline.analysis`).
baseline
    Learn a baseline from a healthy recording and save it for the node (``baseline_file``).
fig13
    The paper's Fig. 13, residual indicators against crack grade (:mod:`gear_monitor.offline.fig13`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Iterator, Sequence

from gear_vibration_sim.bag.errors import BagTruncatedError
from gear_vibration_sim.cli import commands
from gear_vibration_sim.cli.commands import Command
from gear_vibration_sim.cli.figures import require_matplotlib, save_figure
from gear_vibration_sim.cli.fleet import add_fleet_arguments, fleet_numbers
from gear_vibration_sim.cli.output_files import atomic_output, check_output_path
from gear_vibration_sim.cli.ros_args import ROS_ARGS_USAGE, check_ros_args
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.numerics.limits import MAX_FLEET_GEARBOXES
from gear_vibration_sim.shutdown import stop_on_signals
from gear_vibration_sim.validation import require_int

if TYPE_CHECKING:
    from gear_monitor.detection.baseline import Baseline, OperatingPoint
    from gear_monitor.detection.detector import DetectorConfig

PROG = "gear-monitor"


# -- monitor ------------------------------------------------------------------------------------

MONITOR_DESCRIPTION = (
    "The ROS 2 node 'monitor': the crack detector on <ns>/vibration/block, publishing\n"
    "<ns>/monitor/indicators, <ns>/monitor/alarm (latched) and its status on /diagnostics.\n"
    "It learns a baseline from the first healthy revolutions unless given a baseline file.")
MONITOR_PARAMETERS = """\
parameters (-p NAME:=VALUE; defaults and ranges: docs/monitor.md):
  fixed for the run: gearbox_name, baseline_file, channel, points_per_revolution,
    window_revolutions, hop_revolutions, baseline_revolutions, settle_revolutions, queue_depth
  changeable at run time: speed_rpm, torque_Nm (0 = the simulator's reported operating point),
    stale_timeout_s, k_warn, k_error, k_immediate, clear_ratio, raise_windows, clear_windows,
    speed_tolerance_fraction, torque_tolerance_fraction"""
MONITOR_EPILOG = f"""\
{MONITOR_PARAMETERS}

{ROS_ARGS_USAGE}

examples:
  gear-monitor monitor --ros-args -r __ns:=/gearbox1 -p baseline_revolutions:=200
  gear-monitor monitor --baseline-file baseline.npz --ros-args -r __ns:=/gearbox1
  gear-monitor monitor --gearboxes 4      # /gearbox1 .. /gearbox4, as gear-sim run --gearboxes 4
  gear-monitor monitor --gearboxes 8 --first-gearbox 9     # /gearbox9 .. /gearbox16"""


def _add_monitor_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--baseline-file", metavar="FILE.npz",
                        help="baseline to monitor against (parameter baseline_file; default: "
                             "learn one from the stream)")
    add_fleet_arguments(
        parser, f"monitor N gearboxes in this process, 1 to {MAX_FLEET_GEARBOXES}: one node per "
                "gearbox in one executor, gearbox k in namespace /gearboxK (as gear-sim run "
                "--gearboxes N); the ROS parameters and --baseline-file apply to all, a "
                "--params-file section /gearboxK/monitor: to one (default: one node)")


def parse_node_command_line(prog: str, argv: Sequence[str]) -> None:
    """``--help`` and the argument check of the ``monitor`` executable, before ``rclpy.init``
    (see :func:`gear_vibration_sim.cli.commands.parse_node_command_line`)."""
    commands.parse_node_command_line(prog, argv, MONITOR_DESCRIPTION, MONITOR_EPILOG)


def _run_monitor(options: argparse.Namespace, argv: Sequence[str]) -> int:
    numbers = fleet_numbers(options, argv)
    check_ros_args(argv)
    with stop_on_signals() as stopped:
        from rclpy.parameter import Parameter

        from gear_monitor.nodes.monitor_node import MonitorNode
        from gear_vibration_sim.messages.topics import fleet_namespace
        from gear_vibration_sim.nodes.runner import create_all, spin_node, spin_nodes
    if stopped:
        return 0
    overrides = ([] if options.baseline_file is None
                 else [Parameter("baseline_file", value=options.baseline_file)])
    if numbers is None:
        return spin_node(lambda: MonitorNode(parameter_overrides=overrides), f"{PROG} monitor", argv)
    makers = [lambda k=k: MonitorNode(namespace=fleet_namespace(k), parameter_overrides=overrides)
              for k in numbers]
    return spin_nodes(lambda: create_all(makers), f"{PROG} monitor", argv)


# -- analyze and baseline -----------------------------------------------------------------------

def _add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "detector", "default: the baseline file's channel, points and window, else the "
                    "node's defaults")
    group.add_argument("--channel", choices=CHANNEL_NAMES, metavar="CHANNEL",
                       help="block channel monitored (default pinion_y_acc_m_s2)")
    group.add_argument("--points-per-revolution", type=int, metavar="P",
                       help="samples per pinion revolution after angular resampling")
    group.add_argument("--window-revolutions", type=int, metavar="N",
                       help="revolutions averaged per analysis window")
    group.add_argument("--hop-revolutions", type=int, metavar="H",
                       help="revolutions between the starts of consecutive windows")
    group.add_argument("--baseline-revolutions", type=int, metavar="K",
                       help="healthy revolutions learned into a baseline")
    group.add_argument("--settle-revolutions", type=int, metavar="S",
                       help="revolutions skipped after the start and each discontinuity")
    recording = parser.add_argument_group("recording")
    recording.add_argument("--speed-rpm", type=float, metavar="RPM",
                           help="operating point of the whole recording, with --torque-Nm "
                                "(default: the simulator's statuses on /diagnostics)")
    recording.add_argument("--torque-Nm", type=float, metavar="NM",
                           help="pinion torque of the whole recording, with --speed-rpm")
    recording.add_argument("--topic", help="block topic (default: the only .../vibration/sensors, else the "
                           "only .../vibration/block)")
    recording.add_argument("--gearbox",
                           help="gearbox whose status gives the operating point (default: the "
                                "blocks' frame_id)")
    recording.add_argument("--recover", action="store_true",
                           help="read a recording whose recorder was killed (no index)")


def _detector_config(options: argparse.Namespace, baseline: Baseline | None = None
                     ) -> DetectorConfig:
    """DetectorConfig from the options; unset ones from ``baseline``, then the defaults."""
    from gear_monitor.detection.alarms import AlarmConfig
    from gear_monitor.detection.detector import DetectorConfig
    given = {"channel": options.channel, "points_per_revolution": options.points_per_revolution,
             "window_revolutions": options.window_revolutions,
             "hop_revolutions": options.hop_revolutions,
             "baseline_revolutions": options.baseline_revolutions,
             "settle_revolutions": options.settle_revolutions}
    if baseline is not None:
        for name, value in (("channel", baseline.channel),
                            ("points_per_revolution", baseline.points_per_revolution),
                            ("window_revolutions", baseline.window_revolutions),
                            ("hop_revolutions", baseline.hop_revolutions)):
            if given[name] is None:
                given[name] = value
    alarm = {name: getattr(options, name, None) for name in ("k_warn", "k_error", "k_immediate")}
    settings = {name: value for name, value in given.items() if value is not None}
    return DetectorConfig(**settings, alarm=AlarmConfig(
        **{name: value for name, value in alarm.items() if value is not None}))


def _operating_point(options: argparse.Namespace) -> OperatingPoint | None:
    from gear_monitor.detection.baseline import OperatingPoint
    if options.speed_rpm is None and options.torque_Nm is None:
        return None
    if options.speed_rpm is None or options.torque_Nm is None:
        raise ParameterError("--speed-rpm/--torque-Nm", (options.speed_rpm, options.torque_Nm),
                             "both or neither")
    return OperatingPoint(options.speed_rpm, options.torque_Nm)


def _recording_options(options: argparse.Namespace) -> dict:
    return dict(operating_point=_operating_point(options), topic=options.topic,
                gearbox=options.gearbox, recover=options.recover)


@contextlib.contextmanager
def _recover_hint() -> Iterator[None]:
    """Name the command-line flag in the reader's advice about truncated files."""
    try:
        yield
    except BagTruncatedError as error:
        raise error.on_command_line() from None


def _add_analyze_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE.mcap", help="recording to analyse")
    parser.add_argument("--baseline", metavar="FILE.mcap|FILE.npz",
                        help="baseline file (.npz), or a healthy recording to learn it from "
                             "(default: learn it from the start of FILE.mcap)")
    _add_detector_arguments(parser)
    alarm = parser.add_argument_group("alarm")
    alarm.add_argument("--k-warn", type=float, metavar="Z", help="WARN threshold (default 5)")
    alarm.add_argument("--k-error", type=float, metavar="Z", help="ERROR threshold (default 10)")
    alarm.add_argument("--k-immediate", type=float, metavar="Z",
                       help="one window over this raises ERROR at once (default 50)")
    parser.add_argument("--json", action="store_true",
                        help="print every window's indicators and every alarm transition")
    parser.add_argument("--plot", type=Path, metavar="FILE.png",
                        help="draw the z-scores over time with the alarm levels shaded")


def _run_analyze(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from gear_monitor.detection.baseline import Baseline
    from gear_monitor.offline.analysis import analyze_recording, learn_baseline
    if options.plot:
        check_output_path("--plot", options.plot)
        require_matplotlib()
    baseline, source = None, ""
    if options.baseline is not None and Path(options.baseline).suffix == ".npz":
        baseline, source = Baseline.load(options.baseline), options.baseline
    config = _detector_config(options, baseline)
    with _recover_hint():
        if options.baseline is not None and baseline is None:
            baseline = learn_baseline(options.baseline, config, **_recording_options(options))
            source = f"learned from {options.baseline}"
        analysis = analyze_recording(options.file, config, baseline=baseline,
                                     baseline_source=source, **_recording_options(options))
    if options.plot:
        save_figure(analysis.plot().figure, options.plot, options.json)
    report = analysis.as_dict()
    if options.json:
        print(json.dumps(report, indent=1))
        return 0
    summary = report["summary"]
    print(f"{analysis.recording}: {analysis.topic}, {analysis.samples} samples, "
          f"{summary['windows']} windows in {analysis.wall_s:.2f} s (times: s since the simulator's first sample)")
    print(f"baseline: {report['baseline']['source'] if report['baseline'] else 'none'}")
    lines = [(t["time_s"], f"{t['previous']} -> {t['level']} (severity {t['severity']}): "
                           f"{t['reason']}") for t in report["transitions"]]
    lines += [(e["time_s"], e["message"]) for e in report["events"] if e["kind"] == "bad_data"]
    for time_s, text in sorted(lines, key=lambda line: -math.inf if line[0] is None else line[0]):
        print(f"  t = {'?' if time_s is None else format(time_s, '9.3f')} s: {text}")
    if summary["bad_samples"]:
        print(f"bad data: {summary['bad_samples']} samples dropped, not judged")
    if not analysis.windows:
        print(f"no window judged: {_why_no_window(analysis)}")
        return 0
    print(f"highest level: {summary['highest_level']}, final level: {summary['final_level']}")
    return 0


def _why_no_window(analysis) -> str:
    """Why an analysis judged no window, with what to do about it."""
    from gear_monitor.detection.stream_events import StreamEvent
    discontinuities = sum(isinstance(event, StreamEvent) for event in analysis.events)
    restarts = (f"; {discontinuities} stream discontinuities (lost or repeated blocks) restarted "
                f"it" if discontinuities else "")
    collected, needed = analysis.learning_progress
    if analysis.baseline is None:
        return (f"the baseline was not learned: {collected} of {needed} revolutions of "
                f"{analysis.gearbox} when the recording ended{restarts}. Give a longer recording, "
                f"a smaller --baseline-revolutions, or --baseline FILE")
    return (f"the recording ends before a full window after the baseline "
            f"({analysis.config.window_revolutions} revolutions){restarts}")


def _add_baseline_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="HEALTHY.mcap", help="recording of the healthy gearbox")
    parser.add_argument("-o", "--out", type=Path, required=True, metavar="FILE.npz",
                        help="baseline file to write (the node's baseline_file)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing file")
    _add_detector_arguments(parser)


def _run_baseline(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from gear_monitor.offline.analysis import learn_baseline
    check_output_path("--out", options.out, options.overwrite)
    with _recover_hint():
        baseline = learn_baseline(options.file, _detector_config(options),
                                  **_recording_options(options))
    with atomic_output("--out", options.out) as temporary:
        baseline.save(temporary)
    point = baseline.operating_point
    print(f"{options.out}: baseline of {baseline.revolution_count} revolutions of "
          f"{baseline.channel} at {point.speed_rpm:g} rpm, {point.torque_Nm:g} N m (window "
          f"{baseline.window_revolutions}, hop {baseline.hop_revolutions} revolutions)")
    return 0


# -- fig13 --------------------------------------------------------------------------------------

def _add_fig13_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="gear-pair YAML (default: the paper's Table 2)")
    parser.add_argument("--channel", choices=CHANNEL_NAMES, default="mesh_deflection_m",
                        metavar="CHANNEL", help="channel averaged (default mesh_deflection_m)")
    parser.add_argument("--revolutions", type=int, default=40, metavar="N",
                        help="revolutions averaged per condition (default 40)")
    parser.add_argument("--noise-std", type=float, default=0.0, metavar="F",
                        help="measurement noise, fraction of the healthy RMS (default 0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", type=Path, metavar="FILE.png",
                        help="draw both series as the paper's Fig. 13")


def _run_fig13(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from gear_monitor.offline.fig13 import PAPER_INDICATORS, fig13
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.numerics.limits import check_noise_std
    require_int("--revolutions", options.revolutions, 1)
    check_noise_std(options.noise_std)
    if options.plot:
        require_matplotlib()
    result = fig13(load_gear_pair(options.config), options.channel, options.revolutions,
                   options.noise_std)
    if options.plot:
        save_figure(result.plot()[0].figure, options.plot, options.json)
    if options.json:
        print(json.dumps(result.as_dict(), indent=2))
        return 0
    for title, series in (("depth 0.5-2.0 mm at 50 deg", result.depth),
                          ("angle 20-50 deg at 1.0 mm", result.angle)):
        print(f"{title} ({result.channel}), grades 0-4:")
        for name in PAPER_INDICATORS:
            print(f"  {name:<10}" + "".join(f"{value:>13.4g}" for value in series[name]))
    return 0


COMMANDS: dict[str, Command] = {
    "monitor": Command(
        "run the crack monitor node on a live block stream", _add_monitor_arguments, _run_monitor,
        MONITOR_EPILOG, MONITOR_DESCRIPTION, ros_args=True),
    "analyze": Command(
        "run the crack monitor over a recording", _add_analyze_arguments, _run_analyze,
        "examples:\n"
        "  gear-monitor analyze cracked.mcap --baseline healthy.mcap --plot z.png\n"
        "  gear-monitor analyze run.mcap --baseline baseline.npz --json"),
    "baseline": Command(
        "learn a baseline from a healthy recording, for the node's baseline_file",
        _add_baseline_arguments, _run_baseline,
        "examples:\n"
        "  gear-monitor baseline healthy.mcap -o baseline.npz\n"
        "  gear-monitor baseline healthy.mcap -o baseline.npz --window-revolutions 10 --overwrite"),
    "fig13": Command(
        "the paper's Fig. 13: residual indicators against crack grade", _add_fig13_arguments,
        _run_fig13,
        "examples:\n"
        "  gear-monitor fig13 --plot fig13.png\n"
        "  gear-monitor fig13 --channel pinion_y_acc_m_s2 --noise-std 0.05 --json"),
}
