"""Topic layout, the messages built from sample blocks, and offline MCAP runs (no ROS processes)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.highlevel import AnyReader
from rosbags_cdr import rosbags_cdr
from sensor_msgs.msg import PointCloud2, TimeReference

from gear_vibration_sim.bag.errors import BagExistsError
from gear_vibration_sim.bag.qos import qos_profiles_from_yaml
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.messages.block_msg import msg_to_block
from gear_vibration_sim.messages.run_writer import McapRunWriter, write_mcap
from gear_vibration_sim.messages.topics import (
    BLOCK_TOPIC,
    DIAGNOSTICS_TOPIC,
    LEVEL_TOPICS,
    SENSOR_FALLBACK_S,
    SENSOR_TOPIC,
    TACH_TOPIC,
    BlockSequenceError,
    MessageBuilder,
    TimeReferenceCdr,
    Vector3StampedCdr,
    level_topic,
    published_topics,
    stream_to_read,
    stream_topic,
    topic_layout,
)
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.nodes.qos import rclpy_profile
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX, CHANNEL_NAMES, SENSOR_CHANNELS
from gear_vibration_sim.numerics.engine import SimulationBlock, StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_SAMPLE_RATE_HZ,
    samples_per_block,
)
from gear_vibration_sim.numerics.revolution_levels import LEVEL_CHANNELS

RATE = DEFAULT_SAMPLE_RATE_HZ                     # the engine's, as the node's, default output rate
BLOCK = samples_per_block(RATE)   # samples per 50 ms block
START_NS = 1_700_000_000_123_456_789


def _stamp_ns(samples: float) -> int:
    """START_NS plus the instant ``samples`` samples (at RATE) into the run, rounded half up to the ns."""
    return START_NS + math.floor(Fraction(samples) * 10**9 / Fraction(RATE) + Fraction(1, 2))


def _builder(rate: float = RATE, start_ns: int = START_NS) -> MessageBuilder:
    return MessageBuilder("gb7", start_ns, sample_rate_hz=rate)


def _synthetic_block(start: int, columns: np.ndarray, rate: float = RATE) -> SimulationBlock:
    return SimulationBlock(start, rate, columns, np.zeros((len(columns), 6)))


_TYPES = {spec.name: spec.msg_type for spec in topic_layout(RATE, BLOCK)}


def _by_topic(messages, topic):
    """The decoded messages of ``topic`` with their stamps, from a builder's output."""
    return [(deserialize_message(data, _TYPES[name]), stamp) for name, data, stamp in messages
            if name == topic]


@pytest.fixture(scope="module")
def engine_blocks(paper_pair):
    """0.2 s of a cracked engine at the default rate, in 50 ms blocks."""
    engine = StreamingEngine(paper_pair, seed=11, crack=RootCrack.from_mm_deg(1.0, 50.0))
    assert engine.sample_rate == RATE
    return [engine.advance(BLOCK) for _ in range(4)]


def test_topics_are_relative_except_diagnostics_and_qos_is_reliable_with_one_second_of_history():
    layout = {spec.name: spec for spec in topic_layout(RATE, BLOCK)}
    levels = {f"dashboard/levels/{name}": Vector3Stamped for name in (
        "pinion_x_acc_m_s2", "pinion_y_acc_m_s2", "pinion_theta_acc_rad_s2",
        "gear_x_acc_m_s2", "gear_y_acc_m_s2", "gear_theta_acc_rad_s2", "mesh_deflection_m")}
    assert {name: spec.msg_type for name, spec in layout.items()} == {
        "vibration/block": PointCloud2, "vibration/sensors": PointCloud2, **levels,
        "tach": TimeReference, "/diagnostics": DiagnosticArray, "sim/truth": DiagnosticArray}
    assert published_topics() == tuple(layout)
    for spec in layout.values():
        offered = rclpy_profile(spec.qos)               # what the node offers
        assert offered.reliability == ReliabilityPolicy.RELIABLE
        assert offered.history == HistoryPolicy.KEEP_LAST
        assert offered.durability == (DurabilityPolicy.TRANSIENT_LOCAL if spec.name == "sim/truth"
                                      else DurabilityPolicy.VOLATILE)
        assert offered.depth == spec.qos.depth
    assert layout["sim/truth"].qos.depth == 1
    assert layout[BLOCK_TOPIC].qos.depth == layout[SENSOR_TOPIC].qos.depth == 20   # 1 s of 50 ms blocks
    for topic in (TACH_TOPIC, *LEVEL_TOPICS):
        assert layout[topic].qos.depth == 334               # 1 s of revolutions at 20 000 rpm


def test_block_message_holds_the_block_stamped_at_its_first_sample(engine_blocks):
    builder = _builder()
    for block in engine_blocks:
        (msg, stamp), = _by_topic(builder.build(block), BLOCK_TOPIC)
        decoded = msg_to_block(msg)
        assert decoded.channel_names == CHANNEL_NAMES
        np.testing.assert_array_equal(decoded.samples, block.columns)
        assert stamp == decoded.stamp_ns == _stamp_ns(block.start_index)
        assert decoded.frame_id == "gb7"


def test_sensor_message_holds_the_sensor_channels_of_the_block_in_one_dds_fragment(engine_blocks):
    builder = _builder()
    columns = [CHANNEL_INDEX[name] for name in SENSOR_CHANNELS]
    for block in engine_blocks:
        messages = builder.build(block)
        assert [name for name, _, _ in messages[:2]] == [BLOCK_TOPIC, SENSOR_TOPIC]
        (msg, stamp), = _by_topic(messages, SENSOR_TOPIC)
        decoded = msg_to_block(msg)
        assert decoded.channel_names == SENSOR_CHANNELS
        np.testing.assert_array_equal(decoded.samples, block.columns[:, columns])
        assert stamp == decoded.stamp_ns == _stamp_ns(block.start_index)
        assert decoded.frame_id == "gb7"
        assert len(messages[1][1]) < 64000 < len(messages[0][1])
    assert {"pinion_angle_rad", "pinion_y_acc_m_s2"} <= set(SENSOR_CHANNELS)
    assert stream_topic("pinion_y_acc_m_s2") == SENSOR_TOPIC
    assert stream_topic("mesh_force_N") == BLOCK_TOPIC


def test_a_reader_falls_back_to_the_block_stream_only_for_a_sensor_channel_without_sensors():
    wait = SENSOR_FALLBACK_S
    assert stream_to_read("pinion_y_acc_m_s2", sensors_published=False, sensorless_s=wait) == BLOCK_TOPIC
    assert stream_to_read("gear_y_acc_m_s2", sensors_published=False, sensorless_s=0.99 * wait) == SENSOR_TOPIC
    assert stream_to_read("pinion_y_acc_m_s2", sensors_published=True, sensorless_s=10 * wait) == SENSOR_TOPIC
    assert stream_to_read("mesh_force_N", sensors_published=True, sensorless_s=0.0) == BLOCK_TOPIC


def test_without_the_state_only_the_block_message_is_left_out(engine_blocks):
    full, lean = _builder(), _builder()
    for block in engine_blocks:
        expected = [message for message in full.build(block) if message[0] != BLOCK_TOPIC]
        assert lean.build(block, state=False) == expected


def test_stamps_are_exact_over_long_runs():
    # 1e10 samples at 44.1 kHz: k * 1e9 / rate in floats would be off by microseconds.
    builder = _builder(rate=44_100.0, start_ns=0)
    k = 10**10
    assert builder.sample_stamp_ns(k) == (k * 10**9 * 2 + 44_100) // (2 * 44_100)


def _revolution_block(samples_per_revolution: list[int], rng) -> np.ndarray:
    """Random channels whose pinion angle wraps after each given number of samples (the first
    revolution starts at angle 0)."""
    angles = np.concatenate([np.linspace(0.0, 2 * math.pi, n, endpoint=False)
                             for n in samples_per_revolution])
    columns = rng.standard_normal((len(angles), len(CHANNEL_NAMES)))
    columns[:, CHANNEL_INDEX["pinion_angle_rad"]] = angles
    return columns


def test_levels_are_rms_peak_and_crest_factor_of_each_revolution_stamped_at_its_end():
    rng = np.random.default_rng(3)
    lengths = [640, 597, 701, 650]              # four revolutions at slightly different speeds
    columns = _revolution_block(lengths, rng)
    columns[:3, CHANNEL_INDEX["mesh_deflection_m"]] = [7.0, -9.0, 1.0]   # a peak, and its sign
    messages = _builder().build(_synthetic_block(0, columns))
    pulses = [msg.time_ref for msg, _ in _by_topic(messages, TACH_TOPIC)]
    assert len(pulses) == 4                     # at samples 0, 640, 1237, 1938
    ends = np.cumsum(lengths)
    for channel, topic in zip(LEVEL_CHANNELS, LEVEL_TOPICS):
        assert topic == level_topic(channel) == f"dashboard/levels/{channel}"
        levels = _by_topic(messages, topic)
        assert len(levels) == 3                 # the fourth revolution is still in progress
        for k, (msg, stamp) in enumerate(levels):
            x = columns[ends[k] - lengths[k]:ends[k], CHANNEL_INDEX[channel]]
            rms, peak = math.sqrt(np.mean(x * x)), np.max(np.abs(x))
            assert (msg.vector.x, msg.vector.y, msg.vector.z) == pytest.approx(
                (rms, peak, peak / rms), rel=1e-12)
            # Stamped at the pulse that ends the revolution (that starts the next one).
            end = pulses[k + 1]
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (end.sec, end.nanosec)
            assert stamp == end.sec * 10**9 + end.nanosec
            assert msg.header.frame_id == "gb7"
    first_mesh, _ = _by_topic(messages, level_topic("mesh_deflection_m"))[0]
    assert first_mesh.vector.y == 9.0


def test_a_channel_that_is_zero_throughout_has_no_crest_factor():
    columns = _revolution_block([100, 100], np.random.default_rng(1))
    columns[:, CHANNEL_INDEX["pinion_x_acc_m_s2"]] = 0.0          # e.g. x without friction
    (msg, _), = _by_topic(_builder().build(_synthetic_block(0, columns)),
                          level_topic("pinion_x_acc_m_s2"))
    assert (msg.vector.x, msg.vector.y) == (0.0, 0.0) and math.isnan(msg.vector.z)


def test_levels_of_a_run_that_does_not_start_at_angle_zero_begin_at_its_first_pulse():
    columns = _revolution_block([300, 400, 500], np.random.default_rng(2))[120:]   # starts mid-revolution
    messages = _builder().build(_synthetic_block(0, columns))
    assert len(_by_topic(messages, TACH_TOPIC)) == 2
    (msg, _), = _by_topic(messages, LEVEL_TOPICS[1])                   # only the 400-sample one
    x = columns[180:580, CHANNEL_INDEX[LEVEL_CHANNELS[1]]]
    assert msg.vector.x == pytest.approx(math.sqrt(np.mean(x * x)), rel=1e-12)


@pytest.mark.parametrize("speed_rpm, torque_Nm", [(1500.0, 0.62), (2400.0, 0.62), (3600.0, 1.5)])
def test_a_cracked_tooth_raises_the_peak_mesh_deflection_not_its_rms(paper_pair, speed_rpm, torque_Nm):
    """What peak delta is there for: the cracked tooth's extra compliance deepens the deflection
    once per revolution, which the revolution's peak shows and its RMS hardly does."""
    def levels(crack_mm: float) -> np.ndarray:
        engine = StreamingEngine(paper_pair, seed=4, noise_std=0.0, speed_rpm=speed_rpm,
                                 torque_Nm=torque_Nm, crack=RootCrack.from_mm_deg(crack_mm, 50.0))
        builder = MessageBuilder.for_engine(engine, "gb", 0)
        messages = [m for _ in range(16) for m in builder.build(engine.advance(BLOCK))]
        rows = [(msg.vector.x, msg.vector.y, msg.vector.z)
                for msg, _ in _by_topic(messages, level_topic("mesh_deflection_m"))]
        return np.median(rows[3:], axis=0)             # past the start-up transient
    rms_ratio, peak_ratio, crest_ratio = levels(1.5) / levels(0.0)
    assert peak_ratio > 1.04 and crest_ratio > 1.04
    assert abs(rms_ratio - 1.0) < 0.02


def test_levels_and_tach_do_not_depend_on_how_the_run_is_cut_into_blocks(engine_blocks):
    whole = np.concatenate([b.columns for b in engine_blocks])
    in_one = _builder().build(_synthetic_block(0, whole))
    cut_builder, in_pieces, start = _builder(), [], 0
    # Revolutions straddle blocks, wraps fall anywhere.
    for size in (7, BLOCK - 7, 1, 1, 2 * BLOCK - 2, 13, BLOCK - 13):
        in_pieces += cut_builder.build(_synthetic_block(start, whole[start:start + size]))
        start += size
    for topic in LEVEL_TOPICS:
        one, pieces = _by_topic(in_one, topic), _by_topic(in_pieces, topic)
        assert len(one) == len(pieces) == 7         # 8 revolutions start in 0.2 s, 7 end
        assert [stamp for _, stamp in one] == [stamp for _, stamp in pieces]
        assert [msg for msg, _ in one] == [msg for msg, _ in pieces]      # exactly
    one = [msg.time_ref for msg, _ in _by_topic(in_one, TACH_TOPIC)]
    pieces = [msg.time_ref for msg, _ in _by_topic(in_pieces, TACH_TOPIC)]
    assert one == pieces and len(one) == 8           # 40 rev/s for 0.2 s


def test_levels_left_out_for_some_blocks_resume_at_the_next_whole_revolution(engine_blocks):
    """What the node does while no one subscribes to a level topic: the blocks are built without
    levels, and once levels are wanted again the first revolution reported is the first that
    starts after that, with the same levels and stamp as in an uninterrupted run."""
    whole = np.concatenate([b.columns for b in engine_blocks])
    reference = _builder().build(_synthetic_block(0, whole))
    builder, built = _builder(), []
    for k, block in enumerate(engine_blocks):
        built += builder.build(block, levels=k != 1)     # the second block without levels
    pulse_ns = [msg.time_ref.sec * 10**9 + msg.time_ref.nanosec
                for msg, _ in _by_topic(reference, TACH_TOPIC)]
    for topic in LEVEL_TOPICS:
        full, resumed = _by_topic(reference, topic), _by_topic(built, topic)
        # Revolution k runs from pulse k to pulse k + 1, its stamp. Kept: those that end in
        # block 0, and those that start at a pulse whose first sample is in block 2 or later.
        start_of = {pulse_ns[k + 1]: pulse_ns[k] for k in range(len(pulse_ns) - 1)}
        kept = [item for item in full if item[1] < _stamp_ns(BLOCK)
                or start_of[item[1]] > _stamp_ns(2 * BLOCK - 1)]
        assert resumed == kept and 2 <= len(kept) <= len(full) - 2
    # The tach is not affected.
    assert [msg.time_ref for msg, _ in _by_topic(built, TACH_TOPIC)] == [
        msg.time_ref for msg, _ in _by_topic(reference, TACH_TOPIC)]


def _angle_block(start: int, angles: list[float]) -> SimulationBlock:
    columns = np.zeros((len(angles), len(CHANNEL_NAMES)))
    columns[:, CHANNEL_INDEX["pinion_angle_rad"]] = angles
    return _synthetic_block(start, columns)


def test_a_wrap_exactly_at_a_block_boundary_gives_exactly_one_pulse():
    builder = _builder()
    step = 0.5
    first = [(1.0 + step * i) for i in range(10)]                 # ends at 5.5 rad
    assert _by_topic(builder.build(_angle_block(0, first)), TACH_TOPIC) == []
    second = [0.0, 0.5, 1.0]                                        # sample 10 is exactly at 0
    (msg, stamp), = _by_topic(builder.build(_angle_block(10, second)), TACH_TOPIC)
    assert (msg.time_ref.sec, msg.time_ref.nanosec) == divmod(_stamp_ns(10), 10**9)
    assert stamp == _stamp_ns(13)                                   # published with its block
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp, 10**9)
    assert (msg.source, msg.header.frame_id) == ("pinion", "gb7")
    assert _by_topic(builder.build(_angle_block(13, [1.5, 2.0])), TACH_TOPIC) == []


def test_pulse_instant_is_interpolated_between_the_samples_around_the_wrap():
    omega, phase = 2 * math.pi * 37.3, 0.3          # rad/s, rad at sample 0
    n = round(0.1 * RATE)                            # 0.1 s: 3.73 revolutions
    k = np.arange(n)
    angles = np.mod(phase + omega * k / RATE, 2 * math.pi)
    builder = _builder(start_ns=0)
    pulses = []
    for start in range(0, n, n // 4):
        pulses += [msg.time_ref for msg, _ in _by_topic(
            builder.build(_angle_block(start, angles[start:start + n // 4].tolist())), TACH_TOPIC)]
    expected_s = (2 * math.pi * np.arange(1, 4) - phase) / omega
    assert len(pulses) == 3                          # the run does not start at 0 here
    got_s = np.array([t.sec + t.nanosec * 1e-9 for t in pulses])
    np.testing.assert_allclose(got_s, expected_s, atol=2e-9)


def test_engine_run_gives_one_pulse_per_revolution_starting_at_zero(engine_blocks):
    builder = _builder(start_ns=0)
    pulses = [msg for block in engine_blocks for msg, _ in _by_topic(builder.build(block), TACH_TOPIC)]
    times_ns = np.array([p.time_ref.sec * 10**9 + p.time_ref.nanosec for p in pulses])
    assert times_ns[0] == 0
    np.testing.assert_allclose(np.diff(times_ns), 25_000_000, atol=2)   # 2400 rpm
    for pulse in pulses:                             # a pulse is published after it happened
        assert pulse.header.stamp.sec * 10**9 + pulse.header.stamp.nanosec > (
            pulse.time_ref.sec * 10**9 + pulse.time_ref.nanosec)


@pytest.mark.parametrize("frame_id", ["gearbox", "gb", "g", "gbx", "plant/gearbox_12", "", "Zahnrad-ü"])
def test_tach_serialization_equals_rclpys(frame_id):
    from sensor_msgs.msg import TimeReference

    for stamp_ns, instant_ns in ((1_700_000_000_123_456_789, 1_700_000_000_100_000_001), (7, 0)):
        data = TimeReferenceCdr(frame_id, "pinion").encode(stamp_ns, instant_ns)
        expected = TimeReference(source="pinion")
        expected.header.frame_id = frame_id
        expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        expected.time_ref.sec, expected.time_ref.nanosec = divmod(instant_ns, 10**9)
        assert deserialize_message(data, TimeReference) == expected
        assert data == rosbags_cdr(expected)


@pytest.mark.parametrize("frame_id", ["gearbox", "gb", "plant/gearbox_12", "", "Zahnrad-ü"])
def test_level_serialization_equals_rclpys(frame_id):
    stamps = [1_700_000_000_123_456_789, 7]
    values = np.array([[1.5, -2.0, 3e-9], [0.0, 1.0, float("inf")]])
    for data, stamp, row in zip(Vector3StampedCdr(frame_id).encode(stamps, values), stamps, values):
        expected = Vector3Stamped()
        expected.header.frame_id = frame_id
        expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(stamp, 10**9)
        expected.vector.x, expected.vector.y, expected.vector.z = row
        assert deserialize_message(data, Vector3Stamped) == expected
        assert data == rosbags_cdr(expected)             # same layout, padding zeroed


def test_blocks_must_be_contiguous_and_of_the_builders_rate(engine_blocks):
    builder = _builder()
    builder.build(engine_blocks[0])
    # A project error, so that every command line reports it in one line.
    with pytest.raises(BlockSequenceError, match=f"expected {BLOCK}") as error:
        builder.build(engine_blocks[2])
    assert isinstance(error.value, GearSimError)
    with pytest.raises(BlockSequenceError, match="sample rate"):
        builder.build(_synthetic_block(BLOCK, engine_blocks[1].columns, rate=10_000.0))


# --- offline recordings ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def recording(paper_pair, tmp_path_factory):
    """2.5 s of a run written by write_mcap, an identical engine's blocks and a builder for them,
    and the progress reported."""
    path = tmp_path_factory.mktemp("offline") / "run.mcap"
    fractions = []
    write_mcap(StreamingEngine(paper_pair, seed=5), round(2.5 * RATE), path, frame_id="gb3",
               namespace="/gearbox3", start_stamp_ns=START_NS, progress=fractions.append)
    twin = StreamingEngine(paper_pair, seed=5)
    builder = MessageBuilder.for_engine(twin, "gb3", START_NS)
    return path, [twin.advance(BLOCK) for _ in range(50)], builder, fractions


def test_offline_file_has_the_node_topics_types_and_qos(recording):
    path, _, _, fractions = recording
    with BagReader(path) as bag:
        topics = bag.topics
    assert {name: info.type_name for name, info in topics.items()} == {
        "/gearbox3/vibration/block": "sensor_msgs/msg/PointCloud2",
        "/gearbox3/vibration/sensors": "sensor_msgs/msg/PointCloud2",
        **{f"/gearbox3/{topic}": "geometry_msgs/msg/Vector3Stamped" for topic in LEVEL_TOPICS},
        "/gearbox3/tach": "sensor_msgs/msg/TimeReference",
        "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        "/gearbox3/sim/truth": "diagnostic_msgs/msg/DiagnosticArray"}
    counts = {name: info.message_count for name, info in topics.items()}
    assert counts["/gearbox3/vibration/block"] == counts["/gearbox3/vibration/sensors"] == 50
    assert counts["/gearbox3/dashboard/levels/mesh_deflection_m"] == 99     # 100 revolutions start
    assert counts["/gearbox3/tach"] == 100           # revolutions starting in [0, 2.5 s)
    assert counts["/diagnostics"] == 2               # at 1 s and 2 s
    assert counts["/gearbox3/sim/truth"] == 3        # the start, then at 1 s and 2 s
    block_qos, = qos_profiles_from_yaml(topics["/gearbox3/vibration/block"].offered_qos_profiles)
    assert (block_qos.reliability, block_qos.depth) == ("reliable", 20)
    assert fractions[-1] == 1.0 and len(fractions) == 50


def test_offline_messages_are_logged_at_their_stamps_and_equal_the_builders(recording):
    path, twin_blocks, builder, _ = recording
    expected: dict[str, list] = {}
    for block in twin_blocks:
        for topic, data, stamp in builder.build(block):
            decoded = deserialize_message(data, _TYPES[topic])
            expected.setdefault(f"/gearbox3/{topic}", []).append((decoded, stamp))
    with BagReader(path) as bag:
        recorded: dict[str, list] = {}
        for record in bag.messages():
            recorded.setdefault(record.topic, []).append(record)
    for topic, messages in expected.items():
        assert [r.log_time_ns for r in recorded[topic]] == [stamp for _, stamp in messages], topic
        if topic.endswith(BLOCK_TOPIC):
            for r, (msg, _) in zip(recorded[topic], messages):
                np.testing.assert_array_equal(msg_to_block(r.message).samples, msg_to_block(msg).samples)
        else:
            assert [r.message for r in recorded[topic]] == [msg for msg, _ in messages], topic


def test_offline_diagnostics_carry_the_operating_point(recording):
    path, _, _, _ = recording
    with BagReader(path) as bag:
        statuses = [(r.log_time_ns, r.message.status[0]) for r in bag.messages([DIAGNOSTICS_TOPIC])]
    assert [t for t, _ in statuses] == [START_NS + 10**9, START_NS + 2 * 10**9]
    _, status = statuses[1]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == DiagnosticStatus.OK and status.hardware_id == "gb3"
    assert values["samples_published"] == str(round(2 * RATE)) and values["speed_rpm"] == "2400"
    assert values["crack_depth_mm"] == "0" and values["cracked_tooth"] == "-1"
    assert "lag_s" not in values                    # a live-only figure


def test_offline_file_is_readable_by_rosbags(recording):
    path, twin_blocks, _, _ = recording
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic == "/gearbox3/vibration/block"]
        _, _, raw = next(reader.messages(connections=connections))
        msg = reader.deserialize(raw, connections[0].msgtype)
    np.testing.assert_array_equal(msg_to_block(msg).samples, twin_blocks[0].columns)


def test_writer_refuses_an_existing_file_unless_told(paper_pair, tmp_path):
    path = tmp_path / "run.mcap"
    engine = StreamingEngine(paper_pair, seed=1)
    write_mcap(engine, 100, path)
    with pytest.raises(BagExistsError):
        write_mcap(engine, 100, path)
    write_mcap(engine, 100, path, overwrite=True, block_samples=30)
    with BagReader(path) as bag:
        blocks = [msg_to_block(r.message) for r in bag.messages(["/vibration/block"])]
    # The refused call did not advance the engine: the new file holds samples 100..199.
    assert [b.n_samples for b in blocks] == [30, 30, 30, 10]
    assert blocks[0].column("sample_index")[0] == 100


def test_run_writer_writes_block_by_block(paper_pair, tmp_path):
    engine = StreamingEngine(paper_pair, seed=2)
    with McapRunWriter(tmp_path / "run.mcap", engine, frame_id="gb") as writer:
        for _ in range(3):
            writer.write_block(engine.advance(2000))
    with BagReader(tmp_path / "run.mcap") as bag:
        assert bag.topics["/dashboard/levels/pinion_y_acc_m_s2"].message_count == 9   # 6000 samples: 9.4 rev
        assert bag.topics["/vibration/block"].message_count == 3
