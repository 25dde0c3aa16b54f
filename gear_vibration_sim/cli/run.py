"""``gear-sim run``: the simulator node, started the way ``ros2 run gear_vibration_sim sim`` starts it.

The command line is the node's: no options of its own, ROS arguments after ``--ros-args``
(namespace, parameters, parameter files). The help texts here are also those of
``python -m gear_vibration_sim.cli.run --help`` and ``ros2 run gear_vibration_sim sim
--help``, which print them instead of starting the node (:func:`parse_node_command_line`).
"""

from __future__ import annotations

if __name__ == "__main__":      # run as a program: a Ctrl-C during the imports below exits 0
    from gear_vibration_sim.shutdown import exit_quietly_on_signals
    exit_quietly_on_signals()

import argparse
import sys
from typing import Sequence

from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_NOISE_STD,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    MAX_FLEET_GEARBOXES,
    MAX_SAMPLE_RATE_HZ,
    MAX_SPEED_RPM,
    MAX_TORQUE_NM,
    MIN_SAMPLE_RATE_HZ,
    MIN_SPEED_RPM,
    samples_per_block,
)
from gear_vibration_sim.shutdown import stop_on_signals

from . import commands
from .fleet import add_fleet_arguments, fleet_numbers
from .ros_args import ROS_ARGS_USAGE, check_ros_args

PROG = "gear-sim run"
HELP = "start the ROS 2 simulator node, publishing the vibration in real time"
DESCRIPTION = (
    "The ROS 2 node 'sim': the 6-DOF model run in real time, publishing <ns>/vibration/sensors\n"
    f"(the accelerometers and the shaft angle, {1.0 / DEFAULT_BLOCK_DURATION_S:g} blocks/s of "
    f"{samples_per_block(DEFAULT_SAMPLE_RATE_HZ)} samples by default),\n"
    "and while subscribed <ns>/vibration/block (every channel) and the per-revolution levels on\n"
    "<ns>/dashboard/levels/*; <ns>/tach, /diagnostics and its true state on <ns>/sim/truth.\n"
    "Ctrl-C or SIGTERM stop it (exit 0); a bad start-up parameter stops it with one line (exit 2).")

#: The node's parameters in brief; the full table is docs/ros_interface.md. The defaults not
#: taken from numerics.limits are checked against a running node by tests/test_cli_run.py.
PARAMETERS = f"""\
parameters (-p NAME:=VALUE; the full table: docs/ros_interface.md):
  changeable at run time (ros2 param set /sim speed_rpm 3000.0):
    speed_rpm          pinion speed, rpm, [{MIN_SPEED_RPM:g}, {MAX_SPEED_RPM:g}] (default {DEFAULT_SPEED_RPM!r})
    torque_Nm          pinion torque, N m, [0, {MAX_TORQUE_NM:g}], ramped (default {DEFAULT_TORQUE_NM!r})
    noise_std          measurement noise, fraction of the healthy RMS (default {DEFAULT_NOISE_STD!r})
    crack_depth_mm     root crack depth, mm (default 0.0 = healthy)
    crack_angle_deg    crack angle to the tooth centre line, deg, (0, 90] (default 50.0)
    cracked_tooth      index of the cracked pinion tooth (default 0)
    crack_schedule_times_s, crack_schedule_depths_mm, crack_schedule_angles_deg
                       crack growth: from each simulated time (s) on, that depth and angle
  fixed for the run:
    sample_rate_hz     output sample rate, Hz, [{MIN_SAMPLE_RATE_HZ:g}, {MAX_SAMPLE_RATE_HZ:g}] \
(default {DEFAULT_SAMPLE_RATE_HZ!r})
    block_duration_s   duration of one vibration/block message, s (default {DEFAULT_BLOCK_DURATION_S!r})
    seed               noise seed (default -1 = random, logged)
    gear_config        gear-pair YAML (default "" = the paper's Table 2)
    gearbox_name       frame_id and diagnostics name (default: the namespace, or gearbox)"""

EXAMPLES = """\
examples:
  gear-sim run --ros-args -r __ns:=/gearbox1 -p speed_rpm:=3000.0
  ros2 run gear_vibration_sim sim --ros-args --params-file config/sim.yaml -p seed:=7
  gear-sim run --gearboxes 4 --ros-args -p seed:=7     # /gearbox1 .. /gearbox4, seeds 8 .. 11"""

EPILOG = f"{PARAMETERS}\n\n{ROS_ARGS_USAGE}\n\n{EXAMPLES}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``gear-sim run``'s options of its own, ``--gearboxes`` and ``--first-gearbox``; the rest
    are ROS arguments."""
    parser.usage = "%(prog)s [-h] [--gearboxes N [--first-gearbox K]] [--ros-args ...]"
    add_fleet_arguments(
        parser, f"host N simulators in this process, 1 to {MAX_FLEET_GEARBOXES}: one node per "
                "gearbox in one executor, gearbox k in namespace /gearboxK (its name gearboxK), "
                "with seed + k when -p seed:= is given (each its own random seed otherwise); the "
                "ROS parameters apply to all, a --params-file section /gearboxK/sim: to one "
                "(default: one node, in the namespace of -r __ns:=)")


def parse_node_command_line(prog: str, argv: Sequence[str]) -> None:
    """The node executable's ``--help`` and argument check (see
    :func:`gear_vibration_sim.cli.commands.parse_node_command_line`)."""
    commands.parse_node_command_line(prog, argv, DESCRIPTION, EPILOG)


def run(options: argparse.Namespace, argv: Sequence[str]) -> int:
    """Spin the node (or ``--gearboxes`` nodes) until Ctrl-C or SIGTERM; ``argv`` goes to
    ``rclpy.init``."""
    numbers = fleet_numbers(options, argv)
    check_ros_args(argv)
    with stop_on_signals() as stopped:
        from gear_vibration_sim.messages.topics import fleet_namespace
        from gear_vibration_sim.nodes.runner import create_all, spin_node, spin_nodes
        from gear_vibration_sim.nodes.sim_node import SimNode
    if stopped:
        return 0
    if numbers is None:
        return spin_node(SimNode, PROG, argv)
    makers = [lambda k=k: SimNode(namespace=fleet_namespace(k), seed_offset=k) for k in numbers]
    return spin_nodes(lambda: create_all(makers), PROG, argv)


COMMAND = commands.Command(HELP, add_arguments, run, EPILOG, DESCRIPTION, ros_args=True)


def main(args: Sequence[str] | None = None) -> int:
    """Run the node until Ctrl-C or SIGTERM; returns the exit status (0, or 2 on a bad setting).

    ``args`` is the command line after the program name (default ``sys.argv[1:]``): ROS
    arguments only; ``--help`` prints the parameters instead of starting the node. This is
    ``ros2 run gear_vibration_sim sim`` and ``python -m gear_vibration_sim.cli.run``.
    """
    argv = list(sys.argv[1:] if args is None else args)
    parse_node_command_line("sim", argv)
    with stop_on_signals() as stopped:
        from gear_vibration_sim.nodes.runner import spin_node
        from gear_vibration_sim.nodes.sim_node import NODE_NAME, SimNode
    if stopped:
        return 0
    return spin_node(SimNode, NODE_NAME, [NODE_NAME, *argv])


if __name__ == "__main__":
    from gear_vibration_sim.shutdown import end_process
    end_process(main())
