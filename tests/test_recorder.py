"""The MCAP recorder against live publishers in other processes, over real DDS.

A publisher process (this file run as a script) sends a PointCloud2 sample block, an AccelStamped
(best effort), a DiagnosticArray and a latched (transient local) String with contents known from
their index; the recorder (``python -m gear_monitor.cli.main record``) records them; the files are
read back with rosbags and with mcap_ros2, independently of our own reader.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from ros_harness import RosProcess

from gear_monitor.nodes.recorder import default_output_name, subscription_qos
from gear_vibration_sim.bag.errors import BagTruncatedError
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES

pytestmark = pytest.mark.ros

BLOCK_SAMPLES = 100
RATES_HZ = {"block": 20.0, "accel": 200.0, "diag": 5.0}
RELATIVE_TOPICS = {"block": "vibration/block", "accel": "sensor/accel",
                   "diag": "/diagnostics", "config": "config"}
CONFIG_TEXT = "gear config v1"
_SENT_PREFIX = "SENT "
_PUBLISHING_LINE = "PUBLISHING"


def block_table(k: int) -> np.ndarray:
    """Samples of block ``k``: column 0 is the sample index, the others depend on it and on the
    channel."""
    index = np.arange(k * BLOCK_SAMPLES, (k + 1) * BLOCK_SAMPLES, dtype=np.float64)
    table = np.sin(0.01 * index)[:, None] + np.arange(len(CHANNEL_NAMES))[None, :]
    table[:, 0] = index
    return table


def topic(namespace: str, kind: str) -> str:
    name = RELATIVE_TOPICS[kind]
    return name if name.startswith("/") else f"{namespace}/{name}"


# --- the publisher process -----------------------------------------------------------------------

def _publish(namespace: str, kinds: list[str], duration_s: float) -> int:
    """Latch the config, wait until every stream has a subscriber, publish, print the counts."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import AccelStamped
    from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from gear_vibration_sim.messages.block_msg import block_to_msg

    rclpy.init()
    node = rclpy.create_node("test_publisher", namespace=namespace)
    latched = node.create_publisher(String, RELATIVE_TOPICS["config"],
                                    QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    latched.publish(String(data=CONFIG_TEXT))
    types = {"block": PointCloud2, "accel": AccelStamped, "diag": DiagnosticArray}
    qos = {"block": QoSProfile(depth=10), "accel": qos_profile_sensor_data,
           "diag": QoSProfile(depth=10)}
    publishers = {kind: node.create_publisher(types[kind], RELATIVE_TOPICS[kind], qos[kind])
                  for kind in kinds}
    deadline = time.monotonic() + 20.0
    while not all(p.get_subscription_count() for p in publishers.values()):
        if time.monotonic() > deadline:
            print("no subscriber", file=sys.stderr)
            return 3
        time.sleep(0.02)
    time.sleep(0.2)  # the recorder's other subscriptions may still be matching

    def message(kind: str, k: int):
        if kind == "block":
            return block_to_msg(block_table(k), 1_000_000_000 + k, "test_gearbox")
        stamp = time.time_ns()
        if kind == "accel":
            msg = AccelStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.header.frame_id = "pinion"
            msg.accel.linear.x, msg.accel.linear.y, msg.accel.angular.z = float(k), 0.5 * k, -float(k)
            return msg
        status = DiagnosticStatus(level=DiagnosticStatus.WARN, name="recorder test",
                                  message=f"status {k}", values=[KeyValue(key="k", value=str(k))])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        return msg

    sent = {kind: 0 for kind in kinds}
    print(_PUBLISHING_LINE, flush=True)
    start = time.monotonic()
    try:
        while True:
            kind = min(kinds, key=lambda kind: sent[kind] / RATES_HZ[kind])
            due = start + sent[kind] / RATES_HZ[kind]
            if due - start >= duration_s:
                break
            time.sleep(max(0.0, due - time.monotonic()))
            publishers[kind].publish(message(kind, sent[kind]))
            sent[kind] += 1
        time.sleep(0.5)  # let reliable deliveries finish before the process goes
    except KeyboardInterrupt:
        pass
    print(_SENT_PREFIX + json.dumps({topic(node.get_namespace(), k): n for k, n in sent.items()}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def start_publisher(namespace: str, kinds: list[str], duration_s: float) -> RosProcess:
    return RosProcess([sys.executable, str(Path(__file__).resolve()), namespace,
                       ",".join(kinds), str(duration_s)])


def sent_counts(publisher: RosProcess, timeout_s: float = 30.0) -> dict[str, int]:
    publisher.process.wait(timeout_s)
    assert publisher.process.returncode == 0, publisher.stderr
    line = next(l for l in publisher.stdout.splitlines() if l.startswith(_SENT_PREFIX))
    return json.loads(line[len(_SENT_PREFIX):])


def start_recorder(*args: str) -> RosProcess:
    return RosProcess.python_module("gear_monitor.cli.main", ["record", *args])


def assert_clean(process: RosProcess) -> None:
    assert "Traceback" not in process.stderr, process.stderr


# --- a live run recorded in the namespace mode ---------------------------------------------------

LIVE_NS = "/rec_live"


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    """3 s of every stream, recorded with the defaults in the publisher's namespace; SIGINT."""
    path = tmp_path_factory.mktemp("live") / "live.mcap"
    with start_publisher(LIVE_NS, ["block", "accel", "diag"], 3.0) as publisher, \
            start_recorder("-o", str(path), "--ros-args", "-r", f"__ns:={LIVE_NS}") as recorder:
        sent = sent_counts(publisher)
        time.sleep(0.3)
        status = recorder.stop(signal.SIGINT)
        yield {"path": path, "sent": sent, "status": status, "recorder": recorder}


def test_sigint_closes_the_file_cleanly(live_run):
    assert live_run["status"] == 0, live_run["recorder"].stderr
    assert_clean(live_run["recorder"])
    with BagReader(live_run["path"]) as reader:  # no recover: summary and footer are there
        assert reader.damaged_at is None


def test_every_published_message_is_recorded(live_run):
    with BagReader(live_run["path"]) as reader:
        counts = {name: info.message_count for name, info in reader.topics.items()}
    for name, n in live_run["sent"].items():
        assert counts.get(name) == n, (name, counts)
    assert live_run["sent"][topic(LIVE_NS, "block")] == 60
    # The latched config was published before the recorder existed: transient local matched it.
    assert counts[topic(LIVE_NS, "config")] == 1


def _check_accel(messages):
    assert [m.accel.linear.x for m in messages] == [float(k) for k in range(len(messages))]
    assert all(m.accel.linear.y == 0.5 * k and m.accel.angular.z == -k and
               m.header.frame_id == "pinion" for k, m in enumerate(messages))


def _check_diagnostics(messages):
    for k, m in enumerate(messages):
        status = m.status[0]
        assert (status.name, status.message, status.values[0].key, status.values[0].value) == (
            "recorder test", f"status {k}", "k", str(k))
        assert status.level in (1, b"\x01")


def test_rosbags_decodes_every_message_to_the_published_values(live_run):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    by_topic: dict[str, list] = {}
    with AnyReader([live_run["path"]], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages():
            by_topic.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    blocks = by_topic[topic(LIVE_NS, "block")]
    for k, block in enumerate(blocks):
        assert [f.name for f in block.fields] == list(CHANNEL_NAMES)
        samples = np.frombuffer(block.data.tobytes(), "<f8").reshape(block.width, -1)
        np.testing.assert_array_equal(samples, block_table(k))
        assert (block.header.stamp.sec, block.header.stamp.nanosec) == (1, k)
    _check_accel(by_topic[topic(LIVE_NS, "accel")])
    _check_diagnostics(by_topic["/diagnostics"])
    assert by_topic[topic(LIVE_NS, "config")][0].data == CONFIG_TEXT


def test_mcap_ros2_decodes_every_message_and_sees_rosbag2_times(live_run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    by_topic: dict[str, list] = {}
    with open(live_run["path"], "rb") as f:
        for _, channel, record, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((record, decoded))
    for k, (_, block) in enumerate(by_topic[topic(LIVE_NS, "block")]):
        samples = np.frombuffer(bytes(block.data), "<f8").reshape(BLOCK_SAMPLES, -1)
        np.testing.assert_array_equal(samples, block_table(k))
    accel = by_topic[topic(LIVE_NS, "accel")]
    _check_accel([msg for _, msg in accel])
    _check_diagnostics([msg for _, msg in by_topic["/diagnostics"]])
    # publish_time is the sender's source timestamp: a hair after the stamp the sender wrote just
    # before publishing, and before the receive time (log_time); not a copy of log_time.
    send_delay = [record.publish_time - (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
                  for record, msg in accel]
    transit = [record.log_time - record.publish_time for record, _ in accel]
    # The median: a busy machine may preempt the sender between stamping and publishing.
    assert 0 <= min(send_delay) and np.median(send_delay) < 5e6
    assert -1e6 < min(transit) and max(transit) < 1e9
    assert sum(t != 0 for t in transit) > 0.9 * len(transit)


def test_log_times_never_decrease_in_file_order_and_follow_the_sending(live_run):
    """The recorder takes its messages in batches, topic by topic: it writes them in the order
    they were received, so the log times read in file order (the mcap package's reader, not in
    log-time order) never decrease, and no message is logged before it was sent."""
    from mcap.reader import make_reader

    with open(live_run["path"], "rb") as f:
        records = [(message.log_time, message.publish_time, channel.topic) for _, channel, message
                   in make_reader(f).iter_messages(log_time_order=False)]
    log_times = [log_time for log_time, _, _ in records]
    assert log_times == sorted(log_times)
    assert len({topic for _, _, topic in records}) >= 4      # interleaved topics, not one
    assert all(log_time >= publish_time - 1_000_000 for log_time, publish_time, _ in records)


def test_file_is_what_rosbag2_writes(live_run):
    from mcap.reader import make_reader

    with open(live_run["path"], "rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    schemas = {s.id: s for s in summary.schemas.values()}
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == set(live_run["sent"]) | {topic(LIVE_NS, "config")}
    expected_types = {topic(LIVE_NS, "block"): "sensor_msgs/msg/PointCloud2",
                      topic(LIVE_NS, "accel"): "geometry_msgs/msg/AccelStamped",
                      "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
                      topic(LIVE_NS, "config"): "std_msgs/msg/String"}
    offered = {}
    for name, channel in channels.items():
        schema = schemas[channel.schema_id]
        assert (schema.name, schema.encoding, channel.message_encoding) == (
            expected_types[name], "ros2msg", "cdr")
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
        (offered[name],) = yaml.safe_load(channel.metadata["offered_qos_profiles"])
    assert offered[topic(LIVE_NS, "accel")]["reliability"] == "best_effort"
    assert offered[topic(LIVE_NS, "block")]["reliability"] == "reliable"
    assert offered[topic(LIVE_NS, "config")]["durability"] == "transient_local"
    assert offered[topic(LIVE_NS, "block")]["durability"] == "volatile"


# --- SIGTERM, an explicit topic list and splitting -----------------------------------------------

def test_sigterm_topic_list_and_split_by_duration(tmp_path):
    namespace = "/rec_split"
    path = tmp_path / "split.mcap"
    with start_publisher(namespace, ["block", "accel"], 2.5) as publisher, \
            start_recorder("-o", str(path), "--topics", "vibration/block", "sensor/accel",
                           "--max-duration", "1", "--compression", "zstd",
                           "--ros-args", "-r", f"__ns:={namespace}") as recorder:
        sent = sent_counts(publisher)
        time.sleep(0.3)
        assert recorder.stop(signal.SIGTERM) == 0, recorder.stderr
        assert_clean(recorder)
    parts = sorted(tmp_path.glob("split_*.mcap"))
    assert len(parts) >= 3 and not path.exists()
    recorded: dict[str, int] = {}
    for part in parts:
        with BagReader(part) as reader:  # every part complete, SIGTERM's included
            assert reader.duration_ns < 1e9
            for name, info in reader.topics.items():
                recorded[name] = recorded.get(name, 0) + info.message_count
    # Only the listed topics, though /rec_split/config exists and is latched.
    assert recorded == sent
    for part in parts:              # --compression, read with the mcap package's own reader
        with open(part, "rb") as stream:
            summary = make_reader(stream).get_summary()
        assert {index.compression for index in summary.chunk_indexes} == {"zstd"}


# --- SIGKILL -------------------------------------------------------------------------------------

def test_killed_recorder_leaves_readable_complete_chunks(tmp_path):
    namespace = "/rec_kill"
    path = tmp_path / "killed.mcap"
    with start_publisher(namespace, ["block", "accel"], 4.0) as publisher, \
            start_recorder("-o", str(path), "--chunk-size", "32768",
                           "--ros-args", "-r", f"__ns:={namespace}") as recorder:
        publisher.wait_for_output(_PUBLISHING_LINE, 30.0, stream="stdout")
        time.sleep(1.5)
        recorder.process.kill()
        recorder.process.wait()
    with pytest.raises(BagTruncatedError):
        BagReader(path)
    with BagReader(path, recover=True) as reader:
        assert reader.damaged_at is not None
        messages = list(reader.messages())
    blocks = [m.message for m in messages if m.topic == topic(namespace, "block")]
    accel = [m.message for m in messages if m.topic == topic(namespace, "accel")]
    # ~1.5 s of 20 Hz blocks; what survived is a gap-free prefix of what was sent.
    assert len(blocks) >= 15 and len(accel) >= 150
    for k, block in enumerate(blocks):
        np.testing.assert_array_equal(
            np.frombuffer(bytes(block.data), "<f8").reshape(BLOCK_SAMPLES, -1), block_table(k))
    _check_accel(accel)

    info = RosProcess.python_module("gear_monitor.cli.main", ["info", str(path)])
    assert info.process.wait(30) == 2 and "--recover" in info.stderr
    assert_clean(info)
    recovered = RosProcess.python_module("gear_monitor.cli.main", ["info", "--recover", str(path)])
    assert recovered.process.wait(30) == 0, recovered.stderr
    assert f"messages:  {len(messages)}" in recovered.stdout


# --- never overwrite -----------------------------------------------------------------------------

def test_refuses_to_overwrite_unless_told(tmp_path):
    path = tmp_path / "existing.mcap"
    path.write_bytes(b"precious")
    refused = start_recorder("-o", str(path))
    assert refused.process.wait(30) == 2
    assert "exist" in refused.stderr and "--overwrite" in refused.stderr
    assert_clean(refused)
    assert path.read_bytes() == b"precious"

    with start_recorder("-o", str(path), "--overwrite", "--topics", "/rec_none") as recorder:
        recorder.wait_for_output("recording to", 30.0)
        assert recorder.stop(signal.SIGINT) == 0, recorder.stderr
    with BagReader(path) as reader:
        assert reader.message_count == 0


# --- the real simulator --------------------------------------------------------------------------

def test_records_the_simulator_node(tmp_path):
    pytest.importorskip("gear_vibration_sim.cli.run")
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    namespace = "/rec_sim"
    path = tmp_path / "sim.mcap"
    with RosProcess.python_module("gear_vibration_sim.cli.run",
                                  ["--ros-args", "-r", f"__ns:={namespace}"]) as sim, \
            start_recorder("-o", str(path), "--ros-args", "-r", f"__ns:={namespace}") as recorder:
        recorder.wait_for_output(f"subscribed to {namespace}/vibration/block", 30.0)
        time.sleep(3.0)
        assert sim.running(), sim.stderr
        assert recorder.stop(signal.SIGINT) == 0, recorder.stderr
        assert_clean(recorder)
    by_topic: dict[str, list] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages():
            by_topic.setdefault(connection.topic, []).append(
                reader.deserialize(raw, connection.msgtype))
    blocks = by_topic[f"{namespace}/vibration/block"]
    assert len(blocks) >= 10 and f"{namespace}/dashboard/levels/pinion_y_acc_m_s2" in by_topic
    # Sample indices run on from block to block: no block was lost between two recorded ones.
    first_column = [np.frombuffer(b.data.tobytes(), "<f8").reshape(b.width, -1)[:, 0]
                    for b in blocks]
    assert all(np.array_equal(np.diff(c), np.ones(len(c) - 1)) for c in first_column)
    assert all(nxt[0] == prev[-1] + 1 for prev, nxt in zip(first_column, first_column[1:]))


# --- pure functions ------------------------------------------------------------------------------

def test_subscription_qos_follows_rosbag2s_rule():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    reliable = QoSProfile(depth=10)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    assert subscription_qos([reliable, latched]).reliability == ReliabilityPolicy.RELIABLE
    assert subscription_qos([reliable, latched]).durability == DurabilityPolicy.VOLATILE
    assert subscription_qos([latched]).durability == DurabilityPolicy.TRANSIENT_LOCAL
    mixed = subscription_qos([reliable, qos_profile_sensor_data], depth=7)
    assert (mixed.reliability, mixed.depth) == (ReliabilityPolicy.BEST_EFFORT, 7)


def test_late_publisher_check_flags_what_the_subscription_cannot_match():
    from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data

    from gear_monitor.nodes.recorder import _matches

    reliable = subscription_qos([QoSProfile(depth=10)])
    assert _matches(QoSProfile(depth=10), reliable)
    assert not _matches(qos_profile_sensor_data, reliable)
    latched = subscription_qos([QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)])
    assert not _matches(QoSProfile(depth=10), latched)
    assert _matches(QoSProfile(depth=10), subscription_qos([qos_profile_sensor_data]))


def test_default_output_name_is_utc():
    import datetime
    moment = datetime.datetime(2025, 1, 14, 10, 30, 5,
                               tzinfo=datetime.timezone(datetime.timedelta(hours=1)))
    assert default_output_name(moment) == "recording_20250114T093005Z.mcap"


def _main() -> int:
    parser = argparse.ArgumentParser(description="publisher process of tests/test_recorder.py")
    parser.add_argument("namespace")
    parser.add_argument("kinds", help="comma-separated: block,accel,diag")
    parser.add_argument("duration_s", type=float)
    args = parser.parse_args()
    return _publish(args.namespace, args.kinds.split(","), args.duration_s)


if __name__ == "__main__":
    sys.exit(_main())
