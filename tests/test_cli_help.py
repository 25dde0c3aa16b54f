"""Help texts and error style of ``gear-sim`` and ``gear-monitor``, and the ROS-argument split."""

from __future__ import annotations

import argparse

import pytest
from cli_harness import gear_sim
from rclpy.utilities import remove_ros_args as rcl_remove_ros_args

from gear_monitor.cli import main as monitor_main
from gear_vibration_sim.cli import main as sim_main
from gear_vibration_sim.cli.ros_args import remove_ros_args

PROGRAMS = [pytest.param(sim_main, id="gear-sim"), pytest.param(monitor_main, id="gear-monitor")]


def _command_parsers(program):
    parser = program.build_parser()
    return parser, parser.command_parsers


@pytest.mark.parametrize("program", PROGRAMS)
def test_every_option_has_a_help_string(program):
    _, commands = _command_parsers(program)
    missing = [f"{name} {action.dest}" for name, sub in commands.items() for action in sub._actions
               if not action.help and action.help != argparse.SUPPRESS]
    assert missing == []


@pytest.mark.parametrize("program", PROGRAMS)
def test_every_command_has_examples_of_itself(program):
    _, commands = _command_parsers(program)
    for name, sub in commands.items():
        text = sub.format_help()
        examples = text[text.index("examples:"):].splitlines()[1:]
        assert examples, name
        assert any(line.strip().startswith((f"{program.PROG} {name}", "ros2 run")) for line in examples), name


@pytest.mark.parametrize("program", PROGRAMS)
def test_program_help_lists_every_command_on_one_line(program):
    parser, commands = _command_parsers(program)
    lines = parser.format_help().splitlines()
    for name, command in commands.items():
        (line,) = [line for line in lines if line.split()[:1] == [name]]
        assert program.COMMANDS[name].help.split()[0] in line


@pytest.mark.parametrize("program, command", [(sim_main, "run"), (monitor_main, "monitor")])
def test_node_commands_show_the_ros_args_usage(program, command):
    text = program.build_parser().command_parsers[command].format_help()
    assert "--ros-args -r __ns:=/gearbox1" in text
    assert f"{program.PROG} {command} " in text and "-p " in text


@pytest.mark.parametrize("argv", [
    ["prog"], ["prog", "a", "--", "b"],
    ["prog", "--ros-args", "-r", "x:=y", "--", "a", "--", "b"],
    ["prog", "--ros-args", "-p", "a:=1", "--ros-args", "-r", "b:=c", "--", "x"],
    ["--help", "--ros-args", "--log-level", "debug"],
    ["prog", "--ros-args", "--", "--ros-args", "-p", "q:=1", "--", "z"],
    ["prog", "-p", "a:=1"], ["prog", "--ros-args"],
])
def test_ros_args_are_removed_as_rcl_removes_them(argv):
    assert remove_ros_args(argv) == rcl_remove_ros_args(argv)


@pytest.mark.parametrize("args, message", [
    (["tvms", "--bogus"], "gear-sim tvms: error: unrecognized arguments: --bogus"),
    (["tvms", "--ros-args", "-p", "a:=1.0"],
     "gear-sim tvms: error: --ros-args: this command starts no ROS node"),
    (["run", "-p", "speed_rpm:=3000.0"], "gear-sim run: error: unrecognized arguments: -p speed_rpm:=3000.0 "
                                         "(ROS arguments go after --ros-args)"),
    (["tvms", "--points-per-mesh", "0"], "gear-sim tvms: error: points_per_mesh"),
])
def test_errors_name_program_and_command(args, message):
    result = gear_sim(*args, check=False)
    assert result.returncode == 2
    assert result.stderr.splitlines()[-1].startswith(message), result.stderr
    assert "Traceback" not in result.stderr


def test_monitor_errors_name_program_and_command(tmp_path, capsys):
    assert monitor_main.main(["info", str(tmp_path / "missing.mcap")]) == 2
    assert capsys.readouterr().err.startswith("gear-monitor info: error: recording ")
    with pytest.raises(SystemExit) as stop:
        monitor_main.main(["info", "x.mcap", "--ros-args", "-p", "a:=1.0"])
    assert stop.value.code == 2
    assert capsys.readouterr().err.splitlines()[-1].startswith(
        "gear-monitor info: error: --ros-args: this command starts no ROS node (those that do: "
        "record, replay, monitor, dashboard)")
