"""The batch MCAP writer against the reference Python writer: the same file, byte for byte.

``mcap.writer.Writer`` (the mcap package's own writer, defaults: chunked, all indexes, statistics,
summary offsets, CRCs) is given the same schemas, channels and messages one call per message;
:class:`McapFileWriter` gets them in batches. Chunk sizes small enough that chunks close inside
batches, batches of equal-size messages (the vectorised path) and of mixed sizes, empty messages,
and every compression.
"""

from __future__ import annotations

import io
import random

import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from gear_vibration_sim.bag.format import CHUNK_COMPRESSION
from gear_vibration_sim.bag.mcap_file import McapFileWriter
from gear_vibration_sim.bag.writer import BagWriter

_REFERENCE_COMPRESSION = {"lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD,
                          "": CompressionType.NONE}


def _batches(seed: int) -> list[tuple[int, list[int], list[bytes]]]:
    """Batches (channel, log times, datas): equal sizes, mixed sizes, empties; times not sorted."""
    rng = random.Random(seed)
    batches = []
    for i in range(60):
        channel = rng.randint(1, 3)
        count = rng.choice([1, 2, 7, 40])
        if i % 3:
            size = rng.choice([0, 5, 64, 3000])
            sizes = [size] * count
        else:
            sizes = [rng.randint(0, 500) for _ in range(count)]
        times = [rng.randint(0, 10**12) for _ in range(count)]
        datas = [rng.randbytes(size) for size in sizes]
        batches.append((channel, times, datas))
    return batches


def _definitions(writer) -> None:
    first = writer.register_schema(name="pkg/msg/A", encoding="ros2msg", data=b"float64 x\n")
    second = writer.register_schema(name="pkg/msg/B", encoding="ros2msg", data=b"string s\n")
    for topic, schema in (("/a", first), ("/b", second), ("/c", first)):
        writer.register_channel(topic=topic, message_encoding="cdr", schema_id=schema,
                                metadata={"offered_qos_profiles": topic})


@pytest.mark.parametrize("compression", ["lz4", "zstd", ""])
@pytest.mark.parametrize("chunk_size", [1, 2000, 50_000, 1 << 20])
def test_batches_give_the_reference_writers_file(compression, chunk_size):
    batches = _batches(seed=chunk_size)
    reference_stream = io.BytesIO()
    reference = Writer(reference_stream, chunk_size=chunk_size,
                       compression=_REFERENCE_COMPRESSION[compression])
    reference.start(profile="ros2", library="test")
    _definitions(reference)
    for channel, times, datas in batches:
        for log_time, data in zip(times, datas):
            reference.add_message(channel, log_time, data, log_time)
    reference.finish()

    stream = io.BytesIO()
    writer = McapFileWriter(stream, chunk_size=chunk_size, compression=compression)
    writer.start(profile="ros2", library="test")
    _definitions(writer)
    for channel, times, datas in batches:
        writer.add_messages(channel, times, datas, times)
    writer.finish()
    assert stream.getvalue() == reference_stream.getvalue()


def test_closed_count_is_the_messages_of_closed_chunks():
    stream = io.BytesIO()
    writer = McapFileWriter(stream, chunk_size=1000, compression="")
    writer.start(profile="ros2", library="test")
    _definitions(writer)
    # Each record is 31 + 100 bytes; the definitions are in the open chunk already.
    closed = writer.add_messages(1, list(range(20)), [bytes(100)] * 20, list(range(20)))
    assert 0 < closed < 20
    written_before = len(stream.getvalue())
    assert writer.add_messages(1, [20], [bytes(1)], [20]) == 0
    assert len(stream.getvalue()) == written_before      # still in the open chunk


def test_write_batch_equals_write_per_message(tmp_path):
    """BagWriter.write_batch (runs of one topic) and write (one by one): identical files."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    messages = []
    for i in range(3000):
        message = Vector3Stamped()
        message.header.frame_id = "gb" if i % 7 else "gearbox_long_name"
        message.vector.x = float(i)
        messages.append((f"/t{i // 50 % 3}", serialize_message(message), 10**9 + 1000 * i))
    paths = []
    for batched in (False, True):
        path = tmp_path / f"{batched}.mcap"
        with BagWriter(path, chunk_size=20_000) as bag:
            for topic in ("/t0", "/t1", "/t2"):
                bag.add_topic(topic, Vector3Stamped)
            if batched:
                for first in range(0, len(messages), 50):
                    run = messages[first:first + 50]
                    bag.write_batch(run[0][0], [data for _, data, _ in run],
                                    [stamp for _, _, stamp in run])
            else:
                for topic, data, stamp in messages:
                    bag.write(topic, data, stamp)
            assert bag.messages_on_disk < len(messages)
        paths.append(path)
    assert paths[0].read_bytes() == paths[1].read_bytes()
    with open(paths[1], "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary.statistics.message_count == len(messages)
    assert {chunk.compression for chunk in summary.chunk_indexes} == {CHUNK_COMPRESSION}
