"""Speed of the crack monitor: offline analysis of a recording, and the live node's CPU share.

Offline. A healthy recording of ``--minutes`` minutes at the defaults (25.6 kHz, 50 ms blocks,
dashboards and tach included, as the node publishes them) is written once with
``gear_vibration_sim.offline.write_mcap`` into ``--workdir`` and reused. Timed on it, best of
``--repeats``, scaled to one hour:

* ``analyze``: :func:`gear_monitor.analysis.analyze_recording` with the node's defaults (learning
  its baseline from the start), what ``gear-monitor analyze FILE.mcap`` runs;
* baselines measured in the same run: reading the blocks with the plain reader
  (``BagReader.messages``, rclpy deserialization, ``msg_to_block``: the raw decode time without
  the monitor's indexed reader), and the indexed reader with its decoder alone (the floor of
  ``analyze`` without the detector).

Feeding, the detector's share of the live node's work: the recording's blocks decoded once, then
judged by :class:`gear_monitor.detection.pipeline.StreamMonitor` (operating point given, baseline
learned first) in three ways, thread CPU per block, best of ``--repeats``: each block fed at once
(the baseline of the ratios), blocks held until one can complete a window
(``hold_until_verdict``, the node's way: every verdict with the same block) and the offline
batches of ``analyze``.

Live. A ``sim`` process and a ``monitor`` process (defaults, so the default stream) run for
``--node-seconds`` after a warm-up long enough for the monitor to learn its baseline; their CPU
time (``/proc/<pid>/stat``) over that interval is given as a share of one core, with, in the same
run, a bare subscriber that only receives and deserializes the blocks (what any rclpy subscriber
to the stream pays). ``ROS_DOMAIN_ID`` is taken from the environment (default 44), discovery is
limited to this machine.

    python benchmarks/bench_monitor.py                  # 2 minutes recorded, 20 s live
    python benchmarks/bench_monitor.py --minutes 5 --node-seconds 60
    python benchmarks/bench_monitor.py --skip-live      # offline and feeding parts only
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_dashboard import cpu_seconds
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message

from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.pipeline import StreamMonitor
from gear_monitor.messages.status import reported_operating_point
from gear_monitor.offline.analysis import BATCH_SAMPLES, analyze_recording
from gear_vibration_sim.bag.indexed import recorded_messages
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.block_msg import msg_to_block
from gear_vibration_sim.messages.run_writer import write_mcap
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ

BLOCKS = "/vibration/block"
RATE = DEFAULT_SAMPLE_RATE_HZ
#: Warm-up of the live part: start-up, the first status (1 s), 10 settling and 400 baseline
#: revolutions at 2400 rpm (10.25 s), with margin.
WARM_UP_S = 15.0

BARE_SUBSCRIBER = r"""
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile
from sensor_msgs.msg import PointCloud2
rclpy.init()
node = rclpy.create_node("bench_bare_subscriber")
node.create_subscription(PointCloud2, "vibration/block", lambda msg: None, QoSProfile(depth=100))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    rclpy.try_shutdown()
"""


def recording(workdir: Path, minutes: float) -> Path:
    """The benchmark recording, written on the first call."""
    path = workdir / f"healthy_{minutes:g}min_{RATE:g}Hz.mcap"      # a recording of an older default is not reused
    if not path.exists():
        started = time.perf_counter()
        partial = path.with_suffix(".partial")
        write_mcap(StreamingEngine(load_gear_pair(), seed=1), round(minutes * 60 * RATE), partial,
                   overwrite=True)
        partial.rename(path)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.0f} MB) in "
              f"{time.perf_counter() - started:.1f} s", file=sys.stderr)
    return path


def best_of(repeats: int, run) -> tuple[float, float]:
    """Least wall and CPU time (s) of ``repeats`` calls of ``run``."""
    walls, cpus = [], []
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        run()
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
    return min(walls), min(cpus)


def plain_decode(path: Path) -> None:
    with BagReader(path) as reader:
        for message in reader.messages([BLOCKS]):
            msg_to_block(message.message)


def indexed_decode(path: Path) -> None:
    for _, payload in recorded_messages(path, [BLOCKS]):
        decode_block(payload)


def offline(path: Path, minutes: float, repeats: int) -> dict:
    per_hour = 60.0 / minutes
    windows = []

    def analyze() -> None:
        windows.append(len(analyze_recording(path).windows))

    results = {}
    for name, run in (("analyze", analyze),
                      ("plain reader + rclpy decode", lambda: plain_decode(path)),
                      ("indexed reader + decode", lambda: indexed_decode(path))):
        wall, cpu = best_of(repeats, run)
        results[name] = {"wall_s_per_hour": wall * per_hour, "cpu_s_per_hour": cpu * per_hour}
    results["analyze"]["windows"] = windows[-1]
    return results


def feeding(path: Path, repeats: int) -> dict:
    """Detector CPU per block, three ways of feeding it (see the module docstring)."""
    blocks, point = [], None
    for topic, payload in recorded_messages(path, [BLOCKS, "/diagnostics"]):
        if topic == BLOCKS:
            blocks.append(decode_block(payload))
        elif point is None:
            point = reported_operating_point(deserialize_message(payload, DiagnosticArray),
                                             blocks[0].frame_id if blocks else "gearbox")
    learner = StreamMonitor(DetectorConfig(), operating_point=point)
    learned = 0
    while learner.detector.baseline is None:
        learner.on_block(blocks[learned])
        learned += 1
    judged = blocks[learned:]
    ways = {"each block at once": {}, "held until a window": {"hold_until_verdict": True},
            "offline batches": {"batch_samples": BATCH_SAMPLES}}
    results = {}
    for name, options in ways.items():
        best = float("inf")
        for _ in range(repeats):
            monitor = StreamMonitor(DetectorConfig(), learner.detector.baseline,
                                    operating_point=point, **options)
            started = time.thread_time()
            windows = sum(len(monitor.on_block(block).results) for block in judged)
            windows += len(monitor.finish().results)
            best = min(best, time.thread_time() - started)
        results[name] = {"us_per_block": 1e6 * best / len(judged), "windows": windows}
    first = results["each block at once"]["us_per_block"]
    for result in results.values():
        result["ratio"] = result["us_per_block"] / first
    return {"blocks": len(judged), "ways": results}


def live(seconds: float) -> dict:
    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "44"),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    namespace = ["--ros-args", "-r", "__ns:=/bench_monitor"]
    log = tempfile.TemporaryFile()
    processes = {
        "sim": subprocess.Popen([sys.executable, "-m", "gear_vibration_sim.cli.run", *namespace,
                                 "-p", "seed:=1"], env=env, stderr=subprocess.DEVNULL),
        "monitor": subprocess.Popen([sys.executable, "-m", "gear_monitor.nodes.monitor_node",
                                     *namespace], env=env, stderr=log),
        "bare subscriber": subprocess.Popen([sys.executable, "-c", BARE_SUBSCRIBER, *namespace],
                                            env=env, stderr=subprocess.DEVNULL),
    }
    try:
        time.sleep(WARM_UP_S)
        start = {name: cpu_seconds(p.pid) for name, p in processes.items()}
        wall = time.monotonic()
        time.sleep(seconds)
        elapsed = time.monotonic() - wall
        used = {name: cpu_seconds(p.pid) - start[name] for name, p in processes.items()}
    finally:
        for process in processes.values():
            process.send_signal(signal.SIGINT)
        for process in processes.values():
            process.wait(20)
    log.seek(0)
    monitor_log = log.read().decode(errors="replace")
    return {"seconds": elapsed,
            "cpu_percent_of_one_core": {name: 100.0 * cpu / elapsed for name, cpu in used.items()},
            "baseline_learned": "baseline learned" in monitor_log,
            "stream_events": monitor_log.count("windows start again"),
            "exit_codes": {name: p.returncode for name, p in processes.items()}}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=2.0, help="recording length (default 2)")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs, best kept (default 3)")
    parser.add_argument("--node-seconds", type=float, default=20.0,
                        help="live measurement interval after the warm-up (default 20)")
    parser.add_argument("--workdir", type=Path,
                        default=Path(tempfile.gettempdir()) / "gear_monitor_bench",
                        help="where the recording is kept between runs")
    parser.add_argument("--skip-live", action="store_true", help="offline part only")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    path = recording(args.workdir, args.minutes)
    report = {"minutes": args.minutes,
              "offline": offline(path, args.minutes, args.repeats),
              "feeding": feeding(path, args.repeats)}
    if not args.skip_live:
        report["live"] = live(args.node_seconds)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f"offline, {args.minutes:g} min of {RATE / 1000:g} kHz recording (best of {args.repeats}), "
          f"scaled to one hour:")
    for name, result in report["offline"].items():
        print(f"  {name:<28} {result['wall_s_per_hour']:6.1f} s wall  "
              f"{result['cpu_s_per_hour']:6.1f} s CPU")
    feeding_report = report["feeding"]
    print(f"feeding the detector, {feeding_report['blocks']} blocks after the baseline, thread "
          f"CPU per block (best of {args.repeats}), ratio to each block at once:")
    for name, result in feeding_report["ways"].items():
        print(f"  {name:<28} {result['us_per_block']:6.0f} us  {result['ratio']:5.2f}  "
              f"({result['windows']} windows)")
    if "live" in report:
        result = report["live"]
        print(f"live, default stream ({RATE / 1000:g} kHz, 50 ms blocks), {result['seconds']:.0f} s after "
              f"{WARM_UP_S:g} s warm-up (baseline learned: {result['baseline_learned']}, "
              f"stream events: {result['stream_events']}), CPU share of one core:")
        for name, percent in result["cpu_percent_of_one_core"].items():
            print(f"  {name:<28} {percent:6.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
