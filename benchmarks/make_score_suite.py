"""A small labelled suite for ``gear-monitor score``: healthy runs and runs whose crack appears
part-way, written as ``gear-sim simulate --out`` writes them (ground truth on ``sim/truth``).

Each recording runs ``--seconds`` at the defaults (2400 rpm, 25.6 kHz, noise 0.05); a cracked
one is healthy until ``--onset-s`` (long enough for the monitor's default baseline, 10 revolutions
settling and 400 learned, 10.25 s at 2400 rpm), then cracked at 50 deg with one of the depths
given. Seeds: the healthy runs 1, 2, ...; the cracked ones 101, 102, ...

    python benchmarks/make_score_suite.py /tmp/suite              # 2 healthy, 0.5 1.0 1.5 2.0 mm
    gear-monitor score /tmp/suite
    gear-monitor score /tmp/suite --detector gear_monitor.scoring.detectors:RmsDetector
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gear_vibration_sim.messages.run_writer import McapRunWriter
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_BLOCK_DURATION_S, samples_per_block


def record(path: Path, seconds: float, seed: int, onset_s: float | None = None, depth_mm: float = 0.0) -> None:
    """One recording; the crack is set between the blocks at ``onset_s`` (rounded to a block)."""
    engine = StreamingEngine(load_gear_pair(), seed=seed)
    block = samples_per_block(engine.sample_rate)
    onset_block = None if onset_s is None else round(onset_s / DEFAULT_BLOCK_DURATION_S)
    with McapRunWriter(path, engine, overwrite=True) as writer:
        for k in range(round(seconds / DEFAULT_BLOCK_DURATION_S)):
            if k == onset_block:
                engine.set_crack(RootCrack.from_mm_deg(depth_mm, 50.0))
            writer.write_block(engine.advance(block))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("directory", type=Path)
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--onset-s", type=float, default=11.0)
    parser.add_argument("--healthy", type=int, default=2, help="healthy recordings")
    parser.add_argument("--depths-mm", type=float, nargs="*", default=[0.5, 1.0, 1.5, 2.0])
    args = parser.parse_args()
    args.directory.mkdir(parents=True, exist_ok=True)
    for k in range(args.healthy):
        record(args.directory / f"healthy_{k + 1}.mcap", args.seconds, k + 1)
    for k, depth in enumerate(args.depths_mm):
        record(args.directory / f"crack_{depth:g}mm.mcap", args.seconds, 101 + k, args.onset_s, depth)


if __name__ == "__main__":
    main()
