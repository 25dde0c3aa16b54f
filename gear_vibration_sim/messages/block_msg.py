"""A sample block as a ``sensor_msgs/msg/PointCloud2`` used as a typed sample table.

One message carries ``n`` consecutive samples of ``k`` channels: ``height = 1``, ``width = n``, one
``FLOAT64`` :class:`~sensor_msgs.msg.PointField` per channel (the field name carries the unit
suffix, see :mod:`gear_vibration_sim.numerics.channels`), little-endian, ``point_step = 8 k``,
``row_step = point_step * width``, ``is_dense = True``. The data is the row-major
``(samples x channels)`` table, which is the interleaved layout PointCloud2 prescribes.
``header.stamp`` is the acquisition time of the first sample and ``header.frame_id`` names the
gearbox.

PointCloud2 is used rather than a custom message so that every ROS 2 tool (``ros2 topic echo``,
rosbag2, Foxglove, PlotJuggler, rosbags) can read the blocks without our message package. Decoding
is self-describing: :func:`msg_to_block` reads the field names and offsets from the message, so a
reader needs neither our channel catalogue nor our column order.
"""

from __future__ import annotations

import array
from typing import Any, Mapping, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.numerics.sample_block import BlockFormatError, SampleBlock
from gear_vibration_sim.units import NS_PER_S

#: Bytes of one FLOAT64 value.
FLOAT64_SIZE = 8

#: Little-endian float64, the only element type of a sample table.
_LE_FLOAT64 = np.dtype("<f8")

#: ``builtin_interfaces/Time.sec`` is an int32.
_MAX_STAMP_NS = 2**31 * NS_PER_S - 1

_POINT_FIELD_TYPE_NAMES = {
    PointField.INT8: "INT8", PointField.UINT8: "UINT8", PointField.INT16: "INT16",
    PointField.UINT16: "UINT16", PointField.INT32: "INT32", PointField.UINT32: "UINT32",
    PointField.FLOAT32: "FLOAT32", PointField.FLOAT64: "FLOAT64",
}


def block_to_msg(columns: np.ndarray | Mapping[str, Any], stamp_ns: int, frame_id: str, *,
                 channel_names: Sequence[str] | None = None) -> PointCloud2:
    """Encode a sample table as a PointCloud2.

    Parameters
    ----------
    columns : numpy.ndarray or mapping of str to array_like
        Either a ``(n_samples, n_channels)`` real array, or a mapping from channel name to a 1-D
        array of ``n_samples`` values (all of the same length).
    stamp_ns : int
        Acquisition time of the first sample, nanoseconds, in ``[0, 2**31 s)``.
    frame_id : str
        Frame / gearbox name written to ``header.frame_id``.
    channel_names : sequence of str, optional
        Field names in column order. For an array it defaults to
        :data:`gear_vibration_sim.channels.CHANNEL_NAMES`; for a mapping to its keys in order
        (given, it selects and orders the mapping's columns).

    Returns
    -------
    sensor_msgs.msg.PointCloud2

    Raises
    ------
    BlockFormatError
        If the shapes, names or time stamp do not make a valid sample table.
    """
    if channel_names is not None:
        names = tuple(channel_names)
    else:
        names = tuple(columns) if isinstance(columns, Mapping) else CHANNEL_NAMES
    _check_names(names)
    if isinstance(columns, Mapping):
        table = _stack_columns(columns, names)
    else:
        table = _as_table(columns, len(names))
    stamp = _stamp_from_ns(stamp_ns)

    # Filling a uint8[] field from an array.array('B') costs a memcpy; rclpy iterates a numpy
    # array element by element, and bytes too when ROS_PYTHON_CHECK_FIELDS=1. The flat uint8 view
    # lets frombytes copy the table in one go.
    data = array.array("B")
    data.frombytes(table.reshape(-1).view(np.uint8))
    n_samples = table.shape[0]
    point_step = FLOAT64_SIZE * len(names)
    return PointCloud2(
        header=Header(stamp=stamp, frame_id=frame_id),
        height=1,
        width=n_samples,
        fields=[PointField(name=name, offset=FLOAT64_SIZE * i, datatype=PointField.FLOAT64, count=1)
                for i, name in enumerate(names)],
        is_bigendian=False,
        point_step=point_step,
        row_step=point_step * n_samples,
        data=data,
        is_dense=True,
    )


def msg_to_block(msg: Any) -> SampleBlock:
    """Decode a PointCloud2 sample table whatever its FLOAT64 fields.

    Parameters
    ----------
    msg : sensor_msgs.msg.PointCloud2 or compatible
        An rclpy message, or any object with PointCloud2's attributes whose ``data`` supports the
        buffer protocol (e.g. a message decoded by rosbags).

    Returns
    -------
    SampleBlock
        Columns in field order. When the fields are packed back to back (as
        :func:`block_to_msg` writes them) ``samples`` is a zero-copy read-only view of
        ``msg.data``; otherwise it is a copy.

    Raises
    ------
    BlockFormatError
        If the message is not a sample table: a field is not a single FLOAT64, the data is
        big-endian, fields overlap or leave the point, or the sizes are inconsistent.
    """
    fields = list(msg.fields)
    if not fields:
        raise BlockFormatError("PointCloud2 has no fields, so it is not a sample table")
    names = tuple(field.name for field in fields)
    _check_names(names)
    for field in fields:
        if field.datatype != PointField.FLOAT64 or field.count != 1:
            type_name = _POINT_FIELD_TYPE_NAMES.get(field.datatype, f"unknown ({field.datatype})")
            raise BlockFormatError(
                f"PointCloud2 field {field.name!r} is {field.count} x {type_name}; "
                f"a sample table has one FLOAT64 per field")
    if msg.is_bigendian:
        raise BlockFormatError("PointCloud2 is big-endian; sample tables are little-endian")

    point_step = msg.point_step
    offsets = [field.offset for field in fields]
    _check_offsets(names, offsets, point_step)
    n_samples = msg.height * msg.width
    if msg.row_step != msg.width * point_step:
        raise BlockFormatError(
            f"PointCloud2 row_step = {msg.row_step}, expected width * point_step = "
            f"{msg.width} * {point_step} = {msg.width * point_step}")
    data = msg.data
    data_size = memoryview(data).nbytes
    if data_size != n_samples * point_step:
        raise BlockFormatError(
            f"PointCloud2 data has {data_size} bytes, expected height * row_step = "
            f"{msg.height} * {msg.row_step} = {n_samples * point_step}")

    packed = all(offset == offsets[0] + FLOAT64_SIZE * i for i, offset in enumerate(offsets))
    if packed and n_samples > 0:
        samples = np.ndarray((n_samples, len(fields)), dtype=_LE_FLOAT64, buffer=data,
                             offset=offsets[0], strides=(point_step, FLOAT64_SIZE))
    elif n_samples > 0:
        samples = np.column_stack([
            np.ndarray((n_samples,), dtype=_LE_FLOAT64, buffer=data, offset=offset,
                       strides=(point_step,))
            for offset in offsets])
    else:
        samples = np.empty((0, len(fields)), dtype=_LE_FLOAT64)
    # Read-only: a frozen block must not write through into the message it was decoded from.
    samples.flags.writeable = False
    stamp = msg.header.stamp
    return SampleBlock(channel_names=names, samples=samples,
                       stamp_ns=int(stamp.sec) * NS_PER_S + int(stamp.nanosec),
                       frame_id=str(msg.header.frame_id))


def _as_table(columns: Any, n_channels: int) -> np.ndarray:
    """``columns`` as a C-contiguous little-endian float64 ``(n_samples, n_channels)`` array."""
    values = np.asarray(columns)
    if values.dtype.kind not in "fiu":
        raise BlockFormatError(f"sample table must be real numbers, got dtype {values.dtype}")
    if values.ndim != 2 or values.shape[1] != n_channels:
        raise BlockFormatError(
            f"sample table has shape {values.shape}, expected (n_samples, {n_channels}) "
            f"for {n_channels} channel names")
    return np.ascontiguousarray(values, dtype=_LE_FLOAT64)


def _stack_columns(columns: Mapping[str, Any], names: tuple[str, ...]) -> np.ndarray:
    """Interleave the named 1-D columns of ``columns`` into a ``(n_samples, n_channels)`` table."""
    missing = [name for name in names if name not in columns]
    if missing:
        raise BlockFormatError(f"columns missing for channel(s) {', '.join(missing)}")
    arrays = [np.asarray(columns[name]) for name in names]
    lengths = {array_.shape for array_ in arrays}
    if any(array_.ndim != 1 for array_ in arrays) or len(lengths) > 1:
        shapes = ", ".join(f"{name}: {array_.shape}" for name, array_ in zip(names, arrays))
        raise BlockFormatError(f"columns must be 1-D and of equal length, got {shapes}")
    return _as_table(np.column_stack(arrays), len(names))


def _check_names(names: tuple[str, ...]) -> None:
    """Field names must be non-empty strings, each once."""
    if not names:
        raise BlockFormatError("a sample table needs at least one channel")
    if any(not isinstance(name, str) or not name for name in names):
        raise BlockFormatError(f"channel names must be non-empty strings, got {names!r}")
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise BlockFormatError(f"duplicate channel name(s): {', '.join(duplicates)}")


def _check_offsets(names: tuple[str, ...], offsets: list[int], point_step: int) -> None:
    """Every field must lie inside the point and no two fields may overlap."""
    for name, offset in zip(names, offsets):
        if offset < 0 or offset + FLOAT64_SIZE > point_step:
            raise BlockFormatError(
                f"PointCloud2 field {name!r} at offset {offset} does not fit in "
                f"point_step = {point_step}")
    ordered = sorted(zip(offsets, names))
    for (offset, name), (next_offset, next_name) in zip(ordered, ordered[1:]):
        if next_offset < offset + FLOAT64_SIZE:
            raise BlockFormatError(
                f"PointCloud2 fields {name!r} (offset {offset}) and {next_name!r} "
                f"(offset {next_offset}) overlap")


def _stamp_from_ns(stamp_ns: int) -> Time:
    """``builtin_interfaces/Time`` of ``stamp_ns``, range-checked against its int32 seconds."""
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, (int, np.integer)):
        raise BlockFormatError(
            f"stamp_ns must be an integer number of nanoseconds, got {stamp_ns!r}")
    if not 0 <= stamp_ns <= _MAX_STAMP_NS:
        raise BlockFormatError(f"stamp_ns = {stamp_ns} is outside [0, {_MAX_STAMP_NS}]")
    seconds, nanoseconds = divmod(int(stamp_ns), NS_PER_S)
    return Time(sec=seconds, nanosec=nanoseconds)
