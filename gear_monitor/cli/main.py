"""Command line: ``gear-monitor <command> [options] [--ros-args ...]``.

Commands
--------
record
    Record topics to an MCAP file (:mod:`gear_monitor.recorder`).
replay
    Republish a recording with its timing (:mod:`gear_monitor.player`).
info
    Topics, types, message counts and time span of a recording (``--recover`` for a file whose
    recorder was killed).
monitor, analyze, baseline, fig13
    The crack monitor node, its offline analysis of a recording, a baseline file from a healthy
    recording, and the paper's Fig. 13 (:mod:`gear_monitor.monitor_cli`).
dashboard
    The live web dashboard (:mod:`gear_monitor.nodes.dashboard_node`).
demo
    Simulator, monitor and recorder together, with a crack-growth scenario
    (:mod:`gear_monitor.launcher`).

A command is one :class:`Command` entry of :data:`COMMANDS`: a function adding its options to
its subparser and one running it with the parsed options and the full command line (for
``rclpy.init``, which takes the ``--ros-args`` part).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from typing import Callable, Sequence

from rclpy.utilities import remove_ros_args

from gear_monitor.nodes import player, recorder
from gear_vibration_sim.bag.errors import BagTruncatedError
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.errors import GearSimError

from . import dashboard as dashboard_cli
from . import demo as launcher
from . import monitor as monitor_cli

PROG = "gear-monitor"


@dataclass(frozen=True)
class Command:
    """One subcommand.

    Parameters
    ----------
    help : str
        One line for ``gear-monitor --help``.
    add_arguments : callable
        Adds the command's options to its subparser.
    run : callable
        ``run(options, argv) -> exit status``; ``argv`` is the whole command line, ROS
        arguments included.
    """

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, Sequence[str]], int]


def _add_info_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE.mcap")
    parser.add_argument("--recover", action="store_true",
                        help="read a file without summary/footer (recorder killed) up to its "
                             "first incomplete chunk")


def _run_info(options: argparse.Namespace, argv: Sequence[str]) -> int:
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
    "record": Command("record topics to an MCAP file (rosbag2-compatible)",
                      recorder.add_arguments, recorder.run),
    "replay": Command("republish a recording with its recorded timing",
                      player.add_arguments, player.run),
    "info": Command("topics, counts and time span of a recording",
                    _add_info_arguments, _run_info),
    "dashboard": Command("the live web dashboard of every gearbox found (http://127.0.0.1:8765/)",
                         dashboard_cli.add_arguments, dashboard_cli.run),
    "demo": Command("simulator, monitor and recorder together, with a crack-growth scenario",
                    launcher.add_arguments, lambda options, argv: launcher.run(options)),
}
COMMANDS.update({name: Command(*spec) for name, spec in monitor_cli.SUBCOMMANDS.items()})


def build_parser() -> argparse.ArgumentParser:
    """The ``gear-monitor`` argument parser, one subparser per :data:`COMMANDS` entry."""
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, command in COMMANDS.items():
        sub = subparsers.add_parser(name, help=command.help, description=command.help)
        command.add_arguments(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``gear-monitor``; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    options = build_parser().parse_args(remove_ros_args(argv))
    try:
        return COMMANDS[options.command].run(options, [PROG, *argv])
    except GearSimError as error:
        print(f"{PROG} {options.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
