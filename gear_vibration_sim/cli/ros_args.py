"""ROS arguments on a command line, separated without importing rclpy.

``--ros-args`` opens a section of ROS arguments (``-r``, ``-p``, ``--params-file``,
``--log-level`` ...), closed by ``--`` or the end of the line; a line may hold several sections.
This is rcl's rule (``rcl_remove_ros_arguments``). The programs' own options are parsed from the
rest, so that ``--help`` never needs rclpy (half a second of imports); whether the ROS arguments
themselves are valid is for ``rclpy.init`` to say, when a command starts a node.
"""

from __future__ import annotations

from typing import Sequence

from gear_vibration_sim.errors import GearSimError

ROS_ARGS = "--ros-args"
END_OF_ROS_ARGS = "--"

#: For the help texts: how ROS arguments are written after a program's own options.
ROS_ARGS_USAGE = """\
ROS arguments, after the options, as for ros2 run:
  --ros-args -r __ns:=/gearbox1      namespace (the gearbox name defaults to it)
             -p NAME:=VALUE          a parameter (doubles need a decimal point: 3000.0)
             --params-file FILE.yaml parameters from a file
             --log-level debug       logging level"""


def remove_ros_args(argv: Sequence[str]) -> list[str]:
    """The command line without its ROS arguments, as ``rclpy.utilities.remove_ros_args`` gives it.

    Parameters
    ----------
    argv : sequence of str
        The command line (with or without the program name, which is kept as it is).

    Returns
    -------
    list of str
        ``argv`` without the ``--ros-args`` sections and their closing ``--``.
    """
    return _split(argv)[0]


def _split(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the arguments outside the ``--ros-args`` sections, those inside), markers dropped."""
    own: list[str] = []
    ros: list[str] = []
    in_section = False
    for argument in argv:
        if argument == ROS_ARGS:
            in_section = True
        elif in_section and argument == END_OF_ROS_ARGS:
            in_section = False
        else:
            (ros if in_section else own).append(argument)
    return own, ros


def check_ros_args(argv: Sequence[str]) -> None:
    """Raise :class:`~gear_vibration_sim.errors.GearSimError` (one line) if rcl refuses the ROS
    arguments of ``argv``; a command calls this before starting its node, which would otherwise
    stop with rclpy's traceback. Imports rclpy."""
    from rclpy._rclpy_pybind11 import RCLInvalidROSArgsError, UnknownROSArgsError
    from rclpy.utilities import remove_ros_args as rcl_remove_ros_args

    try:
        rcl_remove_ros_args(list(argv))
    except UnknownROSArgsError as error:
        raise GearSimError(f"--ros-args: unknown ROS arguments {error}") from None
    except RCLInvalidROSArgsError as error:
        # rcl appends the C source locations (", at /.../arguments.c:352") to its message.
        raise GearSimError(f"--ros-args: {str(error).split(', at /')[0]}") from None


def ros_args_only(argv: Sequence[str]) -> list[str]:
    """The arguments inside the ``--ros-args`` sections of ``argv`` (the complement of
    :func:`remove_ros_args`)."""
    return _split(argv)[1]


def check_fleet_ros_args(gearboxes: int, argv: Sequence[str]) -> None:
    """Refuse ``-r __ns:=`` beside ``--gearboxes``: gearbox k is in ``/gearboxK``, and a namespace
    remap would move every node of the process into one namespace."""
    if any(argument.startswith("__ns:=") for argument in ros_args_only(argv)):
        raise GearSimError(f"--gearboxes {gearboxes} puts gearbox k in /gearboxK; -r __ns:= "
                           "would move every node into one namespace (leave it out)")
