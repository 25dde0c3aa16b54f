"""``gear-monitor demo``: simulator, monitor and recorder together, end to end (real processes)."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest
from ros_harness import ros_environment
from rosbags.highlevel import AnyReader

from gear_vibration_sim.messages.block_msg import msg_to_block
from gear_vibration_sim.numerics.limits import (
    DEFAULT_SAMPLE_RATE_HZ,
    samples_per_block,
)

pytestmark = pytest.mark.ros

BLOCK = samples_per_block(DEFAULT_SAMPLE_RATE_HZ)   # samples per block
# Port 0: the dashboard takes a free port, so that a demo running elsewhere on the machine (on
# 8765, the default) does not make this one fail.
QUICK = ["--baseline-revolutions", "70", "--crack-onset-s", "6", "--crack-step-s", "2",
         "--dashboard-port", "0"]


def demo(tmp_path, *args):
    return subprocess.Popen([sys.executable, "-m", "gear_monitor.cli.main", "demo", *QUICK, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ros_environment(), cwd=tmp_path)


def recorded_samples(path, gearboxes):
    """Samples published up to the last block of each gearbox in the recording (its last
    ``sample_index`` + 1)."""
    with AnyReader([path]) as reader:
        counts = {}
        for k in range(1, gearboxes + 1):
            blocks = [c for c in reader.connections if c.topic == f"/gearbox{k}/vibration/block"]
            counts[f"gearbox{k}"] = max(
                (int(msg_to_block(reader.deserialize(raw, connection.msgtype)).column("sample_index")[-1]) + 1
                 for connection, _, raw in reader.messages(connections=blocks)), default=0)
        return counts


def summary_samples(stdout, gearboxes):
    return {f"gearbox{k}": int(re.search(rf"gearbox{k}: (\d+) samples published", stdout).group(1))
            for k in range(1, gearboxes + 1)}


def test_demo_runs_end_to_end_and_records_everything(tmp_path):
    out = tmp_path / "demo.mcap"
    process = demo(tmp_path, "--duration-s", "17", "-o", str(out))
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr
    assert "Traceback" not in stderr
    # Alarms printed as they happen, after the crack appears (6 s of simulated time).
    alarms = re.findall(r"\[\s*([\d.]+) s\] gearbox1: (WARN|ERROR)", stdout)
    assert alarms, stdout
    assert any(level == "ERROR" for _, level in alarms)
    samples = summary_samples(stdout, 1)
    assert samples["gearbox1"] >= 10 * DEFAULT_SAMPLE_RATE_HZ
    # Counted from the blocks: not behind the recording (the 1 Hz diagnostics lag 20 blocks).
    assert samples["gearbox1"] >= recorded_samples(out, 1)["gearbox1"] - 2 * BLOCK
    assert f"file written: {out}" in stdout
    with AnyReader([out]) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        assert topics["/gearbox1/vibration/block"] >= 10 * 20
        assert topics["/gearbox1/monitor/alarm"] >= 2
        assert "/diagnostics" in topics
        blocks = [c for c in reader.connections if c.topic == "/gearbox1/vibration/block"]
        indices = []
        for connection, _, raw in reader.messages(connections=blocks):
            message = reader.deserialize(raw, connection.msgtype)
            indices.append(message.header.stamp.sec * 10 ** 9 + message.header.stamp.nanosec)
        assert indices == sorted(indices)


def test_two_gearboxes_and_ctrl_c(tmp_path):
    out = tmp_path / "fleet.mcap"
    stdout_path, stderr_path = tmp_path / "stdout", tmp_path / "stderr"
    with open(stdout_path, "w") as stdout_file, open(stderr_path, "w") as stderr_file:
        process = subprocess.Popen(
            [sys.executable, "-m", "gear_monitor.cli.main", "demo", *QUICK, "--duration-s", "120",
             "--gearboxes", "2", "-o", str(out)],
            stdout=stdout_file, stderr=stderr_file, text=True, env=ros_environment(), cwd=tmp_path)
    # Ctrl-C a few seconds after both simulators publish, however long a busy machine takes to
    # start them.
    deadline = time.monotonic() + 150
    while "simulators running" not in stdout_path.read_text():
        assert process.poll() is None and time.monotonic() < deadline, stderr_path.read_text()
        time.sleep(0.2)
    time.sleep(3)
    process.send_signal(signal.SIGINT)
    process.wait(timeout=60)
    stdout, stderr = stdout_path.read_text(), stderr_path.read_text()
    assert process.returncode == 0, stderr
    assert "(interrupted)" in stdout
    assert "/gearbox2: healthy" in stdout
    assert not re.search(r"gearbox2: (WARN|ERROR)", stdout)        # the healthy control
    # Right whenever Ctrl-C comes: not behind the recording's last block (the 1 Hz diagnostics
    # lag up to 20 blocks), nor ahead of it by more than the blocks a loaded recorder may miss
    # at the end.
    recorded = recorded_samples(out, 2)
    for gearbox, count in summary_samples(stdout, 2).items():
        assert recorded[gearbox] > 0
        assert recorded[gearbox] - 2 * BLOCK <= count <= recorded[gearbox] + 20 * BLOCK, (gearbox, recorded)


def test_refuses_to_overwrite(tmp_path):
    out = tmp_path / "exists.mcap"
    out.write_bytes(b"keep me")
    result = subprocess.run([sys.executable, "-m", "gear_monitor.cli.main", "demo", "-o", str(out)],
                            capture_output=True, text=True, env=ros_environment(), timeout=60)
    assert result.returncode == 2
    assert "--output" in result.stderr and "Traceback" not in result.stderr
    assert out.read_bytes() == b"keep me"
