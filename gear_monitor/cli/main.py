"""Command line: ``gear-monitor <command> [options] [--ros-args ...]``.

Commands
--------
record
    Record topics to an MCAP file (:mod:`gear_monitor.cli.record`).
replay
    Republish a recording with its timing (:mod:`gear_monitor.cli.replay`).
info
    Topics, types, message counts and time span of a recording (``--recover`` for a file whose
    recorder was killed).
monitor, analyze, baseline, fig13
    The crack monitor node, its offline analysis of a recording, a baseline file from a healthy
    recording, and the paper's Fig. 13 (:mod:`gear_monitor.cli.monitor`).
score
    A detector scored against the ground truth of simulated recordings (:mod:`gear_monitor.cli.score`).
dashboard
    The live web dashboard (:mod:`gear_monitor.nodes.dashboard_node`).
demo
    Simulator, monitor and recorder together, with a crack-growth scenario
    (:mod:`gear_monitor.cli.demo`).

A command is one :class:`~gear_vibration_sim.cli.commands.Command` entry of :data:`COMMANDS`: a
function adding its options to its subparser (light modules only: ``--help`` imports neither
numpy nor rclpy nor mcap) and one running it, which imports the node or the analysis it needs,
with the parsed options and the full command line (for ``rclpy.init``, which takes the
``--ros-args`` part).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from gear_vibration_sim.cli.commands import Command, run_command_line
from gear_vibration_sim.cli.commands import build_parser as build_program_parser

from . import dashboard, demo, monitor, record, replay, score

PROG = "gear-monitor"
DESCRIPTION = """\
Crack monitor for the gear vibration simulator: the monitor node, offline analysis of a
recording, and MCAP recording and replay of the ROS 2 topics."""
EPILOG = """\
'gear-monitor COMMAND --help' shows a command's options and examples.

examples:
  gear-monitor demo --gearboxes 2 --duration-s 30
  gear-monitor analyze run.mcap --baseline healthy.mcap --plot z.png"""


def _add_info_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE.mcap", help="recording to describe")
    parser.add_argument("--recover", action="store_true",
                        help="read a file without summary/footer (recorder killed) up to its "
                             "first incomplete chunk")


def _run_info(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from gear_vibration_sim.bag.errors import BagTruncatedError
    from gear_vibration_sim.bag.reader import BagReader
    try:
        reader = BagReader(options.file, recover=options.recover)
    except BagTruncatedError as error:
        raise BagTruncatedError(f"{error} (command line: --recover)",
                                error.readable_bytes) from None
    with reader:
        print(f"file:      {reader.path}")
        if reader.damaged_at is not None:
            print(f"recovered: readable records end at byte {reader.damaged_at} "
                  f"of {reader.path.stat().st_size}")
        print(f"messages:  {reader.message_count}")
        print(f"duration:  {reader.duration_ns / 1e9:.3f} s")
        print(f"start/end: {reader.start_time_ns} / {reader.end_time_ns} ns")
        width = max((len(name) for name in reader.topics), default=0)
        for name, topic in sorted(reader.topics.items()):
            print(f"  {name:<{width}}  {topic.type_name}  {topic.message_count}")
    return 0


COMMANDS: dict[str, Command] = {
    "record": record.COMMAND,
    "replay": replay.COMMAND,
    "info": Command("topics, counts and time span of a recording", _add_info_arguments, _run_info,
                    epilog="examples:\n  gear-monitor info run.mcap\n"
                           "  gear-monitor info --recover killed.mcap"),
    "demo": demo.COMMAND,
    **monitor.COMMANDS,
    "score": score.COMMAND,
    "dashboard": Command("the live web dashboard of every gearbox found",
                         dashboard.add_arguments, dashboard.run,
                         epilog="examples:\n  gear-monitor dashboard\n"
                                "  gear-monitor dashboard --port 9000 --use-sim-time",
                         ros_args=True),
}


def build_parser() -> argparse.ArgumentParser:
    """The ``gear-monitor`` argument parser, one subparser per :data:`COMMANDS` entry."""
    return build_program_parser(PROG, DESCRIPTION, COMMANDS, EPILOG)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``gear-monitor``; returns the exit status."""
    return run_command_line(PROG, build_parser(), COMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
