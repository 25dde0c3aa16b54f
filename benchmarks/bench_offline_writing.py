"""Benchmark: ``gear-sim simulate --out`` writing against simulating, whole process and in process.

1. Whole process, best of ``--repeats`` (and the slowest, for the spread): ``gear-sim simulate
   --duration-s D --seed 1 --json`` without and with ``--out FILE.mcap`` (wall time of the
   process, start-up and imports included, and its real-time factor D / wall), and from the
   best ``--out`` run's report the time spent simulating (``simulate_s``) and writing
   (``write_s``), in turn, and their ratio.
2. In process, the same blocks written two ways, each timed on the thread's CPU clock and on
   the wall clock: the writer of today (``McapRunWriter``: blocks and level messages
   encoded in batches, ``BagWriter.write_batch``, chunks uncompressed) and the former path as the baseline
   (each message built by rclpy, ``serialize_message``, and added one by one to the reference
   ``mcap.writer.Writer`` with zstd), against advancing the engine for those blocks.

    python benchmarks/bench_offline_writing.py [--duration-s 60] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIM = ("-m", "gear_vibration_sim.cli.main", "simulate")


def run_process(duration_s: float, out: Path | None) -> tuple[float, dict]:
    """Wall time and JSON report of one ``gear-sim simulate`` process."""
    arguments = [sys.executable, *SIM, "--duration-s", str(duration_s), "--seed", "1", "--json"]
    if out is not None:
        arguments += ["--out", str(out), "--overwrite"]
    start = time.perf_counter()
    done = subprocess.run(arguments, check=True, capture_output=True, text=True)
    return time.perf_counter() - start, json.loads(done.stdout)


def former_writer(path: Path, engine, blocks) -> None:
    """The writing path before this benchmark existed: rclpy messages, one ``add_message`` each,
    zstd (the reference writer's default)."""
    from mcap.writer import CompressionType, Writer
    from rclpy.serialization import serialize_message

    from gear_vibration_sim.bag.schema import message_type_name, ros2msg_schema
    from gear_vibration_sim.messages.block_msg import block_to_msg
    from gear_vibration_sim.messages.topics import BLOCK_TOPIC, MessageBuilder, topic_layout

    builder = MessageBuilder.for_engine(engine, "gearbox", 0)
    with open(path, "wb") as stream:
        writer = Writer(stream, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="baseline")
        channels = {}
        for spec in topic_layout(engine.sample_rate, len(blocks[0])):
            name = message_type_name(spec.msg_type)
            schema = writer.register_schema(name, "ros2msg", ros2msg_schema(name).encode())
            channels[spec.name] = writer.register_channel(spec.name, "cdr", schema)
        for block in blocks:
            for topic, data, stamp in builder.build(block):
                if topic == BLOCK_TOPIC:      # as rclpy built and serialized it then
                    data = serialize_message(block_to_msg(block.columns, stamp, "gearbox"))
                writer.add_message(channels[topic], stamp, data, stamp)
        writer.finish()


def timed(function, *arguments) -> tuple[float, float]:
    """(thread CPU s, wall s) of one call."""
    cpu, wall = time.thread_time(), time.perf_counter()
    function(*arguments)
    return time.thread_time() - cpu, time.perf_counter() - wall


def in_process(duration_s: float, directory: Path) -> list[tuple[str, float, float]]:
    from gear_vibration_sim.messages.run_writer import McapRunWriter
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.numerics.engine import StreamingEngine

    pair = load_gear_pair()
    StreamingEngine(pair, seed=1).advance(1280)          # compile / load the kernels first
    engine = StreamingEngine(pair, seed=1)
    blocks = []
    simulate = timed(lambda: blocks.extend(engine.advance(1280)
                                           for _ in range(round(duration_s * 20))))

    def today() -> None:
        with McapRunWriter(directory / "today.mcap", StreamingEngine(pair, seed=1),
                           overwrite=True) as writer:
            for block in blocks:
                writer.write_block(block)

    rows = [("simulate (engine.advance)", *simulate), ("write, today", *timed(today)),
            ("write, former (baseline)", *timed(former_writer, directory / "former.mcap",
                                                StreamingEngine(pair, seed=1), blocks))]
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=60.0, metavar="S",
                        help="simulated seconds (default 60)")
    parser.add_argument("--repeats", type=int, default=3, metavar="N",
                        help="whole-process runs per case, the best kept (default 3)")
    options = parser.parse_args()
    duration = options.duration_s
    with tempfile.TemporaryDirectory(prefix="bench_offline_writing_") as name:
        directory = Path(name)
        run_process(0.1, None)                           # numba cache warm
        engine_runs = sorted((run_process(duration, None) for _ in range(options.repeats)),
                             key=lambda run: run[0])
        out_runs = sorted((run_process(duration, directory / "run.mcap")
                           for _ in range(options.repeats)), key=lambda run: run[0])
        engine_only, with_out = engine_runs[0], out_runs[0]
        size_mb = (directory / "run.mcap").stat().st_size / 1e6
        rows = in_process(duration, directory)
        former_mb = (directory / "former.mcap").stat().st_size / 1e6
        today_mb = (directory / "today.mcap").stat().st_size / 1e6
    print(f"gear-sim simulate --duration-s {duration:g}, whole process, best of {options.repeats} "
          "(slowest in brackets):")
    print(f"  without --out: {engine_only[0]:6.2f} s wall [{engine_runs[-1][0]:.2f}], "
          f"{duration / engine_only[0]:5.1f}x real time (simulating {engine_only[1]['wall_s']:.2f} s)")
    report = with_out[1]
    print(f"  with --out:    {with_out[0]:6.2f} s wall [{out_runs[-1][0]:.2f}], "
          f"{duration / with_out[0]:5.1f}x real time; {size_mb:.1f} MB")
    print(f"    simulating {report['simulate_s']:.2f} s, writing {report['write_s']:.2f} s: "
          f"writing / simulating = {report['write_s'] / report['simulate_s']:.2f}; the process "
          f"{with_out[0] - engine_only[0]:+.2f} s longer than without --out")
    print(f"in process, {duration:g} s of blocks (thread CPU s / wall s):")
    simulate_cpu = rows[0][1]
    for label, cpu, wall in rows:
        print(f"  {label:28s} {cpu:6.2f} / {wall:6.2f}   {cpu / simulate_cpu:5.2f}x simulating (CPU)")
    from gear_vibration_sim.bag.format import CHUNK_COMPRESSION
    print(f"  today vs former: {rows[2][1] / rows[1][1]:.1f}x less CPU; files {today_mb:.1f} MB "
          f"({CHUNK_COMPRESSION or 'uncompressed'}) vs {former_mb:.1f} MB (zstd)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
