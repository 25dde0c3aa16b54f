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

if __name__ == "__main__":      # run as a program: a Ctrl-C during the imports below exits 0
    from gear_vibration_sim.shutdown import exit_quietly_on_signals
    exit_quietly_on_signals()

import argparse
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


def _utc(ns: int) -> str:
    """A log time (ns since the epoch) as ISO 8601 UTC with milliseconds."""
    import datetime
    moment = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.timezone.utc)
    return moment.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _size(n_bytes: int) -> str:
    return f"{n_bytes / 1e6:.1f} MB" if n_bytes >= 100_000 else f"{n_bytes} bytes"


def _run_info(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from gear_vibration_sim.bag.errors import BagTruncatedError
    from gear_vibration_sim.bag.reader import BagReader
    from gear_vibration_sim.messages.topics import BLOCK_TOPIC, SENSOR_TOPIC
    try:
        reader = BagReader(options.file, recover=options.recover)
    except BagTruncatedError as error:
        raise error.on_command_line() from None
    with reader:
        size = reader.path.stat().st_size
        print(f"file:      {reader.path} ({_size(size)})")
        if reader.damaged_at is not None:
            print(f"recovered: readable records end at byte {reader.damaged_at} of {size}")
        print(f"messages:  {reader.message_count} on {len(reader.topics)} topics")
        if reader.message_count == 0:
            return 0
        duration_s = reader.duration_ns / 1e9
        print(f"start:     {_utc(reader.start_time_ns)}")
        print(f"end:       {_utc(reader.end_time_ns)}")
        print(f"duration:  {duration_s:.3f} s (receive times of the first and last message)")
        # Each topic's own span (a topic that starts late, such as the blocks while the
        # simulator compiles, has its rate over the time it was published).
        spans: dict[str, list[int]] = {}
        for message in reader.messages(deserialize=False):
            span = spans.setdefault(message.topic, [message.log_time_ns, message.log_time_ns])
            span[0], span[1] = min(span[0], message.log_time_ns), max(span[1], message.log_time_ns)
        blocks = [spans[name][0] for name in spans if name.endswith((BLOCK_TOPIC, SENSOR_TOPIC))]
        if blocks and (lead_s := (min(blocks) - reader.start_time_ns) / 1e9) >= 1.0:
            print(f"           of which {lead_s:.1f} s before the first block (the nodes "
                  f"starting; the simulator compiles its kernels on a first run), "
                  f"{(reader.end_time_ns - min(blocks)) / 1e9:.1f} s of stream")
        width = max((len(name) for name in reader.topics), default=0)
        type_width = max((len(topic.type_name) for topic in reader.topics.values()), default=0)
        print(f"  {'topic':<{width}}  {'type':<{type_width}}  {'messages':>8}  rate (over the "
              f"topic's own span)")
        for name, topic in sorted(reader.topics.items()):
            first, last = spans.get(name, (0, 0))
            rate = (f"{(topic.message_count - 1) / ((last - first) / 1e9):.1f} Hz over "
                    f"{(last - first) / 1e9:.1f} s" if last > first else "-")
            print(f"  {name:<{width}}  {topic.type_name:<{type_width}}  "
                  f"{topic.message_count:>8}  {rate}")
    return 0


COMMANDS: dict[str, Command] = {
    "record": record.COMMAND,
    "replay": replay.COMMAND,
    "info": Command("topics, counts, rates, size and UTC time span of a recording",
                    _add_info_arguments, _run_info,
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
    from gear_vibration_sim.shutdown import end_process
    end_process(main())
