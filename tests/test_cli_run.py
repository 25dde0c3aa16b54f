"""``gear-sim run``: the simulator node started from the console command, as a real process."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import numpy as np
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
    assert result.stdout.startswith(
        "usage: gear-sim run [-h] [--gearboxes N [--first-gearbox K]] [--ros-args ...]")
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
    assert {"speed_rpm", "crack_angle_deg", "block_duration_s", "seed"} <= set(defaults)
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


def test_one_process_hosts_a_fleet_each_gearbox_in_its_namespace_with_its_status_and_seed():
    """``gear-sim run --gearboxes 3`` in a real process: blocks from /gearbox1..3 over DDS, each
    gearbox contiguous and named after its namespace, its own /diagnostics status, seeds
    seed + k, and different noise (so different samples) in each."""
    fleet = [f"/gearbox{k}" for k in (1, 2, 3)]
    topics = {f"{ns}/vibration/block": "sensor_msgs/msg/PointCloud2" for ns in fleet}
    topics["/diagnostics"] = "diagnostic_msgs/msg/DiagnosticArray"
    with TopicRecorder(topics) as recorder:
        node = RosProcess.python_module(CLI, ["run", "--gearboxes", "3", "--ros-args", "-p", "seed:=7"])
        try:
            blocks = {ns: recorder.wait_until(f"{ns}/vibration/block", lambda r: len(r) >= 5,
                                              timeout_s=90.0) for ns in fleet}

            def statuses(received):
                return {status.hardware_id: status for m in received for status in m.msg.status}
            status = statuses(recorder.wait_until(
                "/diagnostics", lambda r: {"gearbox1", "gearbox2", "gearbox3"} <= set(statuses(r)),
                timeout_s=30.0))
            # Everything received by now: the snapshots above were taken one after another, and a
            # gearbox discovered late may start after the first one's snapshot ended.
            blocks = {ns: recorder.messages(f"{ns}/vibration/block") for ns in fleet}
        finally:
            exit_code = node.stop(signal.SIGINT)
            stderr = node.stderr
            node.close()
    assert exit_code == 0, stderr
    assert "Traceback" not in stderr
    first_samples = []            # per gearbox: start index -> a channel of that block
    for k, ns in enumerate(fleet, start=1):
        decoded = [msg_to_block(m.msg) for m in blocks[ns]]
        assert {m.msg.header.frame_id for m in blocks[ns]} == {f"gearbox{k}"}
        for previous, block in zip(decoded, decoded[1:]):
            assert block.column("sample_index")[0] == previous.column("sample_index")[-1] + 1
        values = {pair.key: pair.value for pair in status[f"gearbox{k}"].values}
        assert int(values["seed"]) == 7 + k
        first_samples.append({int(b.column("sample_index")[0]): b.column("pinion_y_acc_m_s2")
                              for b in decoded})
    # The same samples of the three gearboxes (same operating point, different noise).
    common = min(set(first_samples[0]) & set(first_samples[1]) & set(first_samples[2]))
    signals = [by_start[common] for by_start in first_samples]
    assert not np.array_equal(signals[0], signals[1])
    assert not np.array_equal(signals[1], signals[2])


@pytest.mark.parametrize("arguments, expected", [
    (("--first-gearbox", "3"), "--first-gearbox 3 needs --gearboxes N"),
    (("--gearboxes", "2", "--first-gearbox", "0"), "--first-gearbox"),
    (("--gearboxes", "2", "--first-gearbox", "9999"), "--first-gearbox"),
])
def test_a_bad_first_gearbox_is_refused_with_one_line_naming_it(arguments, expected):
    result = gear_sim_run(*arguments)
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("gear-sim run: error:") and expected in line
    if "9999" in arguments:
        assert "[1, 9998]" in line                 # the allowed range: K + N - 1 <= 9999


def test_a_fleet_refuses_a_namespace_remap_with_one_line():
    result = gear_sim_run("--gearboxes", "2", "--ros-args", "-r", "__ns:=/x")
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith("gear-sim run: error: --gearboxes 2") and "__ns" in line
