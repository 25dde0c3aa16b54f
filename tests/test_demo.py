"""``gear-monitor demo``: simulator, monitor and recorder together, end to end (real processes)."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import time

import pytest
from rosbags.highlevel import AnyReader

from gear_vibration_sim.engine import DEFAULT_SAMPLE_RATE_HZ
from ros_harness import ros_environment

pytestmark = pytest.mark.ros

QUICK = ["--baseline-revolutions", "70", "--crack-onset-s", "6", "--crack-step-s", "2"]


def demo(tmp_path, *args):
    return subprocess.Popen([sys.executable, "-m", "gear_monitor.cli", "demo", *QUICK, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=ros_environment(), cwd=tmp_path)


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
    samples = int(re.search(r"gearbox1: (\d+) samples published", stdout).group(1))
    assert samples >= 10 * DEFAULT_SAMPLE_RATE_HZ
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
    process = demo(tmp_path, "--duration-s", "120", "--gearboxes", "2", "-o", str(out))
    time.sleep(12)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    assert "(interrupted)" in stdout
    assert "/gearbox2: healthy" in stdout
    assert re.search(r"gearbox2: [1-9]\d* samples published", stdout)
    assert not re.search(r"gearbox2: (WARN|ERROR)", stdout)        # the healthy control
    with AnyReader([out]) as reader:
        topics = {c.topic for c in reader.connections}
    assert {"/gearbox1/vibration/block", "/gearbox2/vibration/block"} <= topics


def test_refuses_to_overwrite(tmp_path):
    out = tmp_path / "exists.mcap"
    out.write_bytes(b"keep me")
    result = subprocess.run([sys.executable, "-m", "gear_monitor.cli", "demo", "-o", str(out)],
                            capture_output=True, text=True, env=ros_environment(), timeout=60)
    assert result.returncode == 2
    assert "--output" in result.stderr and "Traceback" not in result.stderr
    assert out.read_bytes() == b"keep me"
