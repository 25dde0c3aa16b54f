"""Does the recorder keep up with the full default stream, and how well does replay keep time?

Each gearbox is a publisher process (this file, ``publish`` mode) sending what the simulator
sends by default: 25.6 kHz x 18 float64 channels in 50 ms PointCloud2 blocks (20 messages/s of
184 kB) and the seven per-revolution level topics at 2400 rpm (Vector3Stamped, 40 Hz), all reliable
with 1 s of history.
For one and for four gearboxes (namespaces ``/bench_gb<i>``) the recorder
(``python -m gear_monitor.cli.main record``) records them; the run prints messages published versus
recorded, the recorder's CPU share (process CPU time / wall time while the publishers publish)
and the file's bytes per simulated second. The one-gearbox file is then replayed into a listener
process (``listen`` mode), and achieved inter-message times are compared with the recorded ones.

Baseline, same run: the raw :class:`~gear_vibration_sim.mcap_io.BagWriter` writing the same
serialized stream in-process, as CPU seconds per simulated second (what the recorder cannot do
with less), next to the recorder's CPU share.

Usage::

    python benchmarks/bench_recorder.py [--duration 10] [--gearboxes 1 4]

Use a ROS domain nobody else uses (``ROS_DOMAIN_ID``; discovery is limited to this machine).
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
import zlib
from pathlib import Path

import numpy as np

from gear_vibration_sim.messages.topics import BLOCK_TOPIC as BLOCK_NAME
from gear_vibration_sim.messages.topics import LEVEL_TOPICS
from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    samples_per_block,
)

BLOCK_SAMPLES = samples_per_block(DEFAULT_SAMPLE_RATE_HZ)
CHANNELS = 18
BLOCK_RATE_HZ = 1.0 / DEFAULT_BLOCK_DURATION_S
#: One level message per topic and revolution at the default speed (a multiple of the block rate).
LEVEL_RATE_HZ = DEFAULT_SPEED_RPM / 60.0
LEVEL_TYPES = {topic: "geometry_msgs/msg/Vector3Stamped" for topic in LEVEL_TOPICS}
BLOCK_TOPIC = (BLOCK_NAME, "sensor_msgs/msg/PointCloud2")
_PUBLISHING = "PUBLISHING"
_RESULT = "RESULT "
_NS = 1_000_000_000


def topics_of(namespace: str) -> dict[str, str]:
    """Absolute topic -> type of one gearbox."""
    relative = dict([BLOCK_TOPIC], **LEVEL_TYPES)
    return {f"{namespace}/{name}": type_name for name, type_name in relative.items()}


def stream_messages(seed: int, variants: int = 8):
    """Block messages (several, and different per ``seed``, so that zstd meets no repeated block
    within a 1 MiB chunk) and one message of each level topic, as the publisher sends them."""
    from geometry_msgs.msg import Vector3Stamped

    from gear_vibration_sim.messages.block_msg import block_to_msg
    from gear_vibration_sim.numerics.channels import CHANNEL_NAMES

    rng = np.random.default_rng(seed)
    t = np.arange(BLOCK_SAMPLES * variants).reshape(variants, BLOCK_SAMPLES, 1) / DEFAULT_SAMPLE_RATE_HZ
    # Mesh-frequency tones plus sensor noise: what a simulated accelerometer looks like.
    tables = (np.sin(2 * np.pi * 1000 * t * np.arange(1, CHANNELS + 1) / 6)
              + 1e-3 * rng.normal(size=(variants, BLOCK_SAMPLES, CHANNELS)))
    blocks = [block_to_msg(table, 0, "bench", channel_names=CHANNEL_NAMES[:CHANNELS])
              for table in tables]
    levels = {name: Vector3Stamped() for name in LEVEL_TYPES}
    return blocks, levels


# --- processes -----------------------------------------------------------------------------------

def _publish(namespace: str, duration_s: float) -> int:
    """Wait for the recorder's subscriptions, publish the stream, print counts and CPU share."""
    import rclpy
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import PointCloud2

    rclpy.init()
    node = rclpy.create_node("bench_publisher", namespace=namespace)
    blocks, levels = stream_messages(zlib.crc32(namespace.encode()))
    # Histories of 1 s, as the simulator's publishers keep (its BURST_S).
    block_publisher = node.create_publisher(PointCloud2, BLOCK_TOPIC[0],
                                            QoSProfile(depth=round(BLOCK_RATE_HZ)))
    level_publishers = {name: node.create_publisher(type(msg), name,
                                                        QoSProfile(depth=round(LEVEL_RATE_HZ)))
                            for name, msg in levels.items()}
    publishers = [block_publisher, *level_publishers.values()]
    deadline = time.monotonic() + 30.0
    while not all(p.get_subscription_count() for p in publishers):
        if time.monotonic() > deadline:
            print("no recorder", file=sys.stderr)
            return 3
        time.sleep(0.02)
    time.sleep(0.3)
    print(_PUBLISHING, flush=True)
    ticks_per_block = round(LEVEL_RATE_HZ / BLOCK_RATE_HZ)
    ticks = round(duration_s * LEVEL_RATE_HZ)
    cpu0, start = time.process_time(), time.monotonic()
    for tick in range(ticks):
        delay = start + tick / LEVEL_RATE_HZ - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        stamp_sec, stamp_ns = divmod(round(tick * _NS / LEVEL_RATE_HZ), _NS)
        for name, msg in levels.items():
            msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_sec, stamp_ns
            level_publishers[name].publish(msg)
        if tick % ticks_per_block == 0:
            block = blocks[tick // ticks_per_block % len(blocks)]
            block.header.stamp.sec, block.header.stamp.nanosec = stamp_sec, stamp_ns
            block_publisher.publish(block)
    wall = time.monotonic() - start
    cpu = time.process_time() - cpu0
    time.sleep(1.0)  # reliable deliveries still in flight
    sent = {f"{node.get_namespace()}/{BLOCK_TOPIC[0]}": -(-ticks // ticks_per_block)}
    sent.update({f"{node.get_namespace()}/{name}": ticks for name in levels})
    print(_RESULT + json.dumps({"sent": sent, "cpu_share": cpu / wall, "wall_s": wall}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _listen(specs: list[str], idle_s: float) -> int:
    """Note the monotonic receive time of every message until ``idle_s`` without one."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions

    from gear_vibration_sim.bag.schema import message_class

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_listener")
    received: dict[str, list[int]] = {}
    for spec in specs:
        name, type_name = spec.split("=", 1)
        times = received[name] = []
        node.create_subscription(message_class(type_name), name,
                                 lambda _, times=times: times.append(time.monotonic_ns()),
                                 QoSProfile(depth=1000), raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print(_PUBLISHING, flush=True)
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        last = max((t[-1] for t in received.values() if t), default=None)
        if last is not None and time.monotonic_ns() - last > idle_s * _NS:
            break
    print(_RESULT + json.dumps(received), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _child(*args: str, stdout=subprocess.PIPE) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1",
               ROS_AUTOMATIC_DISCOVERY_RANGE=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                            "LOCALHOST"))
    return subprocess.Popen([sys.executable, *args], env=env, stdout=stdout,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)


def _wait_line(process: subprocess.Popen, prefix: str) -> str:
    for line in process.stdout:
        if line.startswith(prefix):
            return line[len(prefix):]
    raise RuntimeError(f"{process.args} ended without {prefix!r}: {process.stderr.read()}")


def _peak_rss_mb(pid: int) -> float:
    """Peak resident memory of a live process (VmHWM), MB."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a live process, from /proc (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


# --- measurements --------------------------------------------------------------------------------

def bench_recording(gearboxes: int, duration_s: float, directory: Path,
                    recorder_options: list[str]) -> dict:
    """Record ``gearboxes`` publishers for ``duration_s``; counts, CPU share, bytes/s."""
    from gear_vibration_sim.bag.reader import BagReader

    path = directory / f"bench_{gearboxes}.mcap"
    topics = {}
    for i in range(gearboxes):
        topics.update(topics_of(f"/bench_gb{i}"))
    recorder = _child("-m", "gear_monitor.cli.main", "record", "-o", str(path), "--topics", *topics,
                      *recorder_options, stdout=subprocess.DEVNULL)
    publishers = [_child(__file__, "publish", f"/bench_gb{i}", str(duration_s))
                  for i in range(gearboxes)]
    try:
        for publisher in publishers:
            _wait_line(publisher, _PUBLISHING)
        cpu0, wall0 = _cpu_seconds(recorder.pid), time.monotonic()
        results = [json.loads(_wait_line(p, _RESULT)) for p in publishers]
        cpu1, wall1 = _cpu_seconds(recorder.pid), time.monotonic()
        peak_rss_mb = _peak_rss_mb(recorder.pid)
        for publisher in publishers:
            publisher.wait(30)
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder.wait(30)
    if recorder.returncode != 0:
        raise RuntimeError(f"recorder failed: {recorder.stderr.read()}")
    sent = {name: n for result in results for name, n in result["sent"].items()}
    with BagReader(path) as reader:
        recorded = {name: info.message_count for name, info in reader.topics.items()}
        span_s = reader.duration_ns / _NS
    # The recorder's CPU from the first publisher's start to the last one's end (the 1 s pause
    # after publishing is inside: it costs the recorder nearly nothing).
    return {"gearboxes": gearboxes, "path": path, "sent": sum(sent.values()),
            "recorded": sum(recorded.get(name, 0) for name in sent),
            "lost_by_topic": {name: n - recorded.get(name, 0) for name, n in sent.items()
                              if n != recorded.get(name, 0)},
            "recorder_cpu_share": (cpu1 - cpu0) / (wall1 - wall0),
            "publisher_cpu_share": [round(r["cpu_share"], 2) for r in results],
            "bytes_per_s": path.stat().st_size / span_s, "peak_rss_mb": peak_rss_mb}


def bench_writer_baseline(duration_s: float, directory: Path) -> dict:
    """CPU seconds the bare BagWriter needs per simulated second of one gearbox's stream."""
    from rclpy.serialization import serialize_message

    from gear_vibration_sim.bag.writer import BagWriter

    blocks, levels = stream_messages(0)
    block_bytes = [serialize_message(block) for block in blocks]
    level_bytes = {f"/g/{name}": serialize_message(msg) for name, msg in levels.items()}
    ticks = round(duration_s * LEVEL_RATE_HZ)
    ticks_per_block = round(LEVEL_RATE_HZ / BLOCK_RATE_HZ)
    cpu0 = time.process_time()
    with BagWriter(directory / "baseline.mcap") as bag:
        bag.add_topic(f"/g/{BLOCK_TOPIC[0]}", BLOCK_TOPIC[1])
        for name in level_bytes:
            bag.add_topic(name, LEVEL_TYPES[name[3:]])
        for tick in range(ticks):
            t = round(tick * _NS / LEVEL_RATE_HZ)
            for name, data in level_bytes.items():
                bag.write(name, data, t)
            if tick % ticks_per_block == 0:
                bag.write(f"/g/{BLOCK_TOPIC[0]}",
                          block_bytes[tick // ticks_per_block % len(block_bytes)], t)
    cpu = time.process_time() - cpu0
    messages = ticks * len(level_bytes) + -(-ticks // ticks_per_block)
    return {"cpu_s_per_sim_s": cpu / duration_s, "us_per_message": 1e6 * cpu / messages,
            "bytes_per_s": (directory / "baseline.mcap").stat().st_size / duration_s}


def bench_replay(path: Path) -> dict:
    """Replay a one-gearbox recording into a listener; achieved vs recorded intervals."""
    from gear_vibration_sim.bag.reader import BagReader

    with BagReader(path) as reader:
        topics = {name: info.type_name for name, info in reader.topics.items()}
        log_times = {name: [] for name in topics}
        for message in reader.messages(deserialize=False):
            log_times[message.topic].append(message.log_time_ns)
    listener = _child(__file__, "listen", *[f"{n}={t}" for n, t in topics.items()])
    _wait_line(listener, _PUBLISHING)
    player = _child("-m", "gear_monitor.cli.main", "replay", str(path), "--wait-for-subscribers", "1",
                    "--delay", "0.2", stdout=subprocess.DEVNULL)
    try:
        received = json.loads(_wait_line(listener, _RESULT))
    finally:
        player.wait(60)
        listener.wait(30)
    rows = {}
    for label, names in ((f"block ({BLOCK_RATE_HZ:g} Hz)", [n for n in topics if n.endswith(BLOCK_TOPIC[0])]),
                         (f"levels ({LEVEL_RATE_HZ:g} Hz)",
                          [n for n in topics if "/dashboard/levels/" in n])):
        errors, missing = [], 0
        for name in names:
            got, want = np.array(received[name]), np.array(log_times[name])
            missing += len(want) - len(got)
            if len(got) == len(want) and len(got) > 1:
                errors.append(np.diff(got) - np.diff(want))
        errors = np.abs(np.concatenate(errors)) / 1e6 if errors else np.array([np.nan])
        rows[label] = {"missing": missing, **{f"p{q}": np.percentile(errors, q)
                                              for q in (50, 90, 99)}, "max": errors.max()}
    return {"rows": rows, "player_status": player.returncode}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="mode")
    publish = sub.add_parser("publish")
    publish.add_argument("namespace")
    publish.add_argument("duration_s", type=float)
    listen = sub.add_parser("listen")
    listen.add_argument("topics", nargs="+")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per run")
    parser.add_argument("--gearboxes", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--queue-depth", type=int, help="the recorder's --queue-depth")
    args = parser.parse_args(argv)
    if args.mode == "publish":
        return _publish(args.namespace, args.duration_s)
    if args.mode == "listen":
        return _listen(args.topics, idle_s=1.5)

    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as tmp:
        directory = Path(tmp)
        baseline = bench_writer_baseline(args.duration, directory)
        print(f"baseline BagWriter in-process: {baseline['cpu_s_per_sim_s']:.3f} CPU s per "
              f"simulated s of one gearbox ({baseline['us_per_message']:.1f} us/message, "
              f"{baseline['bytes_per_s'] / 1e6:.2f} MB per simulated s)")
        print(f"\n{'gearboxes':>9} {'sent':>8} {'recorded':>9} {'lost':>6} {'recorder CPU':>13} "
              f"{'publishers CPU':>15} {'MB/sim s':>9} {'recorder RSS':>13}")
        runs = []
        for gearboxes in args.gearboxes:
            run = bench_recording(gearboxes, args.duration, directory,
                                  [] if args.queue_depth is None
                                  else ["--queue-depth", str(args.queue_depth)])
            runs.append(run)
            print(f"{gearboxes:>9} {run['sent']:>8} {run['recorded']:>9} "
                  f"{run['sent'] - run['recorded']:>6} {100 * run['recorder_cpu_share']:>12.0f}% "
                  f"{str(run['publisher_cpu_share']):>15} {run['bytes_per_s'] / 1e6:>9.2f} "
                  f"{run['peak_rss_mb']:>10.0f} MB")
            if run["lost_by_topic"]:
                print(f"          lost by topic: {run['lost_by_topic']}")
        one = next((run for run in runs if run["gearboxes"] == 1), None)
        if one is not None:
            replay = bench_replay(one["path"])
            print(f"\nreplay of the 1-gearbox file (exit {replay['player_status']}): |achieved - "
                  f"recorded| inter-message time per topic, ms")
            print(f"{'stream':>18} {'missing':>8} {'p50':>7} {'p90':>7} {'p99':>7} {'max':>7}")
            for label, row in replay["rows"].items():
                print(f"{label:>18} {row['missing']:>8} {row['p50']:>7.3f} {row['p90']:>7.3f} "
                      f"{row['p99']:>7.3f} {row['max']:>7.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
