"""Benchmark: what a consumer pays per block message, by the way it is decoded, and what the
simulator pays per message it publishes.

The question is the issue's "sensor-level stream" and "compiled decoding of blocks": would the
monitors save much if they received two channels instead of eighteen, or decoded the CDR
themselves? Per default block (50 ms, 25.6 kHz x 18 float64 channels, 184 kB), thread CPU:

* the monitor's path: ``rclpy.serialization.deserialize_message`` into a ``PointCloud2``, then
  :func:`~gear_vibration_sim.messages.block_msg.msg_to_block` (the baseline);
* :func:`~gear_vibration_sim.messages.block_cdr.decode_block` straight from the CDR bytes (what
  the dashboard and the offline analysis do);
* the same two for a block of the three channels a sensor-level stream would carry for the
  monitor (sample index, shaft angle, one accelerometer; time is derived from the index);
* encoding the 18-channel block (:class:`~gear_vibration_sim.messages.block_cdr.BlockCdrEncoder`)
  and advancing the engine by one block, to compare with.

    python benchmarks/bench_block_decoding.py [--repeats 300]

Prints microseconds per block and each path's ratio to the baseline.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def per_call_us(function, repeats: int) -> float:
    """Best of three runs of ``repeats`` calls, thread CPU microseconds per call."""
    best = float("inf")
    for _ in range(3):
        start = time.thread_time()
        for _ in range(repeats):
            function()
        best = min(best, time.thread_time() - start)
    return 1e6 * best / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300)
    options = parser.parse_args()

    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import PointCloud2

    from gear_vibration_sim.messages.block_cdr import BlockCdrEncoder, decode_block
    from gear_vibration_sim.messages.block_msg import msg_to_block
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
    from gear_vibration_sim.numerics.engine import StreamingEngine
    from gear_vibration_sim.numerics.limits import samples_per_block

    engine = StreamingEngine(load_gear_pair(), seed=1)
    samples = samples_per_block(engine.sample_rate)
    engine.advance(samples)                   # compile / load the kernels first
    block = engine.advance(samples)
    full = BlockCdrEncoder("gearbox1", CHANNEL_NAMES).encode(block.columns, 10**9)
    sensor_names = ("sample_index", "pinion_angle_rad", "pinion_y_acc_m_s2")
    sensor_columns = np.ascontiguousarray(
        block.columns[:, [CHANNEL_NAMES.index(name) for name in sensor_names]])
    sensor = BlockCdrEncoder("gearbox1", sensor_names).encode(sensor_columns, 10**9)
    encoder = BlockCdrEncoder("gearbox1", CHANNEL_NAMES)

    repeats = options.repeats
    rows = [
        ("18 channels: rclpy deserialize + msg_to_block (monitor, baseline)",
         per_call_us(lambda: msg_to_block(deserialize_message(full, PointCloud2)), repeats)),
        ("18 channels: decode_block from the CDR bytes",
         per_call_us(lambda: decode_block(full), repeats)),
        ("3 channels: rclpy deserialize + msg_to_block",
         per_call_us(lambda: msg_to_block(deserialize_message(sensor, PointCloud2)), repeats)),
        ("3 channels: decode_block from the CDR bytes",
         per_call_us(lambda: decode_block(sensor), repeats)),
        ("18 channels: BlockCdrEncoder.encode (simulator)",
         per_call_us(lambda: encoder.encode(block.columns, 10**9), repeats)),
        ("engine.advance of one block (simulator)",
         per_call_us(lambda: engine.advance(samples), max(repeats // 10, 10))),
    ]
    print(f"bench_block_decoding: {samples} samples per block, {len(full)} bytes with 18 channels, "
          f"{len(sensor)} with 3; thread CPU, best of 3 x {repeats}")
    baseline = rows[0][1]
    for name, microseconds in rows:
        print(f"  {name:<68s} {microseconds:8.1f} us  ({microseconds / baseline:.2f}x baseline)")


if __name__ == "__main__":
    main()
