"""Small labelled recordings for the scoring tests, written as ``gear-sim simulate --out`` does."""

from __future__ import annotations

from pathlib import Path

from gear_vibration_sim.messages.run_writer import McapRunWriter
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_SAMPLE_RATE_HZ,
    samples_per_block,
)

BLOCK = samples_per_block(DEFAULT_SAMPLE_RATE_HZ)
BLOCKS_PER_S = round(1.0 / DEFAULT_BLOCK_DURATION_S)


def write_suite(directory: Path, pair, suite: dict[str, tuple[float, int, dict[int, float]]],
                frame_id: str = "gb") -> Path:
    """One recording per ``name: (seconds, seed, {block index: crack depth in mm from it on})``,
    cracks at 50 deg."""
    for name, (seconds, seed, changes) in suite.items():
        engine = StreamingEngine(pair, seed=seed)
        with McapRunWriter(directory / name, engine, frame_id=frame_id) as writer:
            for k in range(round(seconds * BLOCKS_PER_S)):
                if k in changes:
                    engine.set_crack(RootCrack.from_mm_deg(changes[k], 50.0))
                writer.write_block(engine.advance(BLOCK))
    return directory
