"""What delivering the block streams costs, without any of the project's nodes: bytes decide.

For each stream, one publisher process with ``--gearboxes`` publishers (``/gearboxK/<stream>``,
one node, the ``EventsExecutor``, a 50 ms timer) publishes the serialized message of a real
default block, as the simulator does, and ``--readers`` processes (as the monitors, the recorder
and the dashboard) each take every gearbox's messages raw and count them. Nothing is built,
decoded or judged: what is left is rclpy and Fast DDS moving the bytes. Streams:

* ``vibration/block``: every channel of the block (the model's whole state, 18 channels);
* ``vibration/sensors``: its sensor channels (``channels.SENSOR_CHANNELS``), what the monitor and
  the dashboard read.

After ``--warm-up`` s the CPU of every process (user + system, ``/proc/<pid>/stat``) is measured
over ``--seconds`` and printed as a share of one core, in all and per gearbox, against the block
stream measured in the same run, and the messages each reader received a second per gearbox
(20 when nothing is lost).

    python benchmarks/fleet_transport.py [--gearboxes 8] [--readers 3] [--seconds 15]

The ROS domain is ``--domain-id`` (default ``ROS_DOMAIN_ID``, else 100 + pid % 100); discovery
stays on this machine.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

from bench_dashboard import cpu_seconds

from gear_vibration_sim.messages.topics import BLOCK_TOPIC, SENSOR_TOPIC

PUBLISHER = r"""
import signal, sys
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2
from gear_vibration_sim.messages.topics import MessageBuilder, fleet_namespace, topic_layout
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.nodes.qos import rclpy_profile
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_BLOCK_DURATION_S, samples_per_block
gearboxes, stream = int(sys.argv[1]), sys.argv[2]
engine = StreamingEngine(load_gear_pair(None), seed=1)
block = engine.advance(samples_per_block(engine.sample_rate))
payload = next(data for topic, data, _ in MessageBuilder.for_engine(engine, "gearbox1", 0).build(block)
               if topic == stream)
qos = next(rclpy_profile(spec.qos) for spec in topic_layout(engine.sample_rate, len(block))
           if spec.name == stream)
stop = []
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
signal.signal(signal.SIGINT, lambda *_: stop.append(True))
node = rclpy.create_node("transport_publisher")
publishers = [node.create_publisher(PointCloud2, f"{fleet_namespace(k)}/{stream}", qos)
              for k in range(1, gearboxes + 1)]
def tick():
    for publisher in publishers:
        publisher.publish(payload)
node.create_timer(DEFAULT_BLOCK_DURATION_S, tick)
executor = EventsExecutor()
executor.add_node(node)
print(len(payload), flush=True)
while not stop:
    executor.spin_once(timeout_sec=0.1)
"""

READER = r"""
import signal, sys
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2
from gear_vibration_sim.messages.topics import fleet_namespace
gearboxes, stream, name = int(sys.argv[1]), sys.argv[2], sys.argv[3]
stop, received = [], [0]
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
signal.signal(signal.SIGINT, lambda *_: stop.append(True))
signal.signal(signal.SIGUSR1, lambda *_: print(received[0], flush=True))
node = rclpy.create_node(name)
qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE)
def on_message(data):
    received[0] += 1
subscriptions = [node.create_subscription(PointCloud2, f"{fleet_namespace(k)}/{stream}", on_message,
                                          qos, raw=True) for k in range(1, gearboxes + 1)]
executor = EventsExecutor()
executor.add_node(node)
while not stop:
    executor.spin_once(timeout_sec=0.1)
"""


def measure(stream: str, gearboxes: int, readers: int, warm_up_s: float, seconds: float,
            env: dict[str, str]) -> dict:
    """CPU of the publisher and of each reader over ``seconds``, messages received."""
    python = sys.executable
    reader_processes = [subprocess.Popen(
        [python, "-c", READER, str(gearboxes), stream, f"transport_reader{k}"], env=env,
        stdout=subprocess.PIPE, text=True) for k in range(readers)]
    publisher = subprocess.Popen([python, "-c", PUBLISHER, str(gearboxes), stream], env=env,
                                 stdout=subprocess.PIPE, text=True)
    processes = [publisher, *reader_processes]
    try:
        size = int(publisher.stdout.readline())
        time.sleep(warm_up_s)
        counts_before = _counts(reader_processes)
        cpu_before = [cpu_seconds(process.pid) for process in processes]
        start = time.monotonic()
        time.sleep(seconds)
        cpu_after = [cpu_seconds(process.pid) for process in processes]
        elapsed = time.monotonic() - start
        counts_after = _counts(reader_processes)
    finally:
        for process in processes:
            process.send_signal(signal.SIGINT)
        for process in processes:
            process.wait(timeout=30)
    percent = [100.0 * (after - before) / elapsed for before, after in zip(cpu_before, cpu_after)]
    received = sum(after - before for before, after in zip(counts_before, counts_after))
    return {"stream": stream, "bytes": size, "publisher": percent[0], "readers": percent[1:],
            "total": sum(percent), "received_per_s": received / elapsed / gearboxes / readers}


def _counts(processes: list[subprocess.Popen]) -> list[int]:
    counts = []
    for process in processes:
        process.send_signal(signal.SIGUSR1)
        counts.append(int(process.stdout.readline()))
    return counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--gearboxes", type=int, default=8)
    parser.add_argument("--readers", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--warm-up", type=float, default=5.0)
    parser.add_argument("--domain-id", type=int)
    options = parser.parse_args()
    if not 1 <= options.gearboxes <= 64:
        parser.error(f"--gearboxes must be 1 to 64, got {options.gearboxes}")
    if not 1 <= options.readers <= 8:
        parser.error(f"--readers must be 1 to 8, got {options.readers}")
    if not options.seconds >= 5:
        parser.error(f"--seconds must be at least 5, got {options.seconds}")
    domain = options.domain_id if options.domain_id is not None else int(
        os.environ.get("ROS_DOMAIN_ID", 100 + os.getpid() % 100))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    print(f"fleet_transport: {options.gearboxes} gearboxes, 20 messages a second each, "
          f"{options.readers} readers, {options.seconds:g} s, ROS_DOMAIN_ID={domain}")
    baseline = None
    for stream in (BLOCK_TOPIC, SENSOR_TOPIC):
        result = measure(stream, options.gearboxes, options.readers, options.warm_up,
                         options.seconds, env)
        baseline = baseline or result["total"]
        readers = " ".join(f"{value:.1f}" for value in result["readers"])
        print(f"  {stream:18s} {result['bytes'] / 1000:6.1f} kB: publisher {result['publisher']:5.1f} %, "
              f"readers {readers} %; total {result['total']:5.1f} % = "
              f"{result['total'] / options.gearboxes:.2f} % per gearbox "
              f"({result['total'] / baseline:.2f}x the block stream); received "
              f"{result['received_per_s']:.2f} a second per gearbox and reader",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
