"""Benchmark: ``gear-sim simulate --out`` writing against simulating, whole process and in process.

1. Whole process, best of ``--repeats`` (and the slowest, for the spread): ``gear-sim simulate
   --duration-s D --seed 1 --json [--crack-depth-mm MM]`` without and with ``--out FILE.mcap``
   (wall time of the process, start-up and imports included, its real-time factor D / wall
   and its peak resident memory), and from the
   best ``--out`` run's report the time spent simulating (``simulate_s``) and writing
   (``write_s``), in turn, and their ratio.
2. In process, the same blocks written two ways, each timed on the thread's CPU clock and on
   the wall clock: the writer of today (``McapRunWriter``: blocks and level messages
   encoded in batches, ``BagWriter.write_batch``, chunks uncompressed) and the former path as the baseline
   (each message built by rclpy, ``serialize_message``, and added one by one to the reference
   ``mcap.writer.Writer`` with zstd), against advancing the engine for those blocks.

    python benchmarks/bench_offline_writing.py [--duration-s 60] [--repeats 3] [--crack-depth-mm 0]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIM = ("-m", "gear_vibration_sim.cli.main", "simulate")


def run_process(duration_s: float, out: Path | None, crack_depth_mm: float = 0.0,
                ) -> tuple[float, dict, float]:
    """Wall time, JSON report and peak resident memory (MB) of one ``gear-sim simulate`` process."""
    arguments = [sys.executable, *SIM, "--duration-s", str(duration_s), "--seed", "1", "--json",
                 "--crack-depth-mm", str(crack_depth_mm)]
    if out is not None:
        arguments += ["--out", str(out), "--overwrite"]
    with tempfile.TemporaryFile() as errors:
        start = time.perf_counter()
        process = subprocess.Popen(arguments, stdout=subprocess.PIPE, stderr=errors)
        stdout = process.stdout.read()
        # wait4, not Popen.wait: it gives the child's own resource usage.
        _, status, usage = os.wait4(process.pid, 0)
        wall = time.perf_counter() - start
        process.stdout.close()
        process.returncode = os.waitstatus_to_exitcode(status)
        if process.returncode != 0:
            errors.seek(0)
            raise RuntimeError(f"{' '.join(arguments)}: {errors.read().decode()}")
    return wall, json.loads(stdout), usage.ru_maxrss / 1024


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
    parser.add_argument("--crack-depth-mm", type=float, default=0.0, metavar="MM",
                        help="crack of the whole-process runs (default 0: healthy)")
    options = parser.parse_args()
    duration, crack = options.duration_s, options.crack_depth_mm
    with tempfile.TemporaryDirectory(prefix="bench_offline_writing_") as name:
        directory = Path(name)
        run_process(0.1, None)                           # numba cache warm
        engine_runs = sorted((run_process(duration, None, crack) for _ in range(options.repeats)),
                             key=lambda run: run[0])
        out_runs = sorted((run_process(duration, directory / "run.mcap", crack)
                           for _ in range(options.repeats)), key=lambda run: run[0])
        engine_only, with_out = engine_runs[0], out_runs[0]
        size_mb = (directory / "run.mcap").stat().st_size / 1e6
        rows = in_process(duration, directory)
        former_mb = (directory / "former.mcap").stat().st_size / 1e6
        today_mb = (directory / "today.mcap").stat().st_size / 1e6
    print(f"gear-sim simulate --duration-s {duration:g} --crack-depth-mm {crack:g}, whole process, "
          f"best of {options.repeats} (slowest in brackets; peak resident memory of the process):")
    print(f"  without --out: {engine_only[0]:6.2f} s wall [{engine_runs[-1][0]:.2f}], "
          f"{duration / engine_only[0]:5.1f}x real time (simulating {engine_only[1]['wall_s']:.2f} s); "
          f"{max(run[2] for run in engine_runs):.0f} MB")
    report = with_out[1]
    print(f"  with --out:    {with_out[0]:6.2f} s wall [{out_runs[-1][0]:.2f}], "
          f"{duration / with_out[0]:5.1f}x real time; {max(run[2] for run in out_runs):.0f} MB; "
          f"file {size_mb:.1f} MB")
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
