"""The ``sim`` node as a real process: rate, contiguity, stamps, values, namespacing, parameters,
simulated time and shutdown. The messages are received by a recorder in another process.

One node runs the main scenario (module fixture ``run``), and the tests check what it recorded:
it starts in ``/gearbox1`` with seed 7 and a crack schedule (1.0 mm at t = 2.0125 s, mid-block),
publishes for about 3 s, is sent invalid and read-only parameter values, then a valid crack of
2 mm (as an integer, as ``ros2 param set`` sends it), publishes 1.5 s more and is stopped with
SIGINT.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from ros_harness import ParameterClient, RosProcess, TopicRecorder
from sensor_msgs.msg import PointField

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.block_msg import msg_to_block
from gear_vibration_sim.messages.topics import LEVEL_TOPICS, MessageBuilder, topic_layout
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.nodes.runner import default_gearbox_name
from gear_vibration_sim.nodes.sim_node import blocks_due
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX, CHANNEL_NAMES, SENSOR_CHANNELS
from gear_vibration_sim.numerics.crack_schedule import crack_schedule
from gear_vibration_sim.numerics.engine import SimulationBlock, StreamingEngine
from gear_vibration_sim.numerics.operating import OperatingProfile

NAMESPACE = "/gearbox1"
SEED = 7
#: The node runs at these rates here (not its defaults): the figures below are of a 20 kHz run.
RATE = 20_000.0
BLOCK = 1000
SAMPLE_NS = 10**9 // round(RATE)          # exact at 20 kHz
RATE_ARGS = ["-p", f"sample_rate_hz:={RATE}"]
SCHEDULE_SAMPLE = 40_250                  # 2.0125 s
NODE_MODULE = "gear_vibration_sim.cli.run"
TOPICS = {
    f"{NAMESPACE}/vibration/block": "sensor_msgs/msg/PointCloud2",
    f"{NAMESPACE}/vibration/sensors": "sensor_msgs/msg/PointCloud2",
    **{f"{NAMESPACE}/{topic}": "geometry_msgs/msg/Vector3Stamped" for topic in LEVEL_TOPICS},
    f"{NAMESPACE}/tach": "sensor_msgs/msg/TimeReference",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
BLOCKS = f"{NAMESPACE}/vibration/block"
SENSORS = f"{NAMESPACE}/vibration/sensors"
TRUTH = f"{NAMESPACE}/sim/truth"


def _last_index(received) -> int:
    return int(msg_to_block(received[-1].msg).column("sample_index")[-1]) if received else -1


def _first_index(block) -> int:
    """Sample index of a decoded block's first sample."""
    return int(block.column("sample_index")[0])


def _stamp_ns(topic: str, msg) -> int:
    """Tach pulses by their instant (several share a publish stamp), the rest by header stamp."""
    stamp = msg.time_ref if topic.endswith("tach") else msg.header.stamp
    return stamp.sec * 10**9 + stamp.nanosec


@pytest.fixture(scope="module")
def run():
    """Run the main scenario; returns what was recorded and answered."""
    recorder = TopicRecorder(TOPICS)
    best_effort = TopicRecorder({BLOCKS: TOPICS[BLOCKS]}, qos="sensor_data")
    truth = TopicRecorder({TRUTH: "diagnostic_msgs/msg/DiagnosticArray"})
    node = RosProcess.python_module(NODE_MODULE, [
        "--ros-args", "-r", f"__ns:={NAMESPACE}", "-p", f"seed:={SEED}", *RATE_ARGS,
        "-p", "crack_schedule_times_s:=[2.0125]", "-p", "crack_schedule_depths_mm:=[1.0]",
        # 5 s of blocks: the recorder may fall behind on a busy machine (others run tests too).
        "-p", f"qos_overrides.{BLOCKS}.publisher.depth:=100"])
    try:
        recorder.wait_until(BLOCKS, lambda r: _last_index(r) >= 3 * RATE and len(r) >= 40, timeout_s=30.0)
        with ParameterClient(f"{NAMESPACE}/sim") as client:
            topic_names = client.topic_names()
            publisher_qos = {topic: client.publisher_qos(topic) for topic in TOPICS}
            block_depth = client.get([f"qos_overrides.{BLOCKS}.publisher.depth"])[
                f"qos_overrides.{BLOCKS}.publisher.depth"]
            after_schedule = client.get(["crack_depth_mm", "crack_angle_deg"])
            rejected = {
                "speed_rpm=-5": client.set({"speed_rpm": -5.0})[0],
                "speed_rpm=0": client.set({"speed_rpm": 0.0})[0],
                "crack_depth_mm=9": client.set({"crack_depth_mm": 9.0})[0],
                "sample_rate_hz": client.set({"sample_rate_hz": 10_000.0})[0],
                "schedule lengths": client.set({"crack_schedule_times_s": [5.0, 6.0]})[0],
            }
            rejected_at_index = _last_index(recorder.messages(BLOCKS))
            accepted = client.set({"crack_depth_mm": 2})[0]
            changed_at_index = _last_index(recorder.messages(BLOCKS))
            after_change = client.get(["crack_depth_mm", "speed_rpm"])
        recorder.wait_until(BLOCKS, lambda r: _last_index(r) >= changed_at_index + 1.5 * RATE,
                            timeout_s=20.0)
        best_effort_blocks = best_effort.messages(BLOCKS)
    finally:
        exit_code = node.stop(signal.SIGINT)
        stderr = node.stderr
        node.close()
        messages = {topic: recorder.messages(topic) for topic in TOPICS}
        messages[TRUTH] = truth.messages(TRUTH)
        recorder.close()
        best_effort.close()
        truth.close()
    blocks = [(m.receive_ns, msg_to_block(m.msg), m.msg) for m in messages[BLOCKS]]
    return dict(messages=messages, blocks=blocks, publisher_qos=publisher_qos, block_depth=block_depth,
                topic_names=topic_names, after_schedule=after_schedule, rejected=rejected,
                rejected_at_index=rejected_at_index, accepted=accepted,
                changed_at_index=changed_at_index, after_change=after_change,
                best_effort_blocks=best_effort_blocks, exit_code=exit_code, stderr=stderr)


@pytest.fixture(scope="module")
def reference(run, paper_pair):
    """The same run simulated here: its blocks (with the runtime crack change where the node made
    it), the index of the first block that change affected, and the messages a builder makes of
    the blocks before it."""
    received = run["blocks"]
    n_samples = int(received[-1][1].column("sample_index")[-1]) + 1
    schedule = [(SCHEDULE_SAMPLE, RootCrack.from_mm_deg(1.0, 50.0))]
    unchanged, engine = _simulate(paper_pair, n_samples, schedule)
    by_start = {b.start_index: b for b in unchanged}
    changed = next((_first_index(block) for _, block, _ in received
                    if not np.array_equal(block.samples, by_start[_first_index(block)].columns)), None)
    assert changed is not None, "the runtime crack change never showed in the blocks"
    blocks, _ = _simulate(paper_pair, n_samples, schedule + [(changed, RootCrack.from_mm_deg(2.0, 50.0))])
    first = received[0][1]
    start_ns = first.stamp_ns - _first_index(first) * SAMPLE_NS
    builder = MessageBuilder.for_engine(engine, NAMESPACE.strip("/"), start_ns)
    types = {spec.name: spec.msg_type for spec in topic_layout(RATE, BLOCK)}
    built = [(topic, deserialize_message(data, types[topic]), stamp)
             for block in unchanged if block.start_index < changed
             for topic, data, stamp in builder.build(block)]
    return dict(blocks={b.start_index: b for b in blocks}, changed=changed, built=built)


def _simulate(pair, n_samples, crack_changes):
    """Blocks of BLOCK samples at RATE (the node's here) with seed SEED, the crack changed just
    before the given sample indices; and the engine. Built as the node and ``gear-sim simulate`` build theirs, with the
    healthy crack given (the engine's initial acceleration then differs by 1e-16 relative from an
    engine built with ``crack=None``)."""
    engine = StreamingEngine(pair, seed=SEED, sample_rate_hz=RATE, crack=RootCrack.from_mm_deg(0.0, 50.0))
    blocks, changes = [], list(crack_changes)
    while engine.samples_emitted < n_samples:
        end = engine.samples_emitted + BLOCK
        parts = []
        while changes and changes[0][0] < end:
            index, crack = changes.pop(0)
            parts.append(engine.advance(index - engine.samples_emitted))
            engine.set_crack(crack)
        parts.append(engine.advance(end - engine.samples_emitted))
        blocks.append(SimulationBlock.concatenate(parts))
    return blocks, engine


# --- stream ------------------------------------------------------------------------------------

@pytest.mark.ros
def test_blocks_arrive_at_the_block_rate_and_sample_rate(run):
    receive_s = np.array([receive_ns for receive_ns, _, _ in run["blocks"]]) / 1e9
    first_sample = np.array([_first_index(block) for _, block, _ in run["blocks"]])
    half = len(receive_s) // 2
    assert receive_s[2 * half - 1] - receive_s[0] > 3.0
    # Median over pairs of blocks half a run apart: a moment of lateness (start-up, a busy
    # machine) at either end does not bias it.
    seconds_per_sample = np.median((receive_s[half:2 * half] - receive_s[:half])
                                   / (first_sample[half:2 * half] - first_sample[:half]))
    assert 1.0 / seconds_per_sample == pytest.approx(RATE, rel=0.05)
    assert 1.0 / (seconds_per_sample * BLOCK) == pytest.approx(20.0, rel=0.05)


@pytest.mark.ros
def test_sample_index_is_contiguous_without_gaps_or_repeats(run):
    indices = np.concatenate([block.column("sample_index") for _, block, _ in run["blocks"]])
    np.testing.assert_array_equal(np.diff(indices), 1.0)
    assert all(block.n_samples == BLOCK for _, block, _ in run["blocks"])
    assert len(indices) >= 2.5 * RATE            # whatever the recorder missed at the start


@pytest.mark.ros
def test_first_sample_stamps_are_spaced_by_the_block_duration_and_never_ahead_of_the_clock(run):
    blocks = run["blocks"]
    first_index, first_stamp = _first_index(blocks[0][1]), blocks[0][1].stamp_ns
    for receive_ns, block, _ in blocks:
        assert block.stamp_ns == first_stamp + (_first_index(block) - first_index) * SAMPLE_NS
        # A block is published once its last sample is due, not before.
        assert receive_ns >= block.stamp_ns + 50_000_000 - 1_000_000
        np.testing.assert_allclose(block.column("time_s"), block.column("sample_index") / RATE, rtol=1e-15)
    # Delivery delay past the last sample's due time. Scheduler jitter of a busy machine delays
    # many blocks, but some get through promptly in each half of the run: a stamp one block
    # (50 ms) early, or stamps drifting from the clock, lift every delay.
    delays_ms = np.array([(r - b.stamp_ns - 50_000_000) / 1e6 for r, b, _ in blocks[10:]])
    half = len(delays_ms) // 2
    assert np.percentile(delays_ms[:half], 10) < 35.0 and np.percentile(delays_ms[half:], 10) < 35.0


@pytest.mark.ros
def test_block_messages_name_every_channel_with_its_unit(run):
    _, block, msg = run["blocks"][0]
    assert block.channel_names == CHANNEL_NAMES
    assert {(f.datatype, f.count) for f in msg.fields} == {(PointField.FLOAT64, 1)}
    assert {"mesh_deflection_m", "mesh_force_N", "mesh_stiffness_N_m", "pinion_y_acc_m_s2",
            "gear_theta_acc_rad_s2", "time_s"} <= set(block.channel_names)
    assert msg.header.frame_id == "gearbox1"


@pytest.mark.ros
def test_sensor_messages_carry_the_sensor_channels_of_each_block(run):
    blocks = {block.stamp_ns: block for _, block, _ in run["blocks"]}
    sensors = [msg_to_block(message.msg) for message in run["messages"][SENSORS]]
    columns = [CHANNEL_INDEX[name] for name in SENSOR_CHANNELS]
    matched = [sensor for sensor in sensors if sensor.stamp_ns in blocks]
    assert len(matched) >= 0.9 * len(blocks) > 0
    for sensor in matched:
        assert sensor.channel_names == SENSOR_CHANNELS
        np.testing.assert_array_equal(sensor.samples, blocks[sensor.stamp_ns].samples[:, columns])


@pytest.mark.ros
def test_the_whole_state_comes_from_the_next_block_once_subscribed():
    """Nothing reads the block stream at first: the node builds it only while subscribed, so a
    subscriber that joins gets it from a block whose sensor message it has also published."""
    sensors = TopicRecorder({SENSORS: TOPICS[SENSORS]})
    node = RosProcess.python_module(NODE_MODULE, [
        "--ros-args", "-r", f"__ns:={NAMESPACE}", "-p", f"seed:={SEED}", *RATE_ARGS])
    late = None
    try:
        sensors.wait_until(SENSORS, lambda r: len(r) >= 20, timeout_s=30.0)
        late = TopicRecorder({BLOCKS: TOPICS[BLOCKS]})
        late.wait_until(BLOCKS, lambda r: len(r) >= 10, timeout_s=30.0)
        first_sensor = msg_to_block(sensors.messages(SENSORS)[0].msg)
        blocks = [msg_to_block(message.msg) for message in late.messages(BLOCKS)]
        sensors.wait_until(SENSORS, lambda r: msg_to_block(r[-1].msg).stamp_ns >= blocks[-1].stamp_ns,
                           timeout_s=10.0)
        by_stamp = {block.stamp_ns: block for block in
                    (msg_to_block(message.msg) for message in sensors.messages(SENSORS))}
    finally:
        assert node.stop(signal.SIGINT) == 0
        node.close()
        sensors.close()
        if late is not None:
            late.close()
    assert blocks[0].stamp_ns > first_sensor.stamp_ns
    indices = [_first_index(block) for block in blocks]
    assert all(index % BLOCK == 0 for index in indices) and np.all(np.diff(indices) > 0)
    # Both streams are reliable; on a loaded machine a reader may still fall a second behind.
    twins = [block for block in blocks if block.stamp_ns in by_stamp]
    assert len(twins) >= 0.8 * len(blocks)
    columns = [CHANNEL_INDEX[name] for name in SENSOR_CHANNELS]
    for block in twins:
        np.testing.assert_array_equal(by_stamp[block.stamp_ns].samples, block.samples[:, columns])


@pytest.mark.ros
def test_block_values_equal_the_engine_run_here_with_the_same_seed(run, reference):
    for _, block, _ in run["blocks"]:
        expected = reference["blocks"][_first_index(block)]
        np.testing.assert_array_equal(block.samples, expected.columns)


@pytest.mark.ros
def test_levels_and_tach_equal_the_message_builders(run, reference):
    expected = {(f"{NAMESPACE}/{topic}", _stamp_ns(topic, msg)): msg
                for topic, msg, _ in reference["built"] if topic != "vibration/block"}
    compared = 0
    for topic, received in run["messages"].items():
        for message in received:
            key = (topic, _stamp_ns(topic, message.msg)) if topic not in (BLOCKS, "/diagnostics") else None
            if key in expected:
                assert message.msg == expected[key], topic
                compared += 1
    assert compared >= len(LEVEL_TOPICS) * 60       # 1.5 s or more of each level stream (40 rev/s)
    assert any(topic.endswith("tach") for topic, _ in expected)


# --- parameters --------------------------------------------------------------------------------

@pytest.mark.ros
def test_schedule_changes_the_crack_at_its_sample_and_the_parameters_show_it(run, reference):
    # Values equal to a run that changed the crack at sample 40 250 (mid-block) prove the timing.
    assert reference["changed"] > SCHEDULE_SAMPLE
    assert run["after_schedule"]["crack_depth_mm"] == pytest.approx(1.0)
    assert run["after_schedule"]["crack_angle_deg"] == pytest.approx(50.0)


@pytest.mark.ros
def test_truth_names_the_sample_of_each_crack_change_and_repeats_once_a_second(run, reference):
    received = run["messages"][TRUTH]
    start_ns = run["blocks"][0][1].stamp_ns - _first_index(run["blocks"][0][1]) * SAMPLE_NS
    states = {}
    for m in received:
        values = {kv.key: kv.value for kv in m.msg.status[0].values}
        states.setdefault(int(values["sample_index"]), []).append((values, _stamp_ns(TRUTH, m.msg)))
    changes = sorted(states)
    # The schedule step (mid-block) and the runtime change (at the next block), in that order.
    assert [index for index in changes if index > 0] == [SCHEDULE_SAMPLE, reference["changed"]]
    for index in changes:
        values, stamp_ns = states[index][0]
        assert stamp_ns == start_ns + index * SAMPLE_NS
        assert values["seed"] == str(SEED) and values["speed_rpm"] == "2400"
    assert states[SCHEDULE_SAMPLE][0][0]["crack_depth_mm"] == "1"
    assert states[reference["changed"]][0][0]["crack_depth_mm"] == "2"
    # Repeated once a second (wall clock) with the stamp of the change it repeats: every state
    # held long enough is repeated, and a repeat never moves the stamp.
    repeated = {index: stamps for index, stamps in states.items() if len(stamps) >= 2}
    assert repeated
    for index, stamps in repeated.items():
        assert {stamp for _, stamp in stamps} == {start_ns + index * SAMPLE_NS}
    held_s = (reference["changed"] - SCHEDULE_SAMPLE) * SAMPLE_NS / 1e9
    if held_s >= 2.5:   # the runtime change follows the schedule step after a wall-clock wait
        assert SCHEDULE_SAMPLE in repeated


@pytest.mark.ros
def test_runtime_crack_change_takes_effect_at_the_next_block_and_raises_delta_peaks(run, reference):
    assert run["accepted"].successful, run["accepted"].reason
    assert run["after_change"] == {"crack_depth_mm": 2.0, "speed_rpm": 2400.0}
    changed = reference["changed"]
    # No block received before the request shows the change, and it shows within a second of
    # stream after the answer, however far behind a loaded machine's delivery was then.
    assert run["rejected_at_index"] < changed <= run["changed_at_index"] + RATE
    peaks = {_first_index(b): b.column("mesh_deflection_m").max() for _, b, _ in run["blocks"]}
    before = [p for start, p in peaks.items() if SCHEDULE_SAMPLE + 2 * BLOCK <= start < changed]
    after = [p for start, p in peaks.items() if start >= changed + 2 * BLOCK]
    assert np.mean(after) > 1.15 * np.mean(before)


@pytest.mark.ros
@pytest.mark.parametrize("case, words", [
    ("speed_rpm=-5", ["speed_rpm", "-5", "20000"]),
    ("speed_rpm=0", ["speed_rpm", "0", "10", "20000"]),   # [MIN_SPEED_RPM, MAX_SPEED_RPM]
    ("crack_depth_mm=9", ["crack_depth_mm", "9", "2.382", "50 deg"]),
    ("sample_rate_hz", ["read-only", "sample_rate_hz"]),
    ("schedule lengths", ["crack_schedule_depths_mm", "2 value(s)"]),
])
def test_invalid_values_are_rejected_with_a_reason_naming_parameter_value_and_range(run, case, words):
    result = run["rejected"][case]
    assert not result.successful
    for word in words:
        assert word in result.reason, result.reason


@pytest.mark.ros
def test_node_keeps_publishing_after_rejections(run):
    assert _last_index([m for m in run["messages"][BLOCKS]]) > run["rejected_at_index"] + RATE
    assert run["after_change"]["speed_rpm"] == 2400.0     # the rejected speeds changed nothing


# --- graph, QoS, diagnostics, exit -------------------------------------------------------------

@pytest.mark.ros
def test_topics_are_namespaced_and_diagnostics_absolute(run):
    names = run["topic_names"]
    assert set(TOPICS) <= names
    assert "/vibration/block" not in names and "/gearbox1/diagnostics" not in names


@pytest.mark.ros
def test_publishers_offer_reliable_volatile_qos_and_take_overrides(run):
    offered = {topic: profiles for topic, profiles in run["publisher_qos"].items()}
    for topic, profiles in offered.items():
        profile, = profiles
        assert profile.reliability == ReliabilityPolicy.RELIABLE, topic
        assert profile.durability == DurabilityPolicy.VOLATILE, topic
    # Discovery does not carry the history depth; the override parameter shows the one in use.
    assert run["block_depth"] == 100


@pytest.mark.ros
def test_best_effort_subscriber_receives_the_reliable_stream(run):
    received = [_first_index(msg_to_block(m.msg)) for m in run["best_effort_blocks"]]
    assert len(received) >= 40
    assert np.all(np.diff(received) > 0)


@pytest.mark.ros
def test_diagnostics_report_the_operating_point_at_one_hertz(run):
    arrays = run["messages"]["/diagnostics"]
    assert len(arrays) >= 3
    stamps = [a.msg.header.stamp.sec + a.msg.header.stamp.nanosec * 1e-9 for a in arrays]
    # 1 Hz: the timer runs on a fixed grid, so the typical interval is 1 s; one report may come
    # late while the node is busy (starting up, on a loaded machine), the next then on time.
    assert float(np.median(np.diff(stamps))) == pytest.approx(1.0, rel=0.05)
    status = arrays[-1].msg.status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.hardware_id == "gearbox1" and status.name == "gear_vibration_sim: gearbox1"
    assert {"lag_s", "overruns", "blocks_published", "samples_published", "tach_published",
            "sample_rate_hz", "speed_rpm",
            "torque_Nm", "crack_depth_mm", "crack_angle_deg", "cracked_tooth", "noise_std",
            "cpu_percent"} <= set(values)
    assert values["crack_depth_mm"] == "2" and values["cracked_tooth"] == "0"
    assert int(values["samples_published"]) == BLOCK * int(values["blocks_published"])
    # tach_published counts the pulses sent: between two reports, those stamped at the ends of
    # the blocks published in between (a pulse's header stamp is the end of its block).
    first = next(_values(a.msg.status[0]) for a in arrays
                 if int(_values(a.msg.status[0])["blocks_published"]) > 0)
    start_ns = run["blocks"][0][1].stamp_ns - _first_index(run["blocks"][0][1]) * SAMPLE_NS

    def block_end_ns(report: dict[str, str]) -> int:
        return start_ns + int(report["blocks_published"]) * BLOCK * SAMPLE_NS

    pulses = [m.msg.header.stamp.sec * 10**9 + m.msg.header.stamp.nanosec
              for m in run["messages"][f"{NAMESPACE}/tach"]]
    between = sum(block_end_ns(first) < stamp <= block_end_ns(values) for stamp in pulses)
    assert int(values["tach_published"]) - int(first["tach_published"]) == between > 0
    if status.level != DiagnosticStatus.OK:         # a loaded machine may make the node late
        assert status.level == DiagnosticStatus.WARN
        assert "behind" in status.message or "overrun" in status.message
    else:
        assert float(values["lag_s"]) <= 0.05


@pytest.mark.ros
def test_sigint_ends_the_node_cleanly(run):
    assert run["exit_code"] == 0
    assert "Traceback" not in run["stderr"]


@pytest.mark.ros
def test_sigterm_ends_the_node_cleanly_and_bad_start_values_exit_with_a_message():
    with RosProcess.python_module(NODE_MODULE, ["--ros-args", "-r", "__ns:=/term"]) as node, \
            RosProcess.python_module(NODE_MODULE, ["--ros-args", "-r", "__ns:=/bad1",
                                                   "-p", "crack_depth_mm:=9.0"]) as bad_depth, \
            RosProcess.python_module(NODE_MODULE, ["--ros-args", "-r", "__ns:=/bad2",
                                                   "-p", "speed_rpm:=3000"]) as integer_speed, \
            RosProcess.python_module(NODE_MODULE, ["--ros-args", "-r", "__ns:=/bad3",
                                                   "-p", "speed_wander_time_s:=0.001"]) as bad_profile:
        node.wait_for_output("seed", timeout_s=30.0)
        time.sleep(1.0)
        assert node.stop(signal.SIGTERM) == 0
        assert "Traceback" not in node.stderr
        for bad, words in ((bad_depth, ["crack_depth_mm", "9"]), (integer_speed, ["speed_rpm", "DOUBLE"]),
                           (bad_profile, ["speed_wander_time_s", "0.001"])):
            bad.process.wait(30)
            assert bad.process.returncode == 2
            assert "Traceback" not in bad.stderr
            assert all(word in bad.stderr for word in words), bad.stderr


@pytest.mark.ros
def test_simulated_time_drives_the_stream():
    """With use_sim_time the stream follows /clock (here at twice real time) from its first tick."""
    topic = "/simtime/vibration/block"
    clock_start_ns = 1_000 * 10**9
    with TopicRecorder({topic: TOPICS[BLOCKS]}) as recorder, \
            RosProcess.python_module(NODE_MODULE, ["--ros-args", "-r", "__ns:=/simtime",
                                                   "-p", "use_sim_time:=true", *RATE_ARGS]) as node, \
            ParameterClient("/simtime/sim") as clock:
        now_ns = clock_start_ns
        # The clock runs until the node publishes (a busy machine starts it slowly), then 3 s more.
        first_block_wall, deadline = None, time.monotonic() + 60.0
        while first_block_wall is None or time.monotonic() - first_block_wall < 3.0:
            now_ns += 20_000_000                     # 20 ms of simulated time per 10 ms
            clock.publish_clock(now_ns)
            time.sleep(0.01)
            if first_block_wall is None and recorder.messages(topic):
                first_block_wall = time.monotonic()
            assert time.monotonic() < deadline, "no blocks on simulated time"
        # Wait for the blocks the last clock reading made due (a busy machine delays them), then a
        # little longer for any that should not come.
        recorder.wait_until(topic, lambda r: bool(r) and (now_ns - _run_start_ns(r)) / 1e9
                            - (_last_index(r) + 1) / RATE < 0.05, timeout_s=30.0)
        time.sleep(0.5)
        received = recorder.messages(topic)
        assert node.running()
    start_ns = _run_start_ns(received)
    published_s = (_last_index(received) + 1) / RATE
    # Every block the last clock reading made due, and no more: within one block.
    assert 0.0 <= (now_ns - start_ns) / 1e9 - published_s < 0.05, (start_ns, now_ns, published_s)
    assert clock_start_ns <= start_ns < now_ns - 2 * 10**9


def _run_start_ns(received) -> int:
    """Stamp of sample 0, from the first block received."""
    first = msg_to_block(received[0].msg)
    return first.stamp_ns - _first_index(first) * SAMPLE_NS


# --- pure functions ----------------------------------------------------------------------------

def test_blocks_due_counts_whole_blocks_from_the_clock():
    from fractions import Fraction
    rate = Fraction(20_000)
    assert blocks_due(-5, rate, BLOCK) == 0
    assert blocks_due(49_999_999, rate, BLOCK) == 0
    assert blocks_due(50_000_000, rate, BLOCK) == 1
    assert blocks_due(3600 * 10**9, rate, BLOCK) == 72_000       # exact after an hour
    assert blocks_due(10**9, Fraction(44_100), 2205) == 20


def test_crack_schedule_validation_names_the_entry():
    profile = StreamingEngine(load_gear_pair(), noise_std=0.0).mesh_stiffness_model.pinion_profile
    changes = crack_schedule([0.1, 0.5], [0.5, 1.0], [], default_angle_deg=50.0, tooth=3,
                             sample_rate_hz=RATE, profile=profile)
    assert [(c.sample_index, c.crack.depth_mm, c.crack.tooth) for c in changes] == [
        (2000, 0.5, 3), (10000, 1.0, 3)]
    with pytest.raises(ParameterError, match=r"crack_schedule_depths_mm\[1\] = 3\.0"):
        crack_schedule([0.1, 0.5], [0.5, 3.0], [], default_angle_deg=50.0, tooth=0,
                       sample_rate_hz=RATE, profile=profile)
    with pytest.raises(ParameterError, match="non-decreasing"):
        crack_schedule([0.5, 0.1], [0.5, 1.0], [], default_angle_deg=50.0, tooth=0,
                       sample_rate_hz=RATE, profile=profile)
    with pytest.raises(ParameterError, match="crack_schedule_angles_deg"):
        crack_schedule([0.1], [0.5], [50.0, 60.0], default_angle_deg=50.0, tooth=0,
                       sample_rate_hz=RATE, profile=profile)


def test_gearbox_name_defaults_to_the_namespace():
    assert default_gearbox_name("/") == "gearbox"
    assert default_gearbox_name("/gearbox1") == "gearbox1"
    assert default_gearbox_name("/plant/gb2") == "plant/gb2"


@pytest.mark.ros
def test_operating_profile_parameters_make_the_speed_wander_within_its_band():
    """The profile's parameters reach the engine: the speed, read from the pinion angle of the
    blocks, varies within its band, and the blocks equal an engine run here with the same seed."""
    topic = "/wander/vibration/block"
    profile = dict(speed_wander_fraction=0.01, speed_wander_time_s=0.1, speed_jitter_fraction=0.001,
                   speed_jitter_time_s=0.02, torque_band_fraction=0.05, torque_time_s=0.1)
    arguments = [a for name, value in profile.items() for a in ("-p", f"{name}:={value!r}")]
    with TopicRecorder({topic: TOPICS[BLOCKS]}) as recorder, \
            RosProcess.python_module(NODE_MODULE, ["--ros-args", "-r", "__ns:=/wander", "-p", f"seed:={SEED}",
                                                   *RATE_ARGS, *arguments]):
        recorder.wait_until(topic, lambda r: _last_index(r) >= RATE, timeout_s=30.0)
        blocks = [msg_to_block(m.msg) for m in recorder.messages(topic)]
    first = _first_index(blocks[0])
    samples = np.concatenate([b.samples for b in blocks])
    assert np.array_equal(samples[:, 0], np.arange(first, first + len(samples)))    # contiguous
    step = np.mod(np.diff(samples[:, CHANNEL_INDEX["pinion_angle_rad"]]), 2 * math.pi)
    rpm = step * RATE * 30.0 / math.pi
    band = (profile["speed_wander_fraction"] + profile["speed_jitter_fraction"]) * 2400.0
    assert np.all(np.abs(rpm - 2400.0) <= band) and np.ptp(rpm) > 0.1 * band
    engine = StreamingEngine(load_gear_pair(), sample_rate_hz=RATE, seed=SEED, profile=OperatingProfile(**profile))
    engine.advance(first)
    assert np.array_equal(engine.advance(len(samples)).columns, samples)


SLOW_SUBSCRIBER = """
import json, sys, time
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

def rss_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024

rclpy.init()
node = rclpy.create_node("slow_subscriber")
times = []
def on_block(msg):
    times.append(time.monotonic())
    time.sleep(0.25)                      # a consumer that takes four blocks a second
node.create_subscription(PointCloud2, sys.argv[1], on_block,
                         QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE))
rss = []
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
    if times:
        rss.append((time.monotonic() - times[0], rss_mb()))
print(json.dumps({"received": len(times), "span_s": times[-1] - times[0] if times else 0.0,
                  "rss": rss}))
"""


def _values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for {pid}")


def test_a_slow_reliable_subscriber_neither_slows_the_simulator_nor_grows_a_queue():
    """A reliable subscriber that takes a quarter of the blocks it is sent: the simulator keeps
    real time (its reported lag), neither process grows (keep-last histories drop what the
    consumer cannot take), and the consumer gets the newest blocks, not a backlog."""
    namespace = "/slow_consumer"
    topic = f"{namespace}/vibration/block"
    with TopicRecorder({"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}) as statuses, \
            RosProcess.python_module(NODE_MODULE, ["--ros-args", "-r", f"__ns:={namespace}"]) as sim, \
            RosProcess([sys.executable, "-c", SLOW_SUBSCRIBER, topic, "25"]) as slow:
        statuses.wait_until("/diagnostics", lambda r: any(
            s.hardware_id == "slow_consumer" and _values(s).get("blocks_published", "0") != "0"
            for m in r for s in m.msg.status), timeout_s=60.0)
        time.sleep(5.0)
        sim_rss_early = _rss_mb(sim.pid)
        assert slow.process.wait(60) == 0, slow.stderr
        sim_rss_late = _rss_mb(sim.pid)
        lags = [float(_values(s)["lag_s"]) for m in statuses.messages("/diagnostics")
                for s in m.msg.status if s.hardware_id == "slow_consumer" and "lag_s" in _values(s)]
        report = json.loads(slow.stdout)
    # Slow indeed: about four blocks a second of the twenty sent.
    assert 0 < report["received"] < 0.5 * 20 * report["span_s"]
    assert sim_rss_late - sim_rss_early < 20.0
    consumer_rss = [mb for t, mb in report["rss"] if t >= 5.0]
    assert consumer_rss and max(consumer_rss) - consumer_rss[0] < 20.0
    assert lags and np.median(lags) < 0.2
