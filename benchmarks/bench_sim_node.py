"""CPU share of the ``sim`` node at the default rate, and the highest sample rate it keeps up with.

For each sample rate the node runs as its own process (``python -m gear_vibration_sim.cli.run``,
its defaults otherwise) with one subscriber process receiving the block stream and every
level and tach topic, as a monitor and a dashboard would. After a warm-up it is measured for
``--duration`` seconds:

* CPU: the node process's user + system time from ``/proc/<pid>/stat`` over wall time (fraction of
  one core; the target at the defaults is <= 25 %);
* lag and overruns: the worst ``lag_s`` and the new ``overruns`` in its ``/diagnostics`` during the
  window; it keeps up ("real time") when the lag stays below one block and no overrun occurs.

Baselines measured in the same run, in-process without ROS, as CPU seconds per simulated second:
the engine alone (``StreamingEngine.advance``, the floor no node can go below) and the engine plus
:class:`~gear_vibration_sim.topics.MessageBuilder` (every message object made, none sent). The
table prints the node's CPU as ratios to both.

Usage::

    python benchmarks/bench_sim_node.py [--duration 10] [--rates 25600 51200 76800 100000]

The ROS domain is ``GEAR_TEST_DOMAIN_ID`` or 100 + pid % 100, discovery limited to this machine.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from pathlib import Path

# The test harness starts processes and subscribers in the environment the tests use.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from bench_dashboard import cpu_seconds  # noqa: E402
from ros_harness import RosProcess, TopicRecorder  # noqa: E402

from gear_vibration_sim.messages.topics import BLOCK_TOPIC, LEVEL_TOPICS, TACH_TOPIC, MessageBuilder
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ

NAMESPACE = "/bench_sim"
BLOCK_DURATION_S = 0.05
SUBSCRIBED = {
    BLOCK_TOPIC: "sensor_msgs/msg/PointCloud2",
    **{topic: "geometry_msgs/msg/Vector3Stamped" for topic in LEVEL_TOPICS},
    TACH_TOPIC: "sensor_msgs/msg/TimeReference",
}


def in_process_cpu_per_simulated_s(sample_rate_hz: float, seconds: float) -> tuple[float, float]:
    """(engine alone, engine + message building), CPU s per simulated s."""
    pair = load_gear_pair()
    block = round(BLOCK_DURATION_S * sample_rate_hz)
    blocks = max(1, round(seconds / BLOCK_DURATION_S))
    engine = StreamingEngine(pair, sample_rate_hz=sample_rate_hz, seed=1)
    engine.advance(block)                                   # compile / warm caches
    start = time.process_time()
    for _ in range(blocks):
        engine.advance(block)
    engine_only = (time.process_time() - start) / (blocks * BLOCK_DURATION_S)
    builder = MessageBuilder.for_engine(engine, "gearbox", 0)
    builder.build(engine.advance(block))
    start = time.process_time()
    for _ in range(blocks):
        builder.build(engine.advance(block))
    with_messages = (time.process_time() - start) / (blocks * BLOCK_DURATION_S)
    return engine_only, with_messages


def _values(diagnostics) -> dict[str, str]:
    return {kv.key: kv.value for kv in diagnostics.msg.status[0].values}


def measure_node(sample_rate_hz: float, duration_s: float) -> dict[str, float]:
    """Run the node at ``sample_rate_hz`` with a subscriber; CPU share, worst lag, new overruns."""
    topics = {f"{NAMESPACE}/{name}": type_name for name, type_name in SUBSCRIBED.items()}
    topics["/diagnostics"] = "diagnostic_msgs/msg/DiagnosticArray"
    block_topic = f"{NAMESPACE}/vibration/block"
    with TopicRecorder(topics) as subscriber:
        node = RosProcess.python_module("gear_vibration_sim.cli.run", [
            "--ros-args", "-r", f"__ns:={NAMESPACE}", "-p", f"sample_rate_hz:={sample_rate_hz:.1f}",
            "-p", "seed:=1"])
        try:
            subscriber.wait_for(block_topic, 1, timeout_s=60.0)
            time.sleep(2.0)                                 # past start-up and the first catch-up
            before = [_values(m) for m in subscriber.messages("/diagnostics")]
            cpu_start, wall_start = cpu_seconds(node.pid), time.monotonic()
            time.sleep(duration_s)
            cpu = (cpu_seconds(node.pid) - cpu_start) / (time.monotonic() - wall_start)
            window = [_values(m) for m in subscriber.messages("/diagnostics")][len(before):]
        finally:
            node.stop(signal.SIGINT)
            node.close()
    lag = max(float(values["lag_s"]) for values in window)
    overruns = int(window[-1]["overruns"]) - (int(before[-1]["overruns"]) if before else 0)
    return {"cpu": cpu, "lag_s": lag, "overruns": overruns,
            "real_time": lag < BLOCK_DURATION_S and overruns == 0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="measured seconds per rate")
    parser.add_argument("--rates", type=float, nargs="+",
                        default=[DEFAULT_SAMPLE_RATE_HZ, 51_200.0, 76_800.0, 100_000.0],
                        help="sample rates, Hz")
    args = parser.parse_args()
    print(f"sim node, one subscriber of blocks + levels + tach, {args.duration:g} s per rate; "
          f"CPU as a fraction of one core ({os.cpu_count()} cores, load {os.getloadavg()[0]:.1f})")
    print(f"{'rate Hz':>9} {'engine':>8} {'+msgs':>8} {'node':>8} {'node/engine':>12} "
          f"{'node/+msgs':>11} {'worst lag s':>12} {'overruns':>9}  real time")
    for rate in args.rates:
        engine_only, with_messages = in_process_cpu_per_simulated_s(rate, min(args.duration, 3.0))
        node = measure_node(rate, args.duration)
        print(f"{rate:>9.0f} {engine_only:>8.1%} {with_messages:>8.1%} {node['cpu']:>8.1%} "
              f"{node['cpu'] / engine_only:>12.2f} {node['cpu'] / with_messages:>11.2f} "
              f"{node['lag_s']:>12.3f} {node['overruns']:>9d}  {'yes' if node['real_time'] else 'NO'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
