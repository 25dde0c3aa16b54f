"""What Fast DDS's transport costs the block stream: shared memory against UDP, same run.

One ``sim`` node (``gear-sim run``, defaults, ``seed:=1``) and one subscriber process of its
block stream (raw CDR, as the recorder and the dashboard subscribe) run with each value of
Fast DDS's ``FASTDDS_BUILTIN_TRANSPORTS`` given in ``--transports``, set for both processes:

* ``DEFAULT``: shared memory and UDPv4 (Fast DDS picks shared memory between processes of one
  host: what every run of this project uses unless told otherwise);
* ``UDPv4``: UDP only, as between two hosts (on one host through the loopback interface);
* ``SHM``: shared memory only;
* ``LARGE_DATA``: shared memory, with TCP instead of UDP for data between hosts.

After ``--warm-up`` s the CPU of each process (user + system from ``/proc/<pid>/stat``) is
measured over ``--seconds`` as a share of one core, and the subscriber counts the blocks it got
(lost = published in the window minus received, from the ``sample_index`` of the first and last
block). The transports alternate ``--repeats`` times; each figure is the best of its repeats,
and the table prints each against ``DEFAULT``.

    python benchmarks/dds_transports.py [--transports DEFAULT UDPv4 SHM LARGE_DATA] [--seconds 15]

The ROS domain is ``ROS_DOMAIN_ID`` or 100 + pid % 100; discovery stays on this machine.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from bench_dashboard import cpu_seconds

ROOT = Path(__file__).resolve().parents[1]

SUBSCRIBER = r"""
import json, signal
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2
from gear_vibration_sim.messages.block_cdr import decode_block
stop = []
signal.signal(signal.SIGINT, lambda *_: stop.append(True))
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("bench_block_subscriber")
indices = []
def on_block(data):
    indices.append(int(decode_block(data).column("sample_index")[0]))
node.create_subscription(PointCloud2, "vibration/block", on_block,
                         QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE), raw=True)
while not stop:
    rclpy.spin_once(node, timeout_sec=0.1)
print(json.dumps(indices), flush=True)
"""


def measure(transport: str, warm_up_s: float, seconds: float) -> dict[str, float]:
    """CPU of the simulator and the subscriber with ``transport``, and the blocks lost."""
    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS=transport, PYTHONPATH=str(ROOT))
    env.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    subscriber = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], env=env, cwd=ROOT,
                                  stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    time.sleep(2.0)
    sim = subprocess.Popen([sys.executable, "-m", "gear_vibration_sim.cli.main", "run", "--ros-args",
                            "-p", "seed:=1"], env=env, cwd=ROOT,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(warm_up_s)
        marks = {p.pid: cpu_seconds(p.pid) for p in (sim, subscriber)}
        start = time.monotonic()
        time.sleep(seconds)
        wall = time.monotonic() - start
        shares = {p.pid: (cpu_seconds(p.pid) - marks[p.pid]) / wall for p in (sim, subscriber)}
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(60)
        subscriber.send_signal(signal.SIGINT)
        indices = json.loads(subscriber.communicate(timeout=60)[0] or "[]")
    block = (indices[1] - indices[0]) if len(indices) > 1 else 1
    expected = (indices[-1] - indices[0]) // block + 1 if indices else 0
    return {"sim_cpu": shares[sim.pid], "subscriber_cpu": shares[subscriber.pid],
            "received": float(len(indices)), "lost": float(expected - len(indices))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--transports", nargs="+", default=["DEFAULT", "UDPv4", "SHM", "LARGE_DATA"])
    parser.add_argument("--seconds", type=float, default=15.0, help="measured seconds")
    parser.add_argument("--warm-up", type=float, default=6.0, help="seconds before measuring")
    parser.add_argument("--repeats", type=int, default=2, help="alternations of the transports")
    args = parser.parse_args()
    best: dict[str, dict[str, float]] = {}
    for _ in range(args.repeats):
        for transport in args.transports:
            figures = measure(transport, args.warm_up, args.seconds)
            kept = best.setdefault(transport, figures)
            for key in ("sim_cpu", "subscriber_cpu"):
                kept[key] = min(kept[key], figures[key])
            kept["lost"] = max(kept["lost"], figures["lost"])
    reference = best[args.transports[0]]
    print(f"block stream of one sim node to one subscriber, by FASTDDS_BUILTIN_TRANSPORTS; best of "
          f"{args.repeats} ({os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}), {args.seconds:g} s")
    print(f"{'transport':>12} {'sim CPU':>8} {'ratio':>6} {'subscriber CPU':>15} {'ratio':>6} "
          f"{'blocks lost (worst)':>20}")
    for transport, figures in best.items():
        print(f"{transport:>12} {figures['sim_cpu']:>8.1%} "
              f"{figures['sim_cpu'] / reference['sim_cpu']:>6.2f} {figures['subscriber_cpu']:>15.1%} "
              f"{figures['subscriber_cpu'] / reference['subscriber_cpu']:>6.2f} {figures['lost']:>20.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
