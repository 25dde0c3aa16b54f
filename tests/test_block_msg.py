"""Sample blocks as PointCloud2 sample tables: layout, round trips, foreign layouts, bad input."""

from __future__ import annotations

import array
import timeit

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags_cdr import rosbags_cdr
from sensor_msgs.msg import PointCloud2, PointField

from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.messages.block_cdr import BlockCdrEncoder, decode_block
from gear_vibration_sim.messages.block_msg import block_to_msg, msg_to_block
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.numerics.sample_block import BlockFormatError, SampleBlock

STAMP_NS = 1_234_567_890_123


@pytest.fixture
def table() -> np.ndarray:
    """A 50 ms block at 20 kHz of all catalogue channels."""
    return np.random.default_rng(7).standard_normal((1000, len(CHANNEL_NAMES)))


def test_message_layout_is_a_float64_sample_table(table):
    msg = block_to_msg(table, STAMP_NS, "gearbox_1")

    assert (msg.height, msg.width) == (1, 1000)
    assert [f.name for f in msg.fields] == list(CHANNEL_NAMES)
    assert [f.offset for f in msg.fields] == [8 * i for i in range(len(CHANNEL_NAMES))]
    assert {(f.datatype, f.count) for f in msg.fields} == {(PointField.FLOAT64, 1)}
    assert msg.point_step == 8 * len(CHANNEL_NAMES)
    assert msg.row_step == msg.point_step * 1000
    assert (msg.is_bigendian, msg.is_dense) == (False, True)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 567_890_123)
    assert msg.header.frame_id == "gearbox_1"
    # Interleaved row-major: the bytes are the table's own little-endian bytes.
    assert bytes(msg.data) == table.astype("<f8").tobytes()


def test_decoding_is_a_zero_copy_read_only_view(table):
    msg = block_to_msg(table, STAMP_NS, "gearbox_1")
    block = msg_to_block(msg)

    assert block.channel_names == CHANNEL_NAMES
    assert np.array_equal(block.samples, table)
    assert np.shares_memory(block.samples, np.frombuffer(msg.data, np.uint8))
    with pytest.raises(ValueError):
        block.samples[0, 0] = 1.0
    force_column = table[:, CHANNEL_NAMES.index("mesh_force_N")]
    assert np.array_equal(block.column("mesh_force_N"), force_column)
    assert (block.stamp_ns, block.frame_id, block.n_samples) == (STAMP_NS, "gearbox_1", 1000)


def test_round_trip_through_cdr(table):
    cdr = serialize_message(block_to_msg(table, STAMP_NS, "g"))
    received = deserialize_message(cdr, PointCloud2)

    assert isinstance(received.data, array.array)
    block = msg_to_block(received)
    assert np.array_equal(block.samples, table)
    assert block.stamp_ns == STAMP_NS


def test_mapping_columns_keep_their_order_or_the_requested_one():
    columns = {"b_m": [1.0, 2.0], "a_N": np.array([3.0, 4.0]), "c_s": (5, 6)}

    in_key_order = msg_to_block(block_to_msg(columns, 0, "g"))
    assert in_key_order.channel_names == ("b_m", "a_N", "c_s")
    assert np.array_equal(in_key_order.samples, [[1, 3, 5], [2, 4, 6]])

    selected = msg_to_block(block_to_msg(columns, 0, "g", channel_names=["c_s", "b_m"]))
    assert selected.channel_names == ("c_s", "b_m")
    assert np.array_equal(selected.column("b_m"), [1.0, 2.0])


def test_empty_block_round_trips():
    block = msg_to_block(block_to_msg(np.empty((0, 3)), 5, "g", channel_names=["a", "b", "c"]))
    assert block.samples.shape == (0, 3)


def test_reads_a_foreign_layout_from_the_field_descriptions():
    # Fields out of offset order, with an 8-byte gap: decoded by name/offset, not by position.
    layout = np.dtype({"names": ["speed", "force"], "formats": ["<f8", "<f8"],
                       "offsets": [16, 0], "itemsize": 24})
    points = np.zeros(4, dtype=layout)
    points["speed"] = [1.0, 2.0, 3.0, 4.0]
    points["force"] = [10.0, 20.0, 30.0, 40.0]
    msg = PointCloud2(height=2, width=2, point_step=24, row_step=48, is_dense=True,
                      fields=[_field("speed", offset=16), _field("force", offset=0)],
                      data=points.tobytes())

    block = msg_to_block(msg)
    assert block.channel_names == ("speed", "force")
    assert np.array_equal(block.samples, [[1, 10], [2, 20], [3, 30], [4, 40]])


def _valid_msg() -> PointCloud2:
    return block_to_msg(np.arange(6.0).reshape(3, 2), 0, "g", channel_names=["a", "b"])


def _with(**changes) -> PointCloud2:
    msg = _valid_msg()
    for name, value in changes.items():
        setattr(msg, name, value)
    return msg


def _field(name: str, offset: int, datatype: int = PointField.FLOAT64,
           count: int = 1) -> PointField:
    return PointField(name=name, offset=offset, datatype=datatype, count=count)


@pytest.mark.parametrize("msg, complaint", [
    (_with(fields=[]), "no fields"),
    (_with(fields=[_field("a", 0, PointField.FLOAT32), _field("b", 8)]), "'a' is 1 x FLOAT32"),
    (_with(fields=[_field("a", 0), _field("b", 8, count=2)]), "'b' is 2 x FLOAT64"),
    (_with(fields=[_field("a", 0), _field("a", 8)]), "duplicate channel name"),
    (_with(fields=[_field("a", 0), _field("b", 4)]), "overlap"),
    (_with(fields=[_field("a", 0), _field("b", 12)]), "does not fit"),
    (_with(is_bigendian=True), "big-endian"),
    (_with(row_step=40), "row_step = 40"),
    (_with(data=bytes(40)), "data has 40 bytes"),
], ids=["no-fields", "float32", "count", "duplicate", "overlap", "outside", "big-endian",
        "row-step", "data-size"])
def test_rejects_messages_that_are_not_sample_tables(msg, complaint):
    with pytest.raises(BlockFormatError, match=complaint):
        msg_to_block(msg)


@pytest.mark.parametrize("columns, stamp_ns, complaint", [
    (np.zeros((4, 3)), 0, r"shape \(4, 3\), expected \(n_samples, 18\)"),
    (np.array([["a"] * 18]), 0, "real numbers"),
    (np.zeros((4, 18)), -1, "outside"),
    (np.zeros((4, 18)), 2**31 * 10**9, "outside"),
    (np.zeros((4, 18)), 1.5, "integer number of nanoseconds"),
    ({"a": [1.0, 2.0], "b": [1.0]}, 0, "equal length"),
], ids=["columns", "dtype", "negative-stamp", "stamp-overflow", "float-stamp", "ragged"])
def test_rejects_input_that_makes_no_sample_table(columns, stamp_ns, complaint):
    with pytest.raises(BlockFormatError, match=complaint) as raised:
        block_to_msg(columns, stamp_ns, "g")
    assert isinstance(raised.value, GearSimError)


def test_rejects_missing_mapping_column():
    with pytest.raises(BlockFormatError, match="missing for channel"):
        block_to_msg({"a": [1.0]}, 0, "g", channel_names=["a", "b"])


def test_unknown_column_names_the_known_ones():
    block = msg_to_block(_valid_msg())
    with pytest.raises(KeyError, match="has: a, b"):
        block.column("c")


def test_block_shape_must_match_names():
    with pytest.raises(BlockFormatError, match="do not match"):
        SampleBlock(channel_names=("a",), samples=np.zeros((2, 2)), stamp_ns=0, frame_id="g")


def test_encoding_a_block_takes_the_fast_fill_path(table):
    # Filling uint8[] element by element from numpy takes about 8 ms for this block; the memcpy
    # path about 50 us including the 18 PointFields. The bound leaves room for a busy machine.
    runs = timeit.repeat(lambda: block_to_msg(table, STAMP_NS, "g"), number=20, repeat=3)
    seconds = min(runs) / 20
    assert seconds < 2e-3


@pytest.mark.parametrize("n_samples, frame_id", [(1000, "gearbox_1"), (1, "g"), (0, "gb"),
                                                 (1280, "a_frame_id_of_odd_length")])
def test_cdr_encoder_gives_the_message_block_to_msg_builds(n_samples, frame_id):
    """BlockCdrEncoder (prefix written once, samples copied once) against block_to_msg's
    message: rclpy decodes both to the same message, and the bytes are those rosbags' serializer
    writes for it (padding zeroed; rclpy leaves it uninitialised)."""
    table = np.random.default_rng(n_samples).standard_normal((n_samples, len(CHANNEL_NAMES)))
    encoder = BlockCdrEncoder(frame_id, CHANNEL_NAMES)
    for stamp_ns in (STAMP_NS, 0, STAMP_NS + 999_999_999):      # the cached prefix is re-stamped
        encoded = encoder.encode(table, stamp_ns)
        message = block_to_msg(table, stamp_ns, frame_id)
        reference = serialize_message(message)
        assert len(encoded) == len(reference)
        assert deserialize_message(encoded, PointCloud2) == deserialize_message(reference, PointCloud2)
        assert encoded == rosbags_cdr(message)
        decoded = decode_block(encoded)
        assert np.array_equal(decoded.samples, table)
        assert (decoded.stamp_ns, decoded.frame_id) == (stamp_ns, frame_id)
        assert encoded[-len(table.tobytes()) - 1:] == table.tobytes() + b"\x01"
    with pytest.raises(BlockFormatError, match="shape"):
        encoder.encode(table[:, :3], STAMP_NS)
    with pytest.raises(BlockFormatError, match="stamp_ns"):
        encoder.encode(table, -1)
