"""MCAP recordings: rosbag2 layout, independent readers, overwrite, splits, truncation, SIGKILL."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import PointCloud2

from gear_vibration_sim.bag.errors import (
    BagExistsError,
    BagFormatError,
    BagNotFoundError,
    BagProfileError,
    BagSchemaError,
    BagTruncatedError,
    BagWriteError,
    MessageTypeError,
)
from gear_vibration_sim.bag.qos import POLICY_NAMES, OfferedQos, qos_profiles_from_yaml, qos_profiles_to_yaml
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.bag.schema import ros2msg_schema
from gear_vibration_sim.bag.writer import BagWriter
from gear_vibration_sim.errors import GearSimError, ParameterError
from gear_vibration_sim.messages.block_msg import block_to_msg, msg_to_block
from gear_vibration_sim.nodes.qos import rclpy_profile
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES

SAMPLES = "/gear/samples"
DIAGNOSTICS = "/diagnostics"
ACCEL = "/gear/accel"
T0 = 1_700_000_000_000_000_000
MESSAGES_PER_TOPIC = 12


def _block(i: int) -> PointCloud2:
    table = np.random.default_rng(i).standard_normal((40, len(CHANNEL_NAMES)))
    return block_to_msg(table, T0 + i * 2_000_000, "gearbox")


def _diagnostics(i: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.frame_id = i, "gearbox"
    msg.status = [DiagnosticStatus(level=DiagnosticStatus.WARN, name="gear_sim: mesh",
                                   message=f"crack {i}", hardware_id="gearbox",
                                   values=[KeyValue(key="crack_depth_m", value=f"{i * 1e-4}")])]
    return msg


def _accel(i: int) -> AccelStamped:
    msg = AccelStamped()
    msg.header.frame_id = "pinion"
    msg.accel.linear.x, msg.accel.linear.y, msg.accel.angular.z = 0.5 * i, -1.0 * i, 2.0 ** -i
    return msg


def _expected() -> list[tuple[str, object, int]]:
    """(topic, message, log time) in log-time order; each log time is unique."""
    items = []
    for i in range(MESSAGES_PER_TOPIC):
        base = T0 + i * 10_000_000
        items += [(SAMPLES, _block(i), base), (DIAGNOSTICS, _diagnostics(i), base + 1),
                  (ACCEL, _accel(i), base + 2)]
    return items


def _write(path: Path, items, **options) -> BagWriter:
    with BagWriter(path, **options) as bag:
        bag.add_topic(SAMPLES, "sensor_msgs/msg/PointCloud2", qos_profile_sensor_data)
        bag.add_topic(DIAGNOSTICS, DiagnosticArray)
        bag.add_topic(ACCEL, "geometry_msgs/msg/AccelStamped")
        for topic, msg, log_time in items:
            bag.write(topic, msg, log_time, publish_time_ns=log_time - 5)
    return bag


@pytest.fixture(scope="module")
def items():
    return _expected()


@pytest.fixture(scope="module")
def recording(tmp_path_factory, items) -> Path:
    path = tmp_path_factory.mktemp("bag") / "run.mcap"
    _write(path, items, chunk_size=8 * 1024)
    return path


def _values(topic: str, msg) -> tuple:
    """The decoded values that matter, read the same way from rclpy, rosbags and mcap_ros2."""
    if topic == SAMPLES:
        block = msg_to_block(msg)
        return block.channel_names, block.samples.tobytes(), block.stamp_ns, block.frame_id
    if topic == DIAGNOSTICS:
        status = msg.status[0]
        level = status.level if isinstance(status.level, int) else ord(status.level)
        return (msg.header.stamp.sec, level, status.name, status.message, status.hardware_id,
                [(kv.key, kv.value) for kv in status.values])
    return (msg.header.frame_id, msg.accel.linear.x, msg.accel.linear.y, msg.accel.angular.z)


def _expected_values(items) -> list[tuple]:
    return [(topic, log_time, _values(topic, msg)) for topic, msg, log_time in items]


# --- independent readers ------------------------------------------------------------------------

def test_own_reader_returns_every_message_in_log_time_order(recording, items):
    with BagReader(recording) as bag:
        read = list(bag)
        assert bag.damaged_at is None
        topics = {name: (info.type_name, info.message_count) for name, info in bag.topics.items()}
        assert topics == {
            SAMPLES: ("sensor_msgs/msg/PointCloud2", MESSAGES_PER_TOPIC),
            DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", MESSAGES_PER_TOPIC),
            ACCEL: ("geometry_msgs/msg/AccelStamped", MESSAGES_PER_TOPIC)}
        assert bag.duration_ns == items[-1][2] - items[0][2]
        [sensor_qos] = qos_profiles_from_yaml(bag.topics[SAMPLES].offered_qos_profiles)
        assert (sensor_qos.reliability, sensor_qos.depth) == ("best_effort", 5)
        assert bag.topics[ACCEL].type_hash.startswith("RIHS01_")
        only_accel = [m.log_time_ns for m in bag.messages([ACCEL])]
    assert [(m.topic, m.log_time_ns, _values(m.topic, m.message)) for m in read] == \
        _expected_values(items)
    assert all(m.publish_time_ns == m.log_time_ns - 5 for m in read)
    assert only_accel == [t for topic, _, t in items if topic == ACCEL]


def test_rosbags_reads_the_recording(recording, items):
    with AnyReader([recording]) as bag:
        types = {c.topic: c.msgtype for c in bag.connections}
        read = [(c.topic, t, _values(c.topic, bag.deserialize(raw, c.msgtype)))
                for c, t, raw in bag.messages()]
        hashes_match = {c.topic: bag.typestore.hash_rihs01(c.msgtype) for c in bag.connections}
        qos = {c.topic: c.ext.offered_qos_profiles[0].depth for c in bag.connections}
    assert types[SAMPLES] == "sensor_msgs/msg/PointCloud2"
    assert read == _expected_values(items)
    # rosbags rebuilds each type from our schema text: its RIHS01 must equal the installed one.
    with BagReader(recording) as own:
        assert hashes_match == {name: info.type_hash for name, info in own.topics.items()}
    assert qos == {SAMPLES: 5, DIAGNOSTICS: 10, ACCEL: 10}


def test_mcap_ros2_decoder_reads_the_recording(recording, items):
    with open(recording, "rb") as file:
        reader = make_reader(file, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        schemas = {s.name: s.encoding for s in reader.get_summary().schemas.values()}
        read = [(channel.topic, message.log_time, _values(channel.topic, decoded))
                for _, channel, message, decoded in reader.iter_decoded_messages()]
    assert schemas == {"sensor_msgs/msg/PointCloud2": "ros2msg",
                       "diagnostic_msgs/msg/DiagnosticArray": "ros2msg",
                       "geometry_msgs/msg/AccelStamped": "ros2msg"}
    assert read == _expected_values(items)


def test_schema_text_is_laid_out_as_rosbag2_does():
    share = Path(sys.prefix) / "share"
    text = ros2msg_schema("geometry_msgs/msg/AccelStamped")
    sections = text.split("\n" + "=" * 80 + "\n")
    assert sections[0] == (share / "geometry_msgs/msg/AccelStamped.msg").read_text()
    # Depth first, dependencies sorted, each spelled as its field declares it.
    assert [s.split("\n", 1)[0] for s in sections[1:]] == [
        "MSG: geometry_msgs/Accel", "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header",
        "MSG: builtin_interfaces/Time"]
    assert sections[2].split("\n", 1)[1] == (share / "geometry_msgs/msg/Vector3.msg").read_text()


def test_raw_messages_copy_into_an_equal_recording(recording, tmp_path, items):
    copy = tmp_path / "copy.mcap"
    with BagReader(recording) as source, BagWriter(copy) as target:
        for name, info in source.topics.items():
            qos = qos_profiles_from_yaml(info.offered_qos_profiles)
            target.add_topic(name, info.type_name, qos)
        for message in source.messages(deserialize=False):
            assert isinstance(message.message, bytes)
            target.write(message.topic, message.message, message.log_time_ns)
    with BagReader(copy) as bag:
        assert [(m.topic, m.log_time_ns, _values(m.topic, m.message)) for m in bag] == \
            _expected_values(items)


# --- writing rules ------------------------------------------------------------------------------

def test_an_existing_file_is_not_overwritten_without_the_flag(recording, tmp_path, items):
    path = tmp_path / "keep.mcap"
    path.write_bytes(recording.read_bytes())
    with pytest.raises(BagExistsError, match="--overwrite replaces"):
        BagWriter(path)
    assert path.read_bytes() == recording.read_bytes()

    _write(path, items[:3], overwrite=True)
    with BagReader(path) as bag:
        assert bag.message_count == 3


def test_split_by_size_names_parts_and_loses_nothing(tmp_path, items):
    bag = _write(tmp_path / "run.mcap", items, max_bytes=25_000, chunk_size=8 * 1024)
    assert [p.name for p in bag.paths] == [f"run_{i}.mcap" for i in range(len(bag.paths))]
    assert len(bag.paths) >= 3
    read = []
    for path in bag.paths:
        with BagReader(path) as part:
            assert set(part.topics) == {SAMPLES, DIAGNOSTICS, ACCEL}  # every part is complete
            read += [(m.topic, m.log_time_ns, _values(m.topic, m.message)) for m in part]
        # The data section keeps to the limit; the summary (schemas again, indexes) comes on top.
        summary_start = struct.unpack_from("<Q", path.read_bytes(), path.stat().st_size - 28)[0]
        assert summary_start <= 25_000
    assert read == _expected_values(items)
    with pytest.raises(BagExistsError, match="run_0.mcap"):
        BagWriter(tmp_path / "run.mcap", max_bytes=25_000)


def test_overwriting_a_split_recording_removes_its_parts_and_nothing_else(tmp_path, items):
    earlier = _write(tmp_path / "run.mcap", items, max_bytes=25_000, chunk_size=8 * 1024)
    unrelated = {name: tmp_path / name for name in ("run_2024.mcap", "run_x.mcap", "run.mcap",
                                                    "other_0.mcap")}
    for path in unrelated.values():
        path.write_bytes(b"someone else's file")
    beyond = tmp_path / f"run_{len(earlier.paths) + 1}.mcap"   # not consecutive: not ours
    beyond.write_bytes(b"kept")
    with BagWriter(tmp_path / "run.mcap", overwrite=True, max_bytes=10**9) as bag:
        bag.add_topic(SAMPLES, "sensor_msgs/msg/PointCloud2", qos_profile_sensor_data)
    assert [p.name for p in bag.paths] == ["run_0.mcap"]
    for index in range(1, len(earlier.paths)):
        assert not (tmp_path / f"run_{index}.mcap").exists()
    assert all(path.read_bytes() == b"someone else's file" for path in unrelated.values())
    assert beyond.read_bytes() == b"kept"


def test_split_by_duration(tmp_path, items):
    bag = _write(tmp_path / "run.mcap", items, max_duration_s=0.035)
    durations = []
    for path in bag.paths:
        with BagReader(path) as part:
            durations.append(part.duration_ns)
    assert len(bag.paths) == 3  # 12 rounds 10 ms apart, a new file every 4 rounds
    assert max(durations) < 35_000_000


def test_writer_misuse_raises_typed_errors(tmp_path):
    bag = BagWriter(tmp_path / "w.mcap")
    bag.add_topic(ACCEL, AccelStamped)
    with pytest.raises(BagWriteError, match="was not added"):
        bag.write("/unknown", _accel(0), T0)
    with pytest.raises(BagWriteError, match="has type geometry_msgs/msg/AccelStamped"):
        bag.write(ACCEL, _diagnostics(0), T0)
    with pytest.raises(BagWriteError, match="was added with type"):
        bag.add_topic(ACCEL, DiagnosticArray)
    with pytest.raises(BagWriteError, match="absolute"):
        bag.add_topic("relative", AccelStamped)
    with pytest.raises(MessageTypeError, match="pkg/msg/Type"):
        bag.add_topic("/x", "sensor_msgs/PointCloud2")
    with pytest.raises(MessageTypeError, match="not installed"):
        bag.add_topic("/x", "no_such_msgs/msg/Thing")
    with pytest.raises(BagWriteError, match="qos 10 of topic /y: not an OfferedQos"):
        bag.add_topic("/y", AccelStamped, 10)
    with pytest.raises(BagWriteError, match="was not added"):     # nothing kept of it
        bag.write("/y", _accel(0), T0)
    with pytest.raises(BagWriteError, match="log_time_ns"):
        bag.write(ACCEL, _accel(0), -1)
    bag.close()
    with pytest.raises(BagWriteError, match="closed"):
        bag.write(ACCEL, _accel(0), T0)


# --- damaged and foreign files -----------------------------------------------------------------

def _messages_in_chunks_before(path: Path, cut: int) -> int:
    """Messages in the chunks of an intact file that end at or before byte ``cut``."""
    with open(path, "rb") as file:
        reader = make_reader(file)
        ranges = [(c.message_start_time, c.message_end_time)
                  for c in reader.get_summary().chunk_indexes
                  if c.chunk_start_offset + c.chunk_length <= cut]
        return sum(1 for _, _, m in reader.iter_messages()
                   if any(lo <= m.log_time <= hi for lo, hi in ranges))


def test_truncated_files_yield_the_messages_of_their_complete_chunks(recording, tmp_path, items):
    data = recording.read_bytes()
    expected = _expected_values(items)
    rng = np.random.default_rng(2024)
    cuts = sorted(int(c) for c in rng.integers(200, len(data) - 1, size=8)) + [len(data) - 1]
    recovered_counts = set()
    for cut in cuts:
        path = tmp_path / f"cut_{cut}.mcap"
        path.write_bytes(data[:cut])
        with pytest.raises(BagTruncatedError, match="recover=True"):
            BagReader(path)
        with BagReader(path, recover=True) as bag:
            read = [(m.topic, m.log_time_ns, _values(m.topic, m.message)) for m in bag]
            assert bag.damaged_at is not None and bag.damaged_at <= cut
            assert bag.message_count == len(read)
        assert read == expected[:len(read)]
        assert len(read) == _messages_in_chunks_before(recording, cut)
        recovered_counts.add(len(read))
    assert len(recovered_counts) >= 4  # the cuts fall in different chunks
    assert len(read) == len(expected)  # the last cut only loses the footer


def test_a_damaged_chunk_in_an_indexed_file_raises(recording, tmp_path):
    data = bytearray(recording.read_bytes())
    with open(recording, "rb") as file:
        first_chunk = make_reader(file).get_summary().chunk_indexes[0]
    data[first_chunk.chunk_start_offset + first_chunk.chunk_length // 2] ^= 0xFF
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(data))
    with BagReader(path) as bag, pytest.raises(BagTruncatedError, match="damaged chunk"):
        list(bag)


def test_recovery_keeps_log_time_order_across_overlapping_chunks(tmp_path):
    # Log times go back and forth, so chunk time ranges overlap and must be merged.
    log_times = [T0 + (i % 7) * 1_000 + i for i in range(60)]
    path = tmp_path / "jumbled.mcap"
    _write(path, [(ACCEL, _accel(i), t) for i, t in enumerate(log_times)], chunk_size=512)
    path.write_bytes(path.read_bytes()[:-8])  # lose the closing magic: the index is not trusted
    with BagReader(path, recover=True) as bag:
        read = [(m.log_time_ns, m.message.accel.linear.x) for m in bag]
    assert read == sorted((t, 0.5 * i) for i, t in enumerate(log_times))


WRITER_SCRIPT = """
import sys, time
import numpy as np
from gear_vibration_sim.messages.block_msg import block_to_msg
from gear_vibration_sim.bag.writer import BagWriter
bag = BagWriter(sys.argv[1], chunk_size=8 * 1024)
bag.add_topic("/gear/samples", "sensor_msgs/msg/PointCloud2")
for i in range(60):
    bag.write("/gear/samples", block_to_msg(np.full((10, 18), float(i)), i, "g"), 1000 + i)
print(bag.messages_on_disk, 60, flush=True)
time.sleep(60)
"""


def test_a_recorder_killed_with_sigkill_leaves_its_complete_chunks(tmp_path):
    path = tmp_path / "killed.mcap"
    source_root = str(Path(__file__).resolve().parents[1])
    python_path = os.pathsep.join(filter(None, [source_root, os.environ.get("PYTHONPATH")]))
    env = dict(os.environ, ROS_DOMAIN_ID="41", PYTHONPATH=python_path)
    child = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(path)],
                             stdout=subprocess.PIPE, text=True, env=env)
    try:
        on_disk, written = map(int, child.stdout.readline().split())
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    assert 20 <= on_disk < written  # several 8 KiB chunks made it; the open one did not

    with BagReader(path, recover=True) as bag:
        values = [msg_to_block(m.message).samples[0, 0] for m in bag]
        assert bag.damaged_at == path.stat().st_size  # killed between records, not inside one
    assert values == [float(i) for i in range(on_disk)]


def test_missing_file(tmp_path):
    with pytest.raises(BagNotFoundError, match="does not exist") as raised:
        BagReader(tmp_path / "nothing.mcap")
    assert isinstance(raised.value, FileNotFoundError)


def test_empty_file(tmp_path):
    (tmp_path / "empty.mcap").touch()
    with pytest.raises(BagFormatError, match="is empty"):
        BagReader(tmp_path / "empty.mcap")


def test_random_bytes(tmp_path):
    path = tmp_path / "noise.mcap"
    path.write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(BagFormatError, match="not an MCAP file") as raised:
        BagReader(path)
    assert isinstance(raised.value, GearSimError)


def _plain_mcap(path: Path, profile: str, schema_encoding: str) -> None:
    with open(path, "wb") as file:
        writer = Writer(file)
        writer.start(profile=profile, library="test")
        schema = writer.register_schema("geometry_msgs/msg/AccelStamped", schema_encoding, b"{}")
        channel = writer.register_channel(ACCEL, "cdr" if profile == "ros2" else "json", schema)
        writer.add_message(channel, log_time=1, data=b"{}", publish_time=1)
        writer.finish()


def test_mcap_whose_profile_is_not_ros2(tmp_path):
    path = tmp_path / "json.mcap"
    _plain_mcap(path, profile="", schema_encoding="jsonschema")
    with pytest.raises(BagProfileError, match="profile '', not 'ros2'"):
        BagReader(path)


def test_ros2_mcap_whose_schema_is_not_ros2msg(tmp_path):
    path = tmp_path / "jsonschema.mcap"
    _plain_mcap(path, profile="ros2", schema_encoding="jsonschema")
    with pytest.raises(BagSchemaError, match="schema encoding 'jsonschema'"):
        BagReader(path)


@pytest.mark.parametrize("profile", [QoSProfile(depth=10), qos_profile_sensor_data, QoSProfile(
    depth=3, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL,
    deadline=Duration(seconds=2, nanoseconds=5), lifespan=Duration(nanoseconds=7),
    liveliness=LivelinessPolicy.MANUAL_BY_TOPIC, liveliness_lease_duration=Duration(seconds=1),
    avoid_ros_namespace_conventions=True)])
def test_a_qos_record_is_the_rclpy_profile_it_was_made_of(profile):
    """The plain record writes rclpy's profile's YAML, reads back as itself, and offers that
    profile again (``nodes.qos.rclpy_profile``)."""
    record = OfferedQos.of(profile)
    assert qos_profiles_to_yaml([record]) == qos_profiles_to_yaml([profile])
    assert qos_profiles_from_yaml(qos_profiles_to_yaml([profile])) == [record]
    assert rclpy_profile(record) == profile


def test_the_default_qos_record_is_rclpys_default_publisher_profile():
    assert OfferedQos() == OfferedQos.of(QoSProfile(depth=10))


def test_a_pre_iron_recordings_integer_policies_are_read_by_name():
    text = ("- history: 1\n  depth: 5\n  reliability: 2\n  durability: 2\n"
            "  deadline: {sec: 0, nsec: 0}\n  lifespan: {sec: 0, nsec: 0}\n  liveliness: 1\n"
            "  liveliness_lease_duration: {sec: 0, nsec: 0}\n  avoid_ros_namespace_conventions: false\n")
    assert qos_profiles_from_yaml(text) == [OfferedQos(depth=5, reliability="best_effort",
                                                       liveliness="automatic")]


def test_the_recorded_policy_names_are_rclpys():
    """The bag's vocabulary (plain data, no rclpy) is the client library's, policy by policy."""
    enums = {"history": HistoryPolicy, "reliability": ReliabilityPolicy,
             "durability": DurabilityPolicy, "liveliness": LivelinessPolicy}
    assert {policy: tuple(m.name.lower() for m in enum) for policy, enum in enums.items()} == POLICY_NAMES


@pytest.mark.parametrize("fields, parameter", [({"reliability": "reliabel"}, "reliability"),
                                               ({"depth": -1}, "depth"),
                                               ({"deadline_ns": 0.5}, "deadline_ns")])
def test_a_qos_record_refuses_what_no_middleware_offers(fields, parameter):
    with pytest.raises(ParameterError, match=parameter):
        OfferedQos(**fields)


@pytest.mark.parametrize("text", ["- depth: 5\n", "[1, 2]", "- {history: 9, depth: 1}\n", ": :",
                                  "- {history: keep_lots, depth: 5, reliability: reliable, "
                                  "durability: volatile, deadline: {sec: 0, nsec: 0}, lifespan: "
                                  "{sec: 0, nsec: 0}, liveliness: automatic, "
                                  "liveliness_lease_duration: {sec: 0, nsec: 0}, "
                                  "avoid_ros_namespace_conventions: false}\n"])
def test_a_qos_list_that_is_not_one_is_refused(text):
    with pytest.raises(BagFormatError, match="offered_qos_profiles"):
        qos_profiles_from_yaml(text)
