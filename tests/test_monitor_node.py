"""The ``monitor`` node as a real process on a real ``sim`` process, and its stream logic.

Both scenarios monitor against a baseline file learned here, by :mod:`gear_monitor.offline.analysis`,
from an offline healthy run (seed 1) written by :func:`gear_vibration_sim.messages.run_writer.write_mcap`;
the live simulator runs other seeds, so the baseline never saw the noise it judges. Window 10 and
hop 5 revolutions (0.25 s and 0.125 s at 2400 rpm) keep the runs short.

* ``TestCrack``: the simulator runs healthy, then with a 1.5 mm crack from t = 6 s (its crack
  schedule), then stops. The design says: healthy windows stay OK; the first window mostly made
  of cracked revolutions scores far above ``k_immediate`` (50; about 1000 for this crack), so
  the level goes straight from OK to ERROR; when the blocks stop, ``/diagnostics`` turns STALE.
* ``TestRestart``: a healthy simulator is stopped and started again; the monitor logs the
  restart and raises no alarm.
"""

from __future__ import annotations

import json
import signal
import sys
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ros_harness import ParameterClient, RosProcess, TopicRecorder

from gear_monitor.detection.alarms import AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.indicators import INDICATOR_NAMES
from gear_monitor.detection.pipeline import MonitorUpdate, StreamMonitor
from gear_monitor.detection.stream_events import StreamEvent, StreamEventKind
from gear_monitor.messages.status import reported_operating_point, status_name
from gear_monitor.messages.topics import SCORE_TOPIC, indicator_topic
from gear_monitor.offline.analysis import learn_baseline
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.block_msg import msg_to_block
from gear_vibration_sim.messages.diagnostics import diagnostics_message, operating_point
from gear_vibration_sim.messages.run_writer import write_mcap
from gear_vibration_sim.messages.topics import MessageBuilder
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    samples_per_block,
)
from gear_vibration_sim.resources import config_path

SIM = "gear_vibration_sim.cli.run"
MONITOR = "gear_monitor.nodes.monitor_node"
CONFIG = DetectorConfig(window_revolutions=10, hop_revolutions=5)
REVOLUTION_S = 60.0 / DEFAULT_SPEED_RPM
HOP_S = CONFIG.hop_revolutions * REVOLUTION_S
CRACK_ONSET_S = 6.0
STALE_TIMEOUT_S = 1.0
BLOCK = samples_per_block(DEFAULT_SAMPLE_RATE_HZ)   # samples per block
ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
VECTOR = "geometry_msgs/msg/Vector3Stamped"

# A late dashboard: subscribes transient-local to the alarm topic and prints the first message.
LATE_SUBSCRIBER = r"""
import json, sys, time
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
rclpy.init()
node = rclpy.create_node("late_dashboard")
received = []
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
node.create_subscription(DiagnosticArray, sys.argv[1], received.append, qos)
start = time.monotonic()
while not received and time.monotonic() - start < 20.0:
    rclpy.spin_once(node, timeout_sec=0.05)
waited = time.monotonic() - start
rclpy.spin_once(node, timeout_sec=0.5)   # anything else in the history would arrive now
status = received[0].status[0] if received else None
print(json.dumps({"count": len(received), "after_s": waited,
                  "level": status.level[0] if status else None,
                  "values": {kv.key: kv.value for kv in status.values} if status else {}}),
      flush=True)
rclpy.shutdown()
"""


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def values_of(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def monitor_statuses(received, gearbox: str) -> list[tuple[int, DiagnosticStatus]]:
    """(receive ns, status) of the monitor's statuses on /diagnostics."""
    return [(m.receive_ns, status) for m in received for status in m.msg.status
            if status.name == status_name(gearbox)]


def run_start_ns(blocks) -> int:
    """Stamp of sample 0 of the simulator run, from any block (stamp = start + k / fs, to the ns)."""
    block = msg_to_block(blocks[0].msg)
    k = int(block.column("sample_index")[0])
    return block.stamp_ns - (2 * k * 10**9 + round(DEFAULT_SAMPLE_RATE_HZ)) // (2 * round(DEFAULT_SAMPLE_RATE_HZ))


def start_monitor(namespace: str, baseline_file, *extra: str) -> RosProcess:
    return RosProcess.python_module(MONITOR, [
        "--ros-args", "-r", f"__ns:={namespace}", "-p", f"baseline_file:={baseline_file}",
        "-p", f"window_revolutions:={CONFIG.window_revolutions}",
        "-p", f"hop_revolutions:={CONFIG.hop_revolutions}",
        "-p", f"stale_timeout_s:={STALE_TIMEOUT_S}", *extra])


def start_sim(namespace: str, seed: int, *extra: str) -> RosProcess:
    return RosProcess.python_module(SIM, ["--ros-args", "-r", f"__ns:={namespace}",
                                          "-p", f"seed:={seed}", *extra])


@pytest.fixture(scope="module")
def baseline_file(tmp_path_factory):
    """A baseline learned from an offline healthy recording (seed 1, default noise)."""
    directory = tmp_path_factory.mktemp("monitor")
    recording = directory / "healthy.mcap"
    seconds = (CONFIG.settle_revolutions + CONFIG.baseline_revolutions + 2) * REVOLUTION_S
    write_mcap(StreamingEngine(_pair(), seed=1), round(seconds * DEFAULT_SAMPLE_RATE_HZ), recording)
    path = directory / "baseline.npz"
    learn_baseline(recording, CONFIG).save(path)
    return path


def _pair():
    from gear_vibration_sim.model.params import load_gear_pair
    return load_gear_pair()


# --- crack scenario -----------------------------------------------------------------------------

@pytest.mark.ros
class TestCrack:
    NAMESPACE = "/gb_crack"
    GEARBOX = "gb_crack"
    ALARM = f"{NAMESPACE}/monitor/alarm"
    INDICATORS = f"{NAMESPACE}/monitor/indicators"
    BLOCKS = f"{NAMESPACE}/vibration/block"
    SCORE = f"{NAMESPACE}/{SCORE_TOPIC}"
    INDICATOR_TOPICS = {name: f"/gb_crack/{indicator_topic(name)}" for name in INDICATOR_NAMES}

    @pytest.fixture(scope="class")
    @classmethod
    def run(cls, baseline_file):
        """Run the scenario; the monitor is left running for the tests that talk to it."""
        recorder = TopicRecorder({"/diagnostics": ARRAY, cls.ALARM: ARRAY,
                                  cls.INDICATORS: ARRAY,
                                  cls.BLOCKS: "sensor_msgs/msg/PointCloud2",
                                  **{topic: VECTOR for topic in (cls.SCORE, *cls.INDICATOR_TOPICS.values())}})
        monitor = start_monitor(cls.NAMESPACE, baseline_file)
        sim = start_sim(cls.NAMESPACE, 2, "-p", f"crack_schedule_times_s:=[{CRACK_ONSET_S}]",
                        "-p", "crack_schedule_depths_mm:=[1.5]")
        try:
            recorder.wait_until(cls.ALARM, lambda r: any(
                values_of(m.msg.status[0])["state"] == "error" for m in r), timeout_s=40.0)
            time.sleep(0.5)
            sim_exit = sim.stop(signal.SIGINT)
            stopped_ns = time.time_ns()
            recorder.wait_until("/diagnostics", lambda r: any(
                status.level == DiagnosticStatus.STALE and receive > stopped_ns
                for receive, status in monitor_statuses(r, cls.GEARBOX)), timeout_s=10.0)
            yield dict(recorder=recorder, monitor=monitor, stopped_ns=stopped_ns,
                       sim_exit=sim_exit, onset_ns=run_start_ns(recorder.messages(cls.BLOCKS))
                       + round(CRACK_ONSET_S * 1e9))
        finally:
            sim.close()
            monitor.close()
            recorder.close()

    def test_healthy_windows_stay_ok_for_seconds_before_the_crack(self, run):
        healthy = [m.msg for m in run["recorder"].messages(self.INDICATORS)
                   if stamp_ns(m.msg) < run["onset_ns"]]
        span_s = (stamp_ns(healthy[-1]) - stamp_ns(healthy[0])) / 1e9
        assert span_s >= 3.0 and len(healthy) >= span_s / HOP_S - 1
        assert all(msg.status[0].level == DiagnosticStatus.OK for msg in healthy)
        scores = [float(values_of(msg.status[0])["score"]) for msg in healthy]
        assert max(scores) < CONFIG.alarm.k_error       # healthy tails reach k_warn only rarely

    def test_crack_raises_error_at_once_within_a_window_and_a_hop_of_the_onset(self, run):
        alarms = [(m.receive_ns, m.msg) for m in run["recorder"].messages(self.ALARM)]
        states = [values_of(msg.status[0])["state"] for _, msg in alarms]
        # OK straight to ERROR: the crack's score exceeds k_immediate (no WARN on the way).
        assert states[-1] == "error" and "warn" not in states
        received_ns, alarm = next((r, msg) for r, msg in alarms
                                  if values_of(msg.status[0])["state"] == "error")
        status = alarm.status[0]
        values = values_of(status)
        transition_ns = stamp_ns(alarm)
        assert status.level == DiagnosticStatus.ERROR and status.hardware_id == self.GEARBOX
        assert values["previous_state"] == "ok" and int(values["severity"]) >= 1
        assert values["fired"] and float(values["transition_time_s"]) == pytest.approx(
            transition_ns / 1e9, abs=1e-6)
        delay_s = (transition_ns - run["onset_ns"]) / 1e9
        # By the first window of cracked revolutions only: it ends less than a window and a hop
        # after the onset, whatever the phase of the windows (the live monitor joins the stream
        # at any block). Window ends are revolution ends read from the vibrating pinion angle.
        assert 0.0 < delay_s < CONFIG.window_revolutions * REVOLUTION_S + HOP_S
        windows = run["recorder"].messages(self.INDICATORS)
        # Published on the block that completed the window, not a window later: received before
        # the next window's indicators (counted in windows, not wall time, for a busy machine).
        next_window = next(m for m in windows if stamp_ns(m.msg) > transition_ns)
        assert received_ns <= next_window.receive_ns
        error_window = next(m.msg for m in windows if stamp_ns(m.msg) == transition_ns)
        assert float(values_of(error_window.status[0])["score"]) >= CONFIG.alarm.k_immediate

    def test_numeric_topics_carry_each_windows_indicators_z_scores_and_score(self, run):
        """The plot-friendly per-window topics hold the numbers of the window's status, stamped
        alike; the score topic's level and the fired flags turn with the crack."""
        windows = {stamp_ns(m.msg): values_of(m.msg.status[0])
                   for m in run["recorder"].messages(self.INDICATORS)}
        scores = {stamp_ns(m.msg): m.msg for m in run["recorder"].messages(self.SCORE)}
        common = sorted(set(windows) & set(scores))
        assert len(common) >= 0.8 * len(windows) and len(common) >= 10
        for stamp in common:
            values, score = windows[stamp], scores[stamp].vector
            assert score.x == pytest.approx(float(values["score"]), rel=1e-5, nan_ok=True)
            assert score.y == int(values["severity"])
            assert scores[stamp].header.frame_id == self.GEARBOX
        assert {scores[s].vector.z for s in common} >= {float(DiagnosticStatus.OK[0]),
                                                        float(DiagnosticStatus.ERROR[0])}
        for name, topic in self.INDICATOR_TOPICS.items():
            levels = {stamp_ns(m.msg): m.msg.vector for m in run["recorder"].messages(topic)}
            assert set(common) <= set(levels), name
            for stamp in common:
                values = windows[stamp]
                assert levels[stamp].x == pytest.approx(float(values[name]), rel=1e-5), name
                assert levels[stamp].y == pytest.approx(float(values[f"{name}_z"]), rel=1e-5, abs=1e-9), name
                assert levels[stamp].z == (1.0 if name in values["fired"].split(",") else 0.0), name

    def test_diagnostics_carry_every_indicator_and_its_z_score(self, run):
        statuses = [s for _, s in monitor_statuses(run["recorder"].messages("/diagnostics"),
                                                   self.GEARBOX) if "rms_z" in values_of(s)]
        values = values_of(statuses[-1])
        for key in ("max_value", "min_value", "peak", "rms", "variance", "kurtosis",
                    "crest_factor", "fm4", "na4", "na4_z", "score", "severity", "fired",
                    "learning_progress"):
            assert key in values
        assert float(values["learning_progress"]) == 1.0     # baseline from the file
        assert statuses[-1].level == DiagnosticStatus.ERROR
        assert statuses[-1].hardware_id == self.GEARBOX

    def test_diagnostics_turn_error_with_the_window_and_come_about_once_a_second(self, run):
        """/diagnostics carries the window's status when its level changes (with the alarm, not
        a second later) and otherwise about once a second, though windows come several times a
        second (each is on monitor/indicators)."""
        statuses = [(receive, s) for receive, s in monitor_statuses(
            run["recorder"].messages("/diagnostics"), self.GEARBOX) if "rms_z" in values_of(s)]
        first_error_ns = next(receive for receive, s in statuses
                              if s.level == DiagnosticStatus.ERROR)
        alarm_ns = next(m.receive_ns for m in run["recorder"].messages(self.ALARM)
                        if values_of(m.msg.status[0])["state"] == "error")
        assert abs(first_error_ns - alarm_ns) < 0.5e9        # published in the same callback
        windows = run["recorder"].messages(self.INDICATORS)
        span_s = (windows[-1].receive_ns - windows[0].receive_ns) / 1e9
        assert len(windows) > 4 * span_s
        assert 0.5 * span_s <= len(statuses) <= span_s + 4    # + the level changes

    def test_diagnostics_count_the_blocks_received(self, run):
        """``blocks_received`` counts block messages: never more than the simulator published
        (the last block's end over the block length), and all but those published before the
        monitor was discovered, which the recorder (started first) may have got: at most a
        second of blocks on a busy machine."""
        blocks = [msg_to_block(m.msg) for m in run["recorder"].messages(self.BLOCKS)]
        published = round((blocks[-1].column("sample_index")[-1] + 1) / blocks[-1].n_samples)
        counts = [int(values_of(s)["blocks_received"]) for _, s in
                  monitor_statuses(run["recorder"].messages("/diagnostics"), self.GEARBOX)]
        assert counts == sorted(counts)
        assert len(blocks) - 20 <= counts[-1] <= published

    def test_diagnostics_turn_stale_when_the_simulator_stops(self, run):
        assert run["sim_exit"] == 0
        statuses = monitor_statuses(run["recorder"].messages("/diagnostics"), self.GEARBOX)
        stale = next((receive, s) for receive, s in statuses
                     if s.level == DiagnosticStatus.STALE and receive > run["stopped_ns"])
        assert (stale[0] - run["stopped_ns"]) / 1e9 <= STALE_TIMEOUT_S + 1.0
        assert values_of(stale[1])["state"] == "stale" and "no blocks" in stale[1].message

    def test_late_subscriber_gets_the_current_alarm_state_at_once(self, run):
        with RosProcess([sys.executable, "-c", LATE_SUBSCRIBER, self.ALARM]) as dashboard:
            dashboard.process.wait(30)
            report = json.loads(dashboard.stdout)
        assert report["count"] == 1 and report["after_s"] < 5.0
        assert report["values"]["state"] == "error"
        assert report["level"] == DiagnosticStatus.ERROR[0]

    def test_bad_parameters_are_rejected_with_a_reason_and_the_node_runs_on(self, run):
        cases = [({"k_error": 2.0}, ["k_error", "2"]),                   # below k_warn = 5
                 ({"k_immediate": 5.0}, ["k_immediate"]),                # below k_error = 10
                 ({"indicators": ["rms", "kurtosis2"]}, ["indicators", "kurtosis2"]),
                 ({"speed_rpm": -10.0}, ["speed_rpm"]),                  # outside its range
                 ({"stale_timeout_s": 0.0}, ["stale_timeout_s"]),
                 ({"window_revolutions": 20}, ["window_revolutions", "read-only"])]
        with ParameterClient(f"{self.NAMESPACE}/monitor") as client:
            for change, words in cases:
                result = client.set(change)[0]
                assert not result.successful, change
                assert all(word in result.reason for word in words), result.reason
            assert client.set({"stale_timeout_s": 1.5})[0].successful
            assert client.get(["stale_timeout_s", "k_warn", "k_error"]) == {
                "stale_timeout_s": 1.5, "k_warn": 5.0, "k_error": 10.0}
        seen = len(run["recorder"].messages("/diagnostics"))
        run["recorder"].wait_for("/diagnostics", seen + 1, timeout_s=5.0)
        assert run["monitor"].running()


# --- restart scenario ---------------------------------------------------------------------------

@pytest.mark.ros
def test_another_gear_pair_is_monitored_with_its_own_mesh_order(tmp_path):
    """A 30/45-tooth pair end to end: simulator and monitor read the same gear_config; the monitor
    learns its baseline live, removes the 30th-order mesh harmonics and finds a 2 mm crack."""
    table = yaml.safe_load(config_path("paper_table2.yaml").read_text())
    table["pinion"]["teeth"], table["gear"]["teeth"] = 30, 45
    gear_config = tmp_path / "pair_30_45.yaml"
    gear_config.write_text(yaml.safe_dump(table))
    namespace, gearbox = "/gb_pair", "gb_pair"
    alarm, indicators = f"{namespace}/monitor/alarm", f"{namespace}/monitor/indicators"
    recorder = TopicRecorder({"/diagnostics": ARRAY, alarm: ARRAY, indicators: ARRAY})
    monitor = RosProcess.python_module(MONITOR, [
        "--ros-args", "-r", f"__ns:={namespace}", "-p", f"gear_config:={gear_config}",
        "-p", "window_revolutions:=10", "-p", "hop_revolutions:=5",
        "-p", "baseline_revolutions:=60"])
    sim = start_sim(namespace, 3, "-p", f"gear_config:={gear_config}",
                    "-p", "crack_schedule_times_s:=[6.0]", "-p", "crack_schedule_depths_mm:=[2.0]")
    try:
        recorder.wait_until(alarm, lambda r: any(
            values_of(m.msg.status[0])["state"] == "error" for m in r), timeout_s=60.0)
        states = [values_of(m.msg.status[0])["state"] for m in recorder.messages(alarm)]
        statuses = [status for _, status in
                    monitor_statuses(recorder.messages("/diagnostics"), gearbox)]
        windows = [m.msg.status[0].level for m in recorder.messages(indicators)]
    finally:
        sim.close()
        monitor.close()
        recorder.close()
    assert statuses and all(values_of(status)["mesh_order"] == "30" for status in statuses)
    # Once the baseline is learned: healthy windows judged OK, then the crack; no alarm before
    # it. From every window on monitor/indicators (the latched alarm topic keeps only the newest
    # state, which a subscriber that matched late may not see).
    first_alarm = next(i for i, level in enumerate(windows) if level != DiagnosticStatus.OK)
    assert first_alarm >= 3 and windows[first_alarm] == DiagnosticStatus.ERROR   # OK windows first
    assert states[-1] == "error"


@pytest.mark.ros
def test_simulator_restart_resets_the_windows_without_an_alarm(baseline_file):
    namespace, gearbox = "/gb_restart", "gb_restart"
    indicators = f"{namespace}/monitor/indicators"
    with TopicRecorder({indicators: ARRAY, f"{namespace}/monitor/alarm": ARRAY}) as recorder, \
            start_monitor(namespace, baseline_file) as monitor:
        with start_sim(namespace, 3):
            recorder.wait_for(indicators, 12, timeout_s=30.0)
        first_run = len(recorder.messages(indicators))
        with start_sim(namespace, 4):
            recorder.wait_for(indicators, first_run + 12, timeout_s=30.0)
        windows = recorder.messages(indicators)
        alarms = recorder.messages(f"{namespace}/monitor/alarm")
        assert monitor.stop(signal.SIGTERM) == 0
        log = monitor.stderr
    # A restart reads as "stream restart" when the monitor sees the new run's first blocks, and as a
    # gap when DDS discovery of the new process took longer than those blocks (seen on a loaded
    # machine); either way it is logged at info and the windows start again.
    event_line = next(line for line in log.splitlines() if "windows start again" in line)
    assert "[INFO]" in event_line and ("stream restart" in event_line or "gap" in event_line)
    assert "Traceback" not in log
    assert all(m.msg.status[0].level == DiagnosticStatus.OK for m in windows)
    assert all(values_of(m.msg.status[0])["state"] == "ok" for m in alarms)
    # The second run's windows start after its settling revolutions, in its own time.
    stamps = np.array([stamp_ns(m.msg) for m in windows])
    assert np.all(np.diff(stamps[first_run:]) > 0) and stamps[first_run] > stamps[first_run - 1]
    assert all(m.msg.status[0].hardware_id == gearbox for m in windows)


@pytest.mark.ros
def test_sigint_and_sigterm_end_the_node_cleanly_and_bad_start_values_exit_with_a_message(
        tmp_path):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a baseline")
    with RosProcess.python_module(MONITOR, ["--ros-args", "-r", "__ns:=/gb_int"]) as by_int, \
            RosProcess.python_module(MONITOR, ["--ros-args", "-r", "__ns:=/gb_term"]) as by_term, \
            RosProcess.python_module(MONITOR, ["--ros-args", "-p",
                                               f"baseline_file:={corrupt}"]) as bad_file, \
            RosProcess.python_module(MONITOR, ["--ros-args", "-p", "k_warn:=5"]) as integer:
        for node in (by_int, by_term):
            node.wait_for_output("monitoring", timeout_s=30.0)
        assert by_int.stop(signal.SIGINT) == 0
        assert by_term.stop(signal.SIGTERM) == 0
        for bad, words in ((bad_file, ["corrupt.npz", "not a readable"]),
                           (integer, ["k_warn", "DOUBLE"])):
            bad.process.wait(30)
            assert bad.process.returncode == 2
            assert all(word in bad.stderr for word in words), bad.stderr
        for node in (by_int, by_term, bad_file, integer):
            assert "Traceback" not in node.stderr


# --- stream logic, no ROS graph -----------------------------------------------------------------

def _status(engine: StreamingEngine, gearbox: str, stamp_ns: int = 0) -> DiagnosticArray:
    return diagnostics_message(stamp_ns, gearbox, DiagnosticStatus.OK, "offline",
                               operating_point(engine))


def _report(monitor: StreamMonitor, msg: DiagnosticArray, gearbox: str = "gb") -> MonitorUpdate:
    """What the node does with a status: the operating point it reports for ``gearbox``, if any."""
    reported = reported_operating_point(msg, gearbox)
    return MonitorUpdate() if reported is None else monitor.on_reported_operating_point(reported)


def _blocks(engine: StreamingEngine, seconds: float, gearbox: str, start_ns: int = 0):
    builder = MessageBuilder.for_engine(engine, gearbox, start_ns)
    for _ in range(round(seconds / DEFAULT_BLOCK_DURATION_S)):
        block = engine.advance(BLOCK)
        yield block, decode_block(builder.build(block)[0][1])


def test_blocks_before_the_first_status_are_held_and_then_judged(baseline_file):
    from gear_monitor.detection.baseline import Baseline
    engine = StreamingEngine(_pair(), seed=5)
    monitor = StreamMonitor(CONFIG, Baseline.load(baseline_file))
    updates = [monitor.on_block(block) for _, block in _blocks(engine, 1.0, "gb")]
    assert monitor.operating_point is None and monitor.blocks_held == 20
    assert not any(update.results for update in updates)
    other = _report(monitor, _status(engine, "another_gearbox"))
    assert not other.results and monitor.blocks_held == 20
    released = _report(monitor, _status(engine, "gb"))
    assert monitor.blocks_held == 0
    assert monitor.operating_point == OperatingPoint(DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM)
    # 40 revolutions in 1 s: 10 settle, then windows of 10 ending every 5 revolutions.
    assert len(released.results) in (4, 5)
    assert all(r.level is AlarmLevel.OK for r in released.results)


def test_gap_restart_and_looped_time_reset_the_windows_without_an_alarm(baseline_file):
    """Blocks lost, the simulator restarted (sample 0 again, a new status needed) and a replay
    looping back to its start: each is one stream event, and healthy data raises no alarm."""
    from gear_monitor.detection.baseline import Baseline
    monitor = StreamMonitor(CONFIG, Baseline.load(baseline_file))
    engine = StreamingEngine(_pair(), seed=6)
    _report(monitor, _status(engine, "gb"))
    results, events = [], []
    blocks = list(_blocks(engine, 3.0, "gb"))
    for i, (_, block) in enumerate(blocks):
        if 20 <= i < 25:
            continue                                    # a gap of five blocks
        update = monitor.on_block(block)
        results += update.results
        events += update.events
    restarted = StreamingEngine(_pair(), seed=7)
    for i, (_, block) in enumerate(_blocks(restarted, 2.0, "gb")):
        if i == 2:
            assert monitor.operating_point is None      # held until the new run's status
            update = _report(monitor, _status(restarted, "gb"))
            results += update.results
            events += update.events
        update = monitor.on_block(block)
        results += update.results
        events += update.events
    for _, block in blocks[:20]:                        # the first run replayed (looped)
        update = monitor.on_block(block)
        results += update.results
        events += update.events
    kinds = [e.kind for e in events if isinstance(e, StreamEvent)]
    assert kinds == [StreamEventKind.GAP, StreamEventKind.RESTART, StreamEventKind.RESTART]
    assert not [e for e in events if isinstance(e, AlarmTransition)]
    assert len(results) >= 24 and all(r.level is AlarmLevel.OK for r in results)


def test_the_simulators_status_gives_the_operating_point_and_bad_values_are_reported():
    engine = StreamingEngine(_pair(), seed=1, speed_rpm=3000.0, torque_Nm=0.5)
    assert reported_operating_point(_status(engine, "gb"), "gb") == OperatingPoint(3000.0, 0.5)
    assert reported_operating_point(_status(engine, "gb"), "other") is None
    status = _status(engine, "gb")
    for kv in status.status[0].values:
        if kv.key == "torque_Nm":
            kv.value = "lots"
    with pytest.raises(ParameterError, match="torque"):
        reported_operating_point(status, "gb")


def test_a_crack_raises_error_offline_in_the_same_stream_logic(baseline_file):
    from gear_monitor.detection.baseline import Baseline
    engine = StreamingEngine(_pair(), seed=8)
    monitor = StreamMonitor(CONFIG, Baseline.load(baseline_file))
    _report(monitor, _status(engine, "gb"))
    transitions = []
    for i in range(60):
        if i == 40:
            engine.set_crack(RootCrack.from_mm_deg(1.5, 50.0))
        block = list(_blocks(engine, DEFAULT_BLOCK_DURATION_S, "gb"))[0][1]
        transitions += [e for e in monitor.on_block(block).events
                        if isinstance(e, AlarmTransition)]
    assert [(t.previous, t.level) for t in transitions] == [(AlarmLevel.OK, AlarmLevel.ERROR)]
    assert 2.0 < transitions[0].time_s <= 2.0 + 2 * HOP_S + REVOLUTION_S


@pytest.mark.parametrize("feeding", [{}, {"hold_until_verdict": True},      # block by block, as the node
                                     {"batch_samples": round(2.0 * DEFAULT_SAMPLE_RATE_HZ)}])   # 2 s
def test_after_a_restart_blocks_wait_for_the_new_runs_operating_point(baseline_file, feeding):
    """The restarted simulator runs at a torque outside the baseline's: its windows must be
    judged under its own status (not applicable), never under the old run's (blocks fed one by
    one, held until they complete a window as the node does, and in batches as analyze does)."""
    from gear_monitor.detection.baseline import Baseline
    monitor = StreamMonitor(CONFIG, Baseline.load(baseline_file), **feeding)
    first = StreamingEngine(_pair(), seed=9)
    _report(monitor, _status(first, "gb"))
    before = []
    for _, block in _blocks(first, 2.0, "gb"):
        before += monitor.on_block(block).results
    second = StreamingEngine(_pair(), seed=10, torque_Nm=1.45 * DEFAULT_TORQUE_NM)
    after, events = [], []
    for i, (_, block) in enumerate(_blocks(second, 2.0, "gb", start_ns=3_000_000_000)):
        if i == 20:                                   # its first status, 1 s into the run
            update = _report(monitor, _status(second, "gb", 4_000_000_000))
            after += update.results
            events += update.events
        update = monitor.on_block(block)
        after += update.results
        events += update.events
    after += monitor.finish().results
    assert before and all(r.level is AlarmLevel.OK for r in before)
    assert [e.kind for e in events if isinstance(e, StreamEvent)] == [StreamEventKind.RESTART]
    restart_s = 3.0
    assert after and all(r.level is AlarmLevel.NOT_APPLICABLE for r in after
                         if r.end_time_s > restart_s)


def test_one_process_monitors_a_fleet_each_gearbox_on_its_own(baseline_file, tmp_path):
    """``gear-monitor monitor --gearboxes 2`` beside ``gear-sim run --gearboxes 3``, and
    ``--gearboxes 1 --first-gearbox 3`` in a second process for the third: the cracked /gearbox2
    raises ERROR on its own alarm topic, the healthy /gearbox1's status stays OK, and each monitor
    reports its own status (its gearbox's name and blocks received) on /diagnostics."""
    params = tmp_path / "fleet.yaml"
    params.write_text(yaml.safe_dump({"/gearbox2/sim": {"ros__parameters": {
        "crack_schedule_times_s": [CRACK_ONSET_S], "crack_schedule_depths_mm": [1.5]}}}))
    alarm = "/gearbox2/monitor/alarm"
    with TopicRecorder({"/diagnostics": ARRAY, alarm: ARRAY}) as recorder:
        monitors = RosProcess.python_module("gear_monitor.cli.main", [
            "monitor", "--gearboxes", "2", "--baseline-file", str(baseline_file), "--ros-args",
            "-p", f"window_revolutions:={CONFIG.window_revolutions}",
            "-p", f"hop_revolutions:={CONFIG.hop_revolutions}"])
        third = RosProcess.python_module("gear_monitor.cli.main", [
            "monitor", "--gearboxes", "1", "--first-gearbox", "3", "--baseline-file",
            str(baseline_file), "--ros-args", "-p", f"window_revolutions:={CONFIG.window_revolutions}",
            "-p", f"hop_revolutions:={CONFIG.hop_revolutions}"])
        sims = RosProcess.python_module("gear_vibration_sim.cli.main", [
            "run", "--gearboxes", "3", "--ros-args", "-p", "seed:=1", "--params-file", str(params)])
        try:
            recorder.wait_until(alarm, lambda r: any(
                values_of(m.msg.status[0])["state"] == "error" for m in r), timeout_s=60.0)
            time.sleep(1.5)          # a heartbeat of each monitor after the alarm
        finally:
            sim_exit = sims.stop(signal.SIGINT)
            monitor_exit = monitors.stop(signal.SIGINT)
            third_exit = third.stop(signal.SIGINT)
            stderr = monitors.stderr + third.stderr
            sims.close()
            monitors.close()
            third.close()
        diagnostics = recorder.messages("/diagnostics")
    assert (sim_exit, monitor_exit, third_exit) == (0, 0, 0), stderr
    healthy = [status for _, status in monitor_statuses(diagnostics, "gearbox1")]
    assert any("score" in values_of(status) for status in healthy)          # windows judged
    assert {status.level for status in healthy} <= {DiagnosticStatus.OK, DiagnosticStatus.STALE}
    for k in (1, 2, 3):
        statuses = monitor_statuses(diagnostics, f"gearbox{k}")
        assert statuses and all(status.hardware_id == f"gearbox{k}" for _, status in statuses)
        assert int(values_of(statuses[-1][1])["blocks_received"]) > 0
