"""``gear-monitor score DIR --detector module:Class``: a detector scored against the ground truth
of the recordings in a directory (:mod:`gear_monitor.scoring.scorer`).

Light module: the scorer, the detector and their numpy/rclpy/mcap imports load in :func:`run`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Sequence

from gear_vibration_sim.cli.commands import Command, add_scheduler_option
from gear_vibration_sim.cli.figures import require_matplotlib, save_figure
from gear_vibration_sim.cli.output_files import check_output_path
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.validation import require_int, require_range

DEFAULT_DETECTOR = "gear_monitor.scoring.detectors:MonitorDetector"
HELP = "score a detector against the ground truth of simulated recordings"
DESCRIPTION = """\
Runs a detector block by block over every .mcap in DIR (recordings of 'gear-sim simulate --out',
which carry the simulator's true state on <ns>/sim/truth) and scores its decisions: per crack
grade (depth binned to 0.5, 1.0, 1.5, 2.0 mm) the probability of detection and the delay from
the truth's onset to the first WARN and the first ERROR, and false alarms per hour of healthy
running; the area under the ROC curve of the detector's score and of each of its indicators per
grade (--plot draws the curves). A detector is any class with reset(info) and update(block) -> Decision | None
(gear_monitor.scoring.detectors.Detector), or, with --ros-detector, a ROS node in any language:
each recording is replayed into it (its namespace given as __ns) and the verdicts it publishes
on <ns>/monitor/alarm (diagnostic_msgs/DiagnosticArray: header.stamp the stream time, level
OK/WARN/ERROR, optional key "score") are judged."""
EPILOG = f"""\
examples:
  gear-monitor score suite/
  gear-monitor score suite/ --detector gear_monitor.scoring.detectors:RmsDetector --json
  gear-monitor score suite/ --jobs 0 --plot roc.png
  gear-monitor score suite/ --ros-detector "python3 my_detector.py" --rate 2
  gear-monitor score suite/ --detector {DEFAULT_DETECTOR} --option baseline_revolutions=80"""


def _option(text: str) -> tuple[str, Any]:
    """``KEY=VALUE``, the value read as JSON when it is JSON (numbers, true, lists), else as text."""
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"{text!r}: expected KEY=VALUE")
    try:
        return key, json.loads(value)
    except ValueError:
        return key, value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("directory", metavar="DIR", help="directory of .mcap recordings with ground truth")
    parser.add_argument("--detector", default=DEFAULT_DETECTOR, metavar="MODULE:CLASS",
                        help=f"detector class, made with the --option arguments (default {DEFAULT_DETECTOR})")
    parser.add_argument("--option", type=_option, action="append", default=[], metavar="KEY=VALUE",
                        help="keyword argument of the detector class (repeatable)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="score N recordings at a time in worker processes (0: one per core; "
                             "default 1: in this process)")
    add_scheduler_option(parser)
    parser.add_argument("--ros-detector", metavar="COMMAND",
                        help="score this ROS node instead: a command line that starts it; each recording is "
                             "replayed into it over DDS (in the current ROS_DOMAIN_ID)")
    parser.add_argument("--rate", type=float, default=1.0, metavar="R",
                        help="replay speed factor for --ros-detector, (0, 100] (default 1: real time)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--plot", type=Path, metavar="FILE.png",
                        help="draw the ROC curves: the detector's score per grade, and per indicator for each grade")


def run(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from gear_monitor.scoring.detectors import load_detector
    from gear_monitor.scoring.scorer import report_text, score_suite, score_suite_parallel

    if not Path(options.directory).is_dir():
        raise ParameterError("DIR", options.directory, "an existing directory")
    jobs = require_int("--jobs", options.jobs, 0)
    rate = require_range("--rate", options.rate, 0.0, 100.0, low_open=True)
    if options.ros_detector is not None and (options.option or jobs != 1 or options.scheduler
                                             or options.detector != DEFAULT_DETECTOR):
        raise ParameterError("--ros-detector", options.ros_detector,
                             "alone: --detector, --option, --jobs and --scheduler are for in-process detectors")
    if options.plot:
        check_output_path("--plot", options.plot)
        require_matplotlib()
    if options.ros_detector is not None:
        from gear_monitor.cli.ros_scoring import score_over_ros
        result = score_over_ros(options.directory, options.ros_detector, rate=rate)
    elif jobs == 1 and options.scheduler is None:
        result = score_suite(options.directory, load_detector(options.detector, dict(options.option)))
    else:
        result = score_suite_parallel(options.directory, options.detector, dict(options.option),
                                      jobs=jobs or None, scheduler=options.scheduler)
    summary = result.as_dict()
    summary["detector"] = options.ros_detector or options.detector
    summary["options"] = dict(options.option)
    if options.json:
        print(json.dumps(summary, indent=2))
    else:
        print(report_text(summary, options.ros_detector or options.detector.rpartition(":")[2]))
    if options.plot:
        save_figure(_roc_figure(result), options.plot, options.json)
    return 0


def _roc_figure(result):
    """One panel of the detector's score by grade, then one per grade by indicator."""
    import matplotlib.pyplot as plt

    grades = result.grades_mm
    columns = min(3, len(grades) + 1)
    rows = -(-(len(grades) + 1) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.6 * columns, 4.2 * rows), squeeze=False)
    panels = list(axes.flat)
    result.plot(panels[0])
    for ax, grade in zip(panels[1:], grades):
        result.plot(ax, grade_mm=grade)
    for ax in panels[len(grades) + 1:]:
        ax.set_axis_off()
    return fig


COMMAND = Command(HELP, add_arguments, run, EPILOG, DESCRIPTION)
