"""The MCAP player against a subscriber in another process, over real DDS.

Recordings with known log times are written with ``BagWriter``; ``python -m gear_monitor.cli.main
replay`` plays them to a listener process (this file run as a script) that notes the monotonic
receive time of every message and of every ``/clock``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_harness import RosProcess

from gear_monitor.nodes.player import Timeline, publisher_qos
from gear_vibration_sim.bag.writer import BagWriter

pytestmark = pytest.mark.ros

TOPIC_A, TOPIC_B = "/play_test/a", "/play_test/b"
START_NS = 1_700_000_000_000_000_000
_LISTENING_LINE = "LISTENING"
#: Discovery of a new process can take one Fast DDS announcement period (~3 s): wait for it.
WAIT_FOR_LISTENER = ("--wait-for-subscribers", "1", "--delay", "0.2")


def recorded_times() -> tuple[np.ndarray, np.ndarray]:
    """Log times of A (irregular, 5-35 ms apart, ~3 s) and B (every 300 ms), ns."""
    steps = np.random.default_rng(7).uniform(5e6, 35e6, 149).round().astype(np.int64)
    a = START_NS + np.concatenate([[0], np.cumsum(steps)])
    b = START_NS + 150_000_000 + 300_000_000 * np.arange(10, dtype=np.int64)
    return a, b


def write_recording(path: Path, chunk_size: int = 1024 * 1024) -> Path:
    from std_msgs.msg import Int64, String

    a, b = recorded_times()
    events = sorted([(t, TOPIC_A, Int64(data=k)) for k, t in enumerate(a.tolist())]
                    + [(t, TOPIC_B, String(data=f"b{k}")) for k, t in enumerate(b.tolist())],
                    key=lambda e: e[0])
    with BagWriter(path, chunk_size=chunk_size) as bag:
        bag.add_topic(TOPIC_A, "std_msgs/msg/Int64")
        bag.add_topic(TOPIC_B, "std_msgs/msg/String")
        for t, name, msg in events:
            bag.write(name, msg, t)
    return path


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return write_recording(tmp_path_factory.mktemp("play") / "known.mcap")


# --- the listener process ------------------------------------------------------------------------

def _listen(idle_s: float, timeout_s: float) -> int:
    """Note receive times until ``idle_s`` without a message (after the first) or a signal."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Int64, String

    stop = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    node = rclpy.create_node("test_listener")
    received: dict[str, list] = {TOPIC_A: [], TOPIC_B: [], "/clock": []}

    def note(name, value):
        return lambda msg: received[name].append((time.monotonic_ns(), value(msg)))

    node.create_subscription(Int64, TOPIC_A, note(TOPIC_A, lambda m: m.data), 1000)
    node.create_subscription(String, TOPIC_B, note(TOPIC_B, lambda m: m.data), 1000)
    node.create_subscription(Clock, "/clock", note(
        "/clock", lambda m: m.clock.sec * 1_000_000_000 + m.clock.nanosec),
        QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print(_LISTENING_LINE, flush=True)
    deadline = time.monotonic_ns() + timeout_s * 1e9
    while not stop and time.monotonic_ns() < deadline:
        executor.spin_once(timeout_sec=0.05)
        last = max((v[-1][0] for v in received.values() if v), default=None)
        if last is not None and time.monotonic_ns() - last > idle_s * 1e9:
            break
    print(json.dumps(received), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


class Listener:
    """The listener process; :meth:`result` waits for it and parses what it received."""

    def __init__(self, idle_s: float = 1.0, timeout_s: float = 30.0):
        self.process = RosProcess([sys.executable, str(Path(__file__).resolve()), str(idle_s),
                                   str(timeout_s)])
        self.process.wait_for_output(_LISTENING_LINE, 30.0, stream="stdout")

    def result(self, timeout_s: float = 40.0) -> dict[str, np.ndarray]:
        self.process.process.wait(timeout_s)
        data = json.loads(self.process.stdout.splitlines()[-1])
        return {name: np.array(values, dtype=object).reshape(-1, 2) for name, values in data.items()}

    def __enter__(self) -> Listener:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.process.close()


def replay(*args: str) -> RosProcess:
    return RosProcess.python_module("gear_monitor.cli.main", ["replay", *args])


def assert_clean(process: RosProcess) -> None:
    assert "Traceback" not in process.stderr, process.stderr


def timing_errors_ms(received: np.ndarray, log_times: np.ndarray, rate: float) -> np.ndarray:
    """Achieved minus recorded (scaled) inter-message intervals, ms."""
    achieved = np.diff(received[:, 0].astype(np.int64))
    return (achieved - np.diff(log_times) / rate) / 1e6


def drift_ms(received: np.ndarray, log_times: np.ndarray, rate: float) -> float:
    """Median offset (receive time minus scaled log time) of the last third of the messages minus
    that of the first third, ms: medians, so that a few messages a busy machine delays do not
    count, while a player that falls behind or runs ahead does."""
    offsets = (received[:, 0].astype(np.int64) - (log_times - log_times[0]) / rate) / 1e6
    third = len(offsets) // 3
    return float(np.median(offsets[-third:]) - np.median(offsets[:third]))


# --- timing, rate, filters, clock ----------------------------------------------------------------

def test_replay_reproduces_recorded_timing_and_ends_with_0(recording):
    a, b = recorded_times()
    with Listener() as listener:
        player = replay(str(recording), *WAIT_FOR_LISTENER)
        assert player.process.wait(30) == 0, player.stderr
        got = listener.result()
    assert_clean(player)
    assert list(got[TOPIC_A][:, 1]) == list(range(len(a)))
    assert list(got[TOPIC_B][:, 1]) == [f"b{k}" for k in range(len(b))]
    # Intervals are 5-35 ms (20 ms on average, the error of a player that does not pace); the
    # bound leaves room for the scheduler of a loaded 2-core machine.
    errors = np.abs(timing_errors_ms(got[TOPIC_A], a, 1.0))
    assert np.percentile(errors, 50) < 5.0, errors
    # No drift over the 3 s recording.
    assert abs(drift_ms(got[TOPIC_A], a, 1.0)) < 10.0
    assert len(got["/clock"]) == 0


def test_rate_topics_offset_and_clock(recording):
    a, _ = recorded_times()
    with Listener() as listener:
        player = replay(str(recording), "--rate", "2", "--topics", TOPIC_A, "--start-offset", "1.0",
                        "--clock", *WAIT_FOR_LISTENER)
        assert player.process.wait(30) == 0, player.stderr
        got = listener.result()
    assert_clean(player)
    played = a[a >= START_NS + 1_000_000_000]
    assert list(got[TOPIC_A][:, 1]) == list(range(len(a) - len(played), len(a)))
    assert len(got[TOPIC_B]) == 0
    span_ms = (got[TOPIC_A][-1, 0] - got[TOPIC_A][0, 0]) / 1e6
    assert abs(drift_ms(got[TOPIC_A], played, 2.0)) < 10.0
    assert np.percentile(np.abs(timing_errors_ms(got[TOPIC_A], played, 2.0)), 50) < 5.0
    clock = got["/clock"][:, 1].astype(np.int64)
    # One /clock before each message, and ticks between them on the 100 Hz grid (20 ms of
    # recording time at rate 2), holding recording time from the offset on. A busy machine makes
    # the player oversleep and skip grid points, so their count is checked only loosely.
    assert set(played.tolist()) <= set(clock.tolist())
    ticks = clock[~np.isin(clock, played)]
    assert len(ticks) >= 0.5 * 100 * span_ms / 1e3
    phase = (ticks - ticks[0]) % 20_000_000
    assert np.all((phase < 1_000) | (phase > 20_000_000 - 1_000)), phase
    assert np.all(np.diff(clock) >= 0)
    assert START_NS + 1_000_000_000 <= clock[0] and clock[-1] == a[-1]
    # Recording time advances at twice the wall-clock rate: the median over pairs of ticks half
    # the playback apart, so that ticks a busy machine delays at either end do not bias it.
    wall = got["/clock"][:, 0].astype(np.int64)
    half = len(clock) // 2
    rates = (clock[half:2 * half] - clock[:half]) / (wall[half:2 * half] - wall[:half])
    assert np.median(rates) == pytest.approx(2.0, abs=0.05)


def test_recorder_on_the_players_clock_logs_the_recorded_times(recording, tmp_path):
    """--clock drives a use_sim_time node: the recorder, whose log_time is its node clock."""
    from gear_vibration_sim.bag.reader import BagReader

    a, _ = recorded_times()
    path = tmp_path / "sim_time.mcap"
    with RosProcess.python_module("gear_monitor.cli.main", [
            "record", "-o", str(path), "--topics", TOPIC_A,
            "--ros-args", "-p", "use_sim_time:=true"]) as recorder:
        player = replay(str(recording), "--clock", "--topics", TOPIC_A, *WAIT_FOR_LISTENER)
        assert player.process.wait(30) == 0, player.stderr
        assert recorder.stop(signal.SIGINT) == 0, recorder.stderr
    with BagReader(path) as reader:
        logged = np.array([m.log_time_ns for m in reader.messages(deserialize=False)])
    assert len(logged) == len(a)
    error_ms = np.abs(logged - a) / 1e6
    assert np.median(error_ms) < 1.0 and error_ms.max() < 50.0, error_ms


def test_loop_plays_again_and_sigterm_exits_0(recording):
    a, _ = recorded_times()
    tail = int(np.sum(a >= START_NS + 2_500_000_000))
    with Listener() as listener:
        player = replay(str(recording), "--loop", "--start-offset", "2.5", "--topics", TOPIC_A,
                        *WAIT_FOR_LISTENER)
        player.wait_for_output("playing", 30.0)
        time.sleep(5.0)  # discovery (up to ~3 s), then passes of ~0.5 s
        assert player.running(), player.stderr
        assert player.stop(signal.SIGTERM, timeout_s=5) == 0, player.stderr
        got = listener.result()
    assert_clean(player)
    ids = list(got[TOPIC_A][:, 1])
    restarts = sum(1 for x, y in zip(ids, ids[1:]) if y < x)
    assert restarts >= 2 and len(ids) > 2 * tail
    assert ids[:tail] == list(range(len(a) - tail, len(a)))


def test_sigint_stops_playback_promptly_with_0(recording):
    player = replay(str(recording), "--delay", "0")
    try:
        player.wait_for_output("playing", 30.0)
        time.sleep(0.5)
        started = time.monotonic()
        assert player.stop(signal.SIGINT, timeout_s=5) == 0, player.stderr
        # Well before the 2.5 s of the recording left would have played.
        assert time.monotonic() - started < 2.0
        assert_clean(player)
    finally:
        player.close()


# --- bad files -----------------------------------------------------------------------------------

def _non_ros_mcap(path: Path) -> None:
    from mcap.writer import Writer
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="test")
        schema = writer.register_schema("Thing", "jsonschema", b"{}")
        channel = writer.register_channel("/thing", "json", schema)
        writer.add_message(channel, 1, b"{}", 1)
        writer.finish()


def _truncated(path: Path) -> None:
    write_recording(path.with_name("whole.mcap"), chunk_size=512)
    data = path.with_name("whole.mcap").read_bytes()
    path.write_bytes(data[:len(data) * 6 // 10])


BAD_FILES = {
    "missing": (lambda path: None, "does not exist"),
    "empty": (lambda path: path.write_bytes(b""), "empty"),
    "random": (lambda path: path.write_bytes(os.urandom(4096)), "not an MCAP file"),
    "truncated": (_truncated, "--recover"),
    "not_ros2": (_non_ros_mcap, "profile"),
    "directory": (lambda path: path.mkdir(), "directory"),
}


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_bad_file_gives_a_clear_error_and_status_2(tmp_path, kind):
    make, expected = BAD_FILES[kind]
    path = tmp_path / "bad.mcap"
    make(path)
    player = replay(str(path))
    try:
        assert player.process.wait(30) == 2
        assert expected in player.stderr and "replay: error:" in player.stderr, player.stderr
        assert_clean(player)
    finally:
        player.close()


def test_truncated_file_plays_with_recover(tmp_path):
    path = tmp_path / "cut.mcap"
    _truncated(path)
    player = replay(str(path), "--recover", "--rate", "50", "--delay", "0")
    try:
        assert player.process.wait(30) == 0, player.stderr
        published = int(player.stderr.rsplit("published ", 1)[1].split()[0])
        assert 0 < published < 160
    finally:
        player.close()


# --- pure functions ------------------------------------------------------------------------------

def test_timeline_maps_both_ways_without_accumulating():
    timeline = Timeline(bag_origin_ns=10**18, wall_origin_ns=5_000, rate=2.0)
    assert timeline.due(10**18 + 3_600 * 10**9) == 5_000 + 1_800 * 10**9
    assert timeline.bag_time(5_000 + 10**9) == 10**18 + 2 * 10**9


def test_publisher_qos_serves_every_subscriber_of_the_recorded_publishers():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    assert publisher_qos([]).reliability == ReliabilityPolicy.RELIABLE
    best_effort = publisher_qos([qos_profile_sensor_data], depth=3)
    assert (best_effort.reliability, best_effort.depth) == (ReliabilityPolicy.BEST_EFFORT, 3)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.BEST_EFFORT)
    mixed = publisher_qos([qos_profile_sensor_data, latched, QoSProfile(depth=10)])
    assert (mixed.reliability, mixed.durability) == (ReliabilityPolicy.RELIABLE,
                                                     DurabilityPolicy.TRANSIENT_LOCAL)


def _main() -> int:
    parser = argparse.ArgumentParser(description="listener process of tests/test_player.py")
    parser.add_argument("idle_s", type=float)
    parser.add_argument("timeout_s", type=float)
    args = parser.parse_args()
    return _listen(args.idle_s, args.timeout_s)


if __name__ == "__main__":
    sys.exit(_main())
