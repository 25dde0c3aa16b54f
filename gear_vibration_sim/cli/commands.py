"""What ``gear-sim`` and ``gear-monitor`` share: a table of commands, their parser, one error style.

A command is a :class:`Command`: a function adding its options to its subparser (light modules
only, so that ``--help`` starts in a fraction of a second) and one running it, which imports what
the command needs (numpy, the engine, rclpy, mcap) when it runs. Errors print one line,
``<program> <command>: error: <message>``, and exit with 2, as argparse does for bad options.
"""

from __future__ import annotations

import argparse
import errno
import re
import sys
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

from gear_vibration_sim.bag.format import COMPRESSION_CHOICES
from gear_vibration_sim.errors import GearSimError

from .ros_args import remove_ros_args

#: ``run(options, argv) -> exit status``; ``argv`` is the whole command line, program name and
#: ROS arguments included (what ``rclpy.init`` takes).
Run = Callable[[argparse.Namespace, Sequence[str]], int]

#: Exit status of a refused command line or setting (argparse's).
USAGE_ERROR = 2
#: errno values of a write that found no room.
_DISK_FULL = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})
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


#: What a negative number looks like on the command line. argparse's own pattern knows only
#: ``-1`` and ``-1.5``, so ``--crack-depth-mm -inf`` or ``-1e-3`` read as an option and gave
#: "expected one argument" instead of the value's range error.
_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$",
                              re.IGNORECASE)


def accept_negative_numbers(parser: argparse.ArgumentParser) -> None:
    """Let ``parser`` take ``-inf``, ``-nan`` and ``-1e-3`` as values (so that the range check,
    not the parser, reports them); none of the project's options looks like a number."""
    parser._negative_number_matcher = _NEGATIVE_NUMBER


def add_compression_option(parser: argparse.ArgumentParser, default: str | None = "none") -> None:
    """``--compression``, the chunk compression of the MCAP file a command writes
    (``bag.format.COMPRESSION_CHOICES``)."""
    parser.add_argument("--compression", choices=tuple(COMPRESSION_CHOICES), default=default,
                        help="chunk compression of the MCAP file (default none: noisy samples barely "
                             "compress; zstd saves about a fifth of the disk for as much CPU as simulating)")


def add_scheduler_option(parser: argparse.ArgumentParser) -> None:
    """``--scheduler``: run a command's tasks on a Dask cluster (``gear_vibration_sim.parallel``)."""
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="address of a Dask scheduler (tcp://HOST:8786) whose workers do the work instead of "
                             "local processes; they must see the same paths (pip install "
                             "'gear_vibration_sim[cluster]')")


class ProgramParser(argparse.ArgumentParser):
    """A program's parser; :attr:`command_parsers` holds the subparser of each command.

    A refused command line is one line, as every other error is (argparse would print the
    usage, many lines, above it): the usage is one ``--help`` away."""

    command_parsers: dict[str, argparse.ArgumentParser]

    def error(self, message: str):
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class _ProgramHelp(argparse.RawDescriptionHelpFormatter):
    """Help that keeps its line breaks and puts each command's name and help on one line
    (argparse measures the command names one indentation level short)."""

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        if isinstance(action, argparse._SubParsersAction) and action.choices:
            longest = max(len(name) for name in action.choices)
            self._action_max_length = max(self._action_max_length,
                                          longest + self._current_indent + 2 * self._indent_increment)


def build_parser(prog: str, description: str, commands: Mapping[str, Command],
                 epilog: str = "") -> ProgramParser:
    """The program's parser, one subparser per command (help texts keep their line breaks)."""
    parser = ProgramParser(prog=prog, description=description, epilog=epilog,
                           formatter_class=_ProgramHelp)
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                       title="commands")
    parser.command_parsers = {}
    for name, command in commands.items():
        sub = subparsers.add_parser(name, help=command.help,
                                    description=command.description or command.help,
                                    epilog=command.epilog,
                                    formatter_class=argparse.RawDescriptionHelpFormatter)
        command.add_arguments(sub)
        accept_negative_numbers(sub)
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
    return _run(f"{prog} {options.command}", command, options, argv)


#: Usage line of a node's command line, which has no options of its own.
NODE_USAGE = "%(prog)s [-h] [--ros-args ...]"


def parse_node_command_line(prog: str, argv: Sequence[str], description: str, epilog: str) -> None:
    """Parse a node executable's command line (without the program name) before ``rclpy.init``:
    print the help and exit on ``--help``; exit with 2 on an argument outside ``--ros-args``
    (``-p x:=1`` without ``--ros-args`` would otherwise be ignored without a word)."""
    parser = argparse.ArgumentParser(prog=prog, usage=NODE_USAGE, description=description,
                                     epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.parse_args(remove_ros_args(argv))


def run_single_command(prog: str, command: Command, argv: Sequence[str] | None = None) -> int:
    """A program of one command (a node executable such as ``ros2 run gear_monitor record``):
    its options, ``--help``, ROS arguments and errors as :func:`run_command_line` treats them."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = ProgramParser(prog=prog, description=command.description or command.help,
                           epilog=command.epilog,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    command.add_arguments(parser)
    accept_negative_numbers(parser)
    options = parser.parse_args(remove_ros_args(argv))
    return _run(prog, command, options, argv)


def _run(label: str, command: Command, options: argparse.Namespace, argv: Sequence[str]) -> int:
    """Run ``command``; a project error is one line ``<label>: error: ...`` and exit status 2."""
    try:
        return command.run(options, [label.split()[0], *argv])
    except GearSimError as error:
        print(f"{label}: error: {error}", file=sys.stderr)
        return USAGE_ERROR
    except OSError as error:
        # A named output is written whole or not at all (output_files), and says so; another
        # write can meet a full disk too, e.g. numba saving a kernel it has just compiled.
        if error.errno not in _DISK_FULL:
            raise
        print(f"{label}: error: cannot write {error.filename or 'a file'}: {error.strerror} "
              "(the disk is full or a file size limit is reached)", file=sys.stderr)
        return USAGE_ERROR
    except KeyboardInterrupt:
        # Ctrl-C before a command installs its own handling (while rclpy, numba... import):
        # a node stops as it would a second later (exit 0), any other command is interrupted.
        if command.ros_args:
            return 0
        print(f"{label}: interrupted", file=sys.stderr)
        return INTERRUPTED
