"""``gear-monitor record`` and ``ros2 run gear_monitor record``: the recorder node's command line.

Light: the node (:mod:`gear_monitor.nodes.recorder`, rclpy and mcap) is imported when it runs.
"""

from __future__ import annotations

if __name__ == "__main__":      # run as a program: a Ctrl-C during the imports below exits 0
    from gear_vibration_sim.shutdown import exit_quietly_on_signals
    exit_quietly_on_signals()

import argparse
from typing import Sequence

from gear_monitor.nodes.defaults import RECORDER_QUEUE_DEPTH
from gear_vibration_sim.bag.format import DEFAULT_CHUNK_SIZE
from gear_vibration_sim.cli.commands import Command, add_compression_option, run_single_command
from gear_vibration_sim.cli.ros_args import ROS_ARGS_USAGE
from gear_vibration_sim.shutdown import stop_on_signals

HELP = "record topics to an MCAP file (rosbag2-compatible)"
EPILOG = f"""\
{ROS_ARGS_USAGE}

examples:
  gear-monitor record -o run.mcap --topics /gearbox1/vibration/block /diagnostics
  ros2 run gear_monitor record --max-duration 60 --ros-args -r __ns:=/gearbox1"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The recorder's command-line options (``gear-monitor record`` and the ``record`` executable)."""
    parser.add_argument("-o", "--output", metavar="FILE",
                        help="MCAP file, or a directory for the default name "
                             "(default: recording_<UTC time>.mcap here)")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC",
                        help="topics to record (default: every topic of the node's namespace "
                             "plus /diagnostics, without /rosout and /parameter_events)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing file")
    parser.add_argument("--max-bytes", type=int, metavar="N",
                        help="split into FILE_0.mcap, FILE_1.mcap... of at most N bytes")
    parser.add_argument("--max-duration", type=float, metavar="S",
                        help="split into files of at most S seconds")
    parser.add_argument("--chunk-size", type=int, metavar="BYTES",
                        help=f"uncompressed bytes per chunk, the most a killed recorder loses "
                             f"(default {DEFAULT_CHUNK_SIZE})")
    add_compression_option(parser, default=None)      # None: the node's parameter decides
    parser.add_argument("--queue-depth", type=int, metavar="N",
                        help=f"subscription history depth (default {RECORDER_QUEUE_DEPTH})")



def run(options: argparse.Namespace, argv: Sequence[str]) -> int:
    """Record until SIGINT or SIGTERM (:func:`gear_monitor.nodes.recorder.run`)."""
    with stop_on_signals() as stopped:  # Ctrl-C while rclpy imports: exit 0
        from gear_monitor.nodes import recorder
    return 0 if stopped else recorder.run(options, argv)


COMMAND = Command(HELP, add_arguments, run, EPILOG, ros_args=True)


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run gear_monitor record [options] [--ros-args ...]``."""
    return run_single_command("record", COMMAND, args)


if __name__ == "__main__":
    from gear_vibration_sim.shutdown import end_process
    end_process(main())
