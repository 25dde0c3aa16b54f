"""Long run of the simulator node: does the sample count follow elapsed time x rate, without drift?

Starts ``sim`` in a subprocess, subscribes to its block stream from this process and, every
minute and at the end, compares the samples received with (clock now - run start) x sample rate;
also checks that ``sample_index`` never skips or repeats.

    ROS_DOMAIN_ID=72 python benchmarks/long_run_sim.py --duration-s 600
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import PointCloud2

from gear_vibration_sim.messages.block_msg import msg_to_block
from gear_vibration_sim.numerics.limits import (
    DEFAULT_SAMPLE_RATE_HZ,
    samples_per_block,
)

RATE_HZ = round(DEFAULT_SAMPLE_RATE_HZ)          # the node runs at its defaults
BLOCK_SAMPLES = samples_per_block(DEFAULT_SAMPLE_RATE_HZ)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=600.0)
    args = parser.parse_args()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    sim = subprocess.Popen([sys.executable, "-m", "gear_vibration_sim.cli.run", "--ros-args",
                            "-r", "__ns:=/long_run", "-p", "seed:=1"], env=env)
    rclpy.init()
    node = rclpy.create_node("long_run_counter")
    state = {"received": 0, "next_index": 0, "gaps": 0, "start_ns": None}

    def on_block(message: PointCloud2) -> None:
        block = msg_to_block(message)
        index = block.column("sample_index")
        if state["start_ns"] is None:
            # Stamp of sample k: start + k / rate, rounded half up to the ns (39062.5 ns per sample).
            state["start_ns"] = block.stamp_ns - (2 * int(index[0]) * 10**9 + RATE_HZ) // (2 * RATE_HZ)
            state["next_index"] = int(index[0])
        if int(index[0]) != state["next_index"] or np.any(np.diff(index) != 1):
            state["gaps"] += 1
        state["next_index"] = int(index[-1]) + 1
        state["received"] += block.n_samples

    node.create_subscription(PointCloud2, "/long_run/vibration/block", on_block, QoSProfile(depth=100))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    start = time.monotonic()
    next_report = 60.0
    reported_end = False
    print("elapsed_s  samples_received  expected  difference  gaps_or_repeats", flush=True)
    try:
        while time.monotonic() - start < args.duration_s:
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic() - start
            due = now >= next_report or (now >= args.duration_s - 0.2 and not reported_end)
            if state["start_ns"] is not None and due:
                reported_end = now >= args.duration_s - 0.2
                elapsed = (node.get_clock().now().nanoseconds - state["start_ns"]) / 1e9
                expected = elapsed * RATE_HZ
                print(f"{elapsed:9.1f}  {state['received']:16d}  {expected:8.0f}  "
                      f"{state['received'] - expected:10.0f}  {state['gaps']:15d}", flush=True)
                next_report += 60.0
    finally:
        sim.send_signal(signal.SIGINT)
        code = sim.wait(20)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown()
    print(f"sim exit code {code}; a difference within one block ({BLOCK_SAMPLES} samples) is the target")


if __name__ == "__main__":
    main()
