"""``gear-monitor replay`` and ``ros2 run gear_monitor replay``: the player node's command line.

Light: the node (:mod:`gear_monitor.nodes.player`, rclpy and mcap) is imported when it runs.
"""

from __future__ import annotations

if __name__ == "__main__":      # run as a program: a Ctrl-C during the imports below exits 0
    from gear_vibration_sim.shutdown import exit_quietly_on_signals
    exit_quietly_on_signals()

import argparse
from typing import Sequence

from gear_monitor.nodes.defaults import PLAYER_CLOCK_HZ, PLAYER_DELAY_S, PLAYER_QUEUE_DEPTH
from gear_vibration_sim.cli.commands import Command, run_single_command
from gear_vibration_sim.cli.ros_args import ROS_ARGS_USAGE
from gear_vibration_sim.shutdown import stop_on_signals

HELP = "republish a recording with its recorded timing"
EPILOG = f"""\
{ROS_ARGS_USAGE}

examples:
  gear-monitor replay run.mcap --rate 2 --loop
  gear-monitor replay run_0.mcap run_1.mcap --clock --ros-args -r /gearbox1/tach:=/tach"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The player's command-line options (``gear-monitor replay`` and the ``replay`` executable)."""
    parser.add_argument("files", nargs="+", metavar="FILE.mcap",
                        help="recording(s); split parts are merged by log time")
    parser.add_argument("--rate", type=float, help="speed factor (default 1)")
    parser.add_argument("--loop", action="store_true", help="start again at the end")
    parser.add_argument("--start-offset", type=float, metavar="S",
                        help="skip the first S seconds of the recording")
    parser.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics (default: all but /rosout and /parameter_events)")
    parser.add_argument("--clock", type=float, nargs="?", const=PLAYER_CLOCK_HZ, metavar="HZ",
                        help=f"publish /clock at HZ (default {PLAYER_CLOCK_HZ:g}) and at every "
                             f"message, for use_sim_time nodes")
    parser.add_argument("--recover", action="store_true",
                        help="play what a killed recorder left (file without summary/footer)")
    parser.add_argument("--delay", type=float, metavar="S",
                        help=f"wait S seconds for subscribers before the first message "
                             f"(default {PLAYER_DELAY_S:g})")
    parser.add_argument("--wait-for-subscribers", type=int, metavar="N",
                        help="before playing, wait until every played topic has N subscribers")
    parser.add_argument("--queue-depth", type=int, metavar="N",
                        help=f"publisher history depth (default {PLAYER_QUEUE_DEPTH})")
    parser.add_argument("--progress", action="store_true",
                        help="show progress on stderr even if it is not a terminal")



def run(options: argparse.Namespace, argv: Sequence[str]) -> int:
    """Play the recording (:func:`gear_monitor.nodes.player.run`)."""
    with stop_on_signals() as stopped:  # Ctrl-C while rclpy imports: exit 0
        from gear_monitor.nodes import player
    return 0 if stopped else player.run(options, argv)


COMMAND = Command(HELP, add_arguments, run, EPILOG, ros_args=True)


def main(args: Sequence[str] | None = None) -> int:
    """``ros2 run gear_monitor replay FILE.mcap [options] [--ros-args ...]``."""
    return run_single_command("replay", COMMAND, args)


if __name__ == "__main__":
    from gear_vibration_sim.shutdown import end_process
    end_process(main())
