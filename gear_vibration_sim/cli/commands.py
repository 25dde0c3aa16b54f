"""What ``gear-sim`` and ``gear-monitor`` share: a table of commands, their parser, one error style.

A command is a :class:`Command`: a function adding its options to its subparser (light modules
only, so that ``--help`` starts in a fraction of a second) and one running it, which imports what
the command needs (numpy, the engine, rclpy, mcap) when it runs. Errors print one line,
``<program> <command>: error: <message>``, and exit with 2, as argparse does for bad options.
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from dataclasses import dataclass
from typing import Callable, Iterator, Mapping, Sequence

from gear_vibration_sim.errors import GearSimError

from .ros_args import remove_ros_args

#: ``run(options, argv) -> exit status``; ``argv`` is the whole command line, program name and
#: ROS arguments included (what ``rclpy.init`` takes).
Run = Callable[[argparse.Namespace, Sequence[str]], int]

#: Exit status of a refused command line or setting (argparse's).
USAGE_ERROR = 2
#: Exit status of a command (not a node) stopped by Ctrl-C, as the shell reports SIGINT.
INTERRUPTED = 130


@dataclass(frozen=True)
class Command:
    """One subcommand.

    Parameters
    ----------
    help : str
        One line for ``<program> --help``, also the start of the command's own help.
    add_arguments : callable
        Adds the command's options to its subparser; imports light modules only.
    run : callable
        See :data:`Run`.
    epilog : str
        End of the command's help: one or two examples, and for a node the ``--ros-args`` usage.
    description : str
        Help text between usage and options (default: ``help``).
    ros_args : bool
        Whether the command starts a ROS node and so takes ``--ros-args ...``.
    """

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Run
    epilog: str = ""
    description: str = ""
    ros_args: bool = False


class ProgramParser(argparse.ArgumentParser):
    """A program's parser; :attr:`command_parsers` holds the subparser of each command."""

    command_parsers: dict[str, argparse.ArgumentParser]


def build_parser(prog: str, description: str, commands: Mapping[str, Command],
                 epilog: str = "") -> ProgramParser:
    """The program's parser, one subparser per command (help texts keep their line breaks)."""
    parser = ProgramParser(prog=prog, description=description, epilog=epilog,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                       title="commands")
    parser.command_parsers = {}
    for name, command in commands.items():
        sub = subparsers.add_parser(name, help=command.help,
                                    description=command.description or command.help,
                                    epilog=command.epilog,
                                    formatter_class=argparse.RawDescriptionHelpFormatter)
        command.add_arguments(sub)
        parser.command_parsers[name] = sub
    return parser


def run_command_line(prog: str, parser: ProgramParser, commands: Mapping[str, Command],
                     argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) and run its command; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    own = remove_ros_args(argv)
    options, unknown = parser.parse_known_args(own)
    command, command_parser = commands[options.command], parser.command_parsers[options.command]
    if unknown:
        hint = " (ROS arguments go after --ros-args)" if command.ros_args else ""
        command_parser.error(f"unrecognized arguments: {' '.join(unknown)}{hint}")
    if len(own) != len(argv) and not command.ros_args:
        command_parser.error("--ros-args: this command starts no ROS node (those that do: "
                             + ", ".join(name for name, c in commands.items() if c.ros_args) + ")")
    try:
        return command.run(options, [prog, *argv])
    except GearSimError as error:
        print(f"{prog} {options.command}: error: {error}", file=sys.stderr)
        return USAGE_ERROR
    except KeyboardInterrupt:
        # Ctrl-C before a command installs its own handling (while rclpy, numba... import):
        # a node stops as it would a second later (exit 0), any other command is interrupted.
        if command.ros_args:
            return 0
        print(f"{prog} {options.command}: interrupted", file=sys.stderr)
        return INTERRUPTED


@contextlib.contextmanager
def signals_deferred() -> Iterator[list[bool]]:
    """Within the block, SIGINT and SIGTERM append to the yielded list instead of stopping the
    process; the previous handlers are restored on exit.

    For the imports before a node starts (rclpy, numba: seconds on a first run): a Ctrl-C there
    would raise ``KeyboardInterrupt`` in the middle of an import, or turn it into an
    ``ImportError`` of a compiled module. A node started with the flag set returns 0 instead, as
    it would a moment later.
    """
    stop: list[bool] = []
    previous = {sig: signal.signal(sig, lambda *_: stop.append(True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


#: Usage line of a node's command line, which has no options of its own.
NODE_USAGE = "%(prog)s [-h] [--ros-args ...]"


def parse_node_command_line(prog: str, argv: Sequence[str], description: str, epilog: str) -> None:
    """Parse a node executable's command line (without the program name) before ``rclpy.init``:
    print the help and exit on ``--help``; exit with 2 on an argument outside ``--ros-args``
    (``-p x:=1`` without ``--ros-args`` would otherwise be ignored without a word)."""
    parser = argparse.ArgumentParser(prog=prog, usage=NODE_USAGE, description=description,
                                     epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(remove_ros_args(argv))
