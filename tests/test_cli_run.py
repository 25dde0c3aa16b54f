"""``gear-sim run``: the simulator node started from the console command, as a real process."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import pytest
from ros_harness import ParameterClient, RosProcess, TopicRecorder, ros_environment

from gear_vibration_sim.cli import run as node_command
from gear_vibration_sim.messages.block_msg import msg_to_block

pytestmark = pytest.mark.ros

NAMESPACE = "/clirun"
BLOCKS = f"{NAMESPACE}/vibration/block"
CLI = "gear_vibration_sim.cli.main"


def gear_sim_run(*ros_args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", CLI, "run", *ros_args], capture_output=True,
                          text=True, timeout=timeout_s, env=ros_environment())


def test_help_prints_parameters_and_ros_args_without_starting_a_node():
    result = gear_sim_run("--help", timeout_s=60.0)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: gear-sim run [-h] [--ros-args ...]")
    assert "gear-sim run --ros-args -r __ns:=/gearbox1 -p speed_rpm:=3000.0" in result.stdout
    assert result.stderr == ""                 # no node logged its start


@pytest.mark.parametrize("ros_args, words", [
    (["--ros-args", "-p", "speed_rpm:=-5.0"], ["speed_rpm", "-5.0"]),
    (["--ros-args", "-p", "speed_rpm:=3000"], ["speed_rpm", "DOUBLE"]),
    (["--ros-args", "-p", "speed_rpm"], ["--ros-args", "-p speed_rpm"]),
    (["--ros-args", "speed_rpm:=3000.0"], ["unknown ROS arguments", "speed_rpm:=3000.0"]),
])
def test_a_bad_start_value_exits_2_with_one_line(ros_args, words):
    result = gear_sim_run(*ros_args)
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("gear-sim run: error: ")
    assert all(word in line for word in words), line


def _help_defaults() -> dict[str, float]:
    """Parameter -> numeric default, as the help text states them."""
    return {name: float(value) for name, value in
            re.findall(r"^ {4}(\w+) .*\(default (-?[\d.]+)", node_command.PARAMETERS, re.MULTILINE)}


def test_a_gear_sim_run_process_publishes_contiguous_blocks_with_the_stated_defaults():
    defaults = _help_defaults()
    assert {"speed_rpm", "crack_angle_deg", "block_duration_s", "dashboard_rate_hz", "seed"} <= set(defaults)
    with TopicRecorder({BLOCKS: "sensor_msgs/msg/PointCloud2"}) as recorder:
        node = RosProcess.python_module(CLI, ["run", "--ros-args", "-r", f"__ns:={NAMESPACE}",
                                              "-p", "speed_rpm:=3000.0"])
        try:
            received = recorder.wait_until(BLOCKS, lambda r: len(r) >= 5, timeout_s=60.0)
            with ParameterClient(f"{NAMESPACE}/sim") as client:
                running = client.get(list(defaults))
        finally:
            exit_code = node.stop(signal.SIGINT)
            stderr = node.stderr
            node.close()
    assert exit_code == 0, stderr
    assert "Traceback" not in stderr
    indices = [msg_to_block(m.msg).column("sample_index") for m in received]
    for previous, block in zip(indices, indices[1:]):
        assert block[0] == previous[-1] + 1
    assert received[0].msg.header.frame_id == NAMESPACE.strip("/")
    assert running.pop("speed_rpm") == 3000.0           # the -p given on the command line
    del defaults["speed_rpm"]
    assert {name: float(value) for name, value in running.items()} == defaults
