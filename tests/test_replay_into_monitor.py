"""A recording replayed into a fresh monitor reproduces the live monitor's alarms at the same times.

Live: simulator (healthy, then a 1.5 mm crack at 4 s) -> monitor (on the sensor stream) -> alarms;
the recorder takes the block stream (the whole state), ``/diagnostics`` and the live alarms.
Replay: the player republishes the block stream and ``/diagnostics`` from the file into a new
monitor with the same baseline and parameters, which reads the block stream since no sensor
stream is published; its alarm transitions carry the same stamps (the monitor runs on the stream's own
time), so they must match the recorded ones to within one hop (the replayed stream may start a
few blocks later than the live one, which shifts the window grid by less than a hop).
"""

from __future__ import annotations

import signal
import time

import pytest
from ros_harness import RosProcess, TopicRecorder
from rosbags.highlevel import AnyReader

from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.offline.analysis import learn_baseline
from gear_vibration_sim.messages.run_writer import write_mcap
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ, DEFAULT_SPEED_RPM

pytestmark = pytest.mark.ros

NAMESPACE = "/gb_replay"
ALARM = f"{NAMESPACE}/monitor/alarm"
BLOCKS = f"{NAMESPACE}/vibration/block"
CONFIG = DetectorConfig(window_revolutions=10, hop_revolutions=5)
HOP_S = CONFIG.hop_revolutions * 60.0 / DEFAULT_SPEED_RPM
ARRAY = "diagnostic_msgs/msg/DiagnosticArray"


def transitions(statuses) -> list[tuple[str, float]]:
    """(state, transition time) of every alarm message, without the monitor's start-up state."""
    out = []
    for status in statuses:
        values = {kv.key: kv.value for kv in status.values}
        if "transition_time_s" in values and values["state"] in ("warn", "error"):
            out.append((values["state"], float(values["transition_time_s"])))
    return out


def start_monitor(baseline):
    return RosProcess.python_module("gear_monitor.nodes.monitor_node", [
        "--ros-args", "-r", f"__ns:={NAMESPACE}", "-p", f"baseline_file:={baseline}",
        "-p", f"window_revolutions:={CONFIG.window_revolutions}",
        "-p", f"hop_revolutions:={CONFIG.hop_revolutions}"])


def test_replay_reproduces_live_alarm_times(tmp_path):
    healthy = tmp_path / "healthy.mcap"
    seconds = (CONFIG.settle_revolutions + CONFIG.baseline_revolutions + 2) * 60.0 / DEFAULT_SPEED_RPM
    write_mcap(StreamingEngine(load_gear_pair(), seed=1), round(seconds * DEFAULT_SAMPLE_RATE_HZ), healthy)
    baseline = tmp_path / "baseline.npz"
    learn_baseline(healthy, CONFIG).save(baseline)
    recording = tmp_path / "live.mcap"

    recorder = RosProcess.python_module("gear_monitor.cli.record", [
        "--output", str(recording), "--topics", BLOCKS, "/diagnostics", ALARM])
    live_alarms = TopicRecorder({ALARM: ARRAY})
    monitor = start_monitor(baseline)
    sim = RosProcess.python_module("gear_vibration_sim.cli.run", [
        "--ros-args", "-r", f"__ns:={NAMESPACE}", "-p", "seed:=5",
        "-p", "crack_schedule_times_s:=[4.0]", "-p", "crack_schedule_depths_mm:=[1.5]"])
    try:
        live_alarms.wait_until(ALARM, lambda r: transitions(m.msg.status[0] for m in r), timeout_s=40.0)
        time.sleep(1.0)
    finally:
        assert sim.stop(signal.SIGINT) == 0
        assert monitor.stop(signal.SIGINT) == 0
        assert recorder.stop(signal.SIGINT) == 0
        live_alarms.close()
    with AnyReader([recording]) as reader:
        alarm_connections = [c for c in reader.connections if c.topic == ALARM]
        live = transitions(reader.deserialize(raw, c.msgtype).status[0]
                           for c, _, raw in reader.messages(connections=alarm_connections))
    assert live and live[0][0] == "error"

    # The replay starts once this recorder has matched the new monitor (the latched start-up
    # state has come): a short recording replays its crack within seconds of the start, and a
    # volatile recorder that matched later missed the alarm.
    replayed_alarms = TopicRecorder({ALARM: ARRAY}, qos="latched")
    monitor = start_monitor(baseline)
    player = None
    try:
        replayed_alarms.wait_until(ALARM, lambda received: len(received) > 0, timeout_s=40.0)
        player = RosProcess.python_module("gear_monitor.cli.replay", [
            str(recording), "--topics", BLOCKS, "/diagnostics", "--wait-for-subscribers", "1"])
        replayed_alarms.wait_until(ALARM, lambda r: transitions(m.msg.status[0] for m in r),
                                   timeout_s=40.0)
        replayed = transitions(m.msg.status[0] for m in replayed_alarms.messages(ALARM))
    finally:
        if player is not None:
            player.stop(signal.SIGINT)
        assert monitor.stop(signal.SIGINT) == 0
        replayed_alarms.close()
    # The recording holds the block stream only: the monitor reads it, as no sensor stream came.
    assert f"monitoring pinion_y_acc_m_s2 on {NAMESPACE}/vibration/sensors" in monitor.stderr
    assert f"reading {BLOCKS}" in monitor.stderr
    assert replayed[0][0] == live[0][0]
    assert abs(replayed[0][1] - live[0][1]) <= HOP_S + 1e-6
