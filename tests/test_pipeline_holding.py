"""The live monitor holds blocks that cannot complete a window and feeds them with the one that can
(``StreamMonitor(hold_until_verdict=True)``): every verdict and event must come with the same block
as when each block is fed at once, at speeds, block lengths and stream faults off the defaults."""

from __future__ import annotations

import numpy as np
import pytest

from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.pipeline import StreamMonitor
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.sample_block import SampleBlock
from gear_vibration_sim.units import NS_PER_S

CONFIG = DetectorConfig(window_revolutions=10, hop_revolutions=5, baseline_revolutions=60,
                        settle_revolutions=3)
SAMPLE_INDEX = CHANNEL_NAMES.index("sample_index")
TIME = CHANNEL_NAMES.index("time_s")
CHANNEL = CHANNEL_NAMES.index(CONFIG.channel)


def _stream(speed_rpm: float, block_s: float, seconds: float, *, seed: int, crack_at_s: float,
            faults: dict[int, str]):
    """Sample blocks of a simulated run with a 1.5 mm crack from ``crack_at_s``; ``faults`` maps
    a block number to ``"drop"`` (never delivered: a gap), ``"nan"`` (a stretch of NaN in the
    channel), ``"restart"`` (the stream's sample index and time start again)."""
    engine = StreamingEngine(load_gear_pair(), speed_rpm=speed_rpm, seed=seed)
    samples = round(block_s * engine.sample_rate)
    restarted_at = None
    for number in range(round(seconds / block_s)):
        if number * block_s >= crack_at_s:
            engine.set_crack(RootCrack.from_mm_deg(1.5, 50.0))
        table = np.array(engine.advance(samples).columns)
        fault = faults.get(number)
        if fault == "drop":
            continue
        if fault == "nan":
            table[samples // 3: samples // 2, CHANNEL] = np.nan
        if fault == "restart":
            restarted_at = (table[0, SAMPLE_INDEX], table[0, TIME])
        if restarted_at is not None:
            table[:, SAMPLE_INDEX] -= restarted_at[0]
            table[:, TIME] -= restarted_at[1]
        yield SampleBlock(CHANNEL_NAMES, table, round(table[0, TIME] * NS_PER_S), "gb")


def _verdicts(update) -> list[tuple]:
    return ([("window", r.end_time_s, r.level, r.score) for r in update.results]
            + [("event", type(e).__name__, e.time_s) for e in update.events])


@pytest.mark.parametrize("speed_rpm, block_s, faults", [
    (2400.0, 0.05, {}),                                     # the defaults
    (700.0, 0.05, {70: "drop"}),                            # slow: a window every 8 blocks
    (5200.0, 0.1, {31: "nan"}),                             # fast: several revolutions a block
    (1800.0, 0.013, {200: "restart", 260: "drop", 300: "nan"}),   # blocks shorter than a wrap
])
def test_held_blocks_give_every_verdict_with_the_same_block(speed_rpm, block_s, faults):
    revolutions_per_block = speed_rpm / 60.0 * block_s
    seconds = (CONFIG.settle_revolutions + CONFIG.baseline_revolutions + 250) * 60.0 / speed_rpm
    point = OperatingPoint(speed_rpm, 0.62)
    eager = StreamMonitor(CONFIG, operating_point=point)
    holding = StreamMonitor(CONFIG, operating_point=point, hold_until_verdict=True)
    windows = most_held = 0
    for number, block in enumerate(_stream(speed_rpm, block_s, seconds, seed=round(speed_rpm),
                                           crack_at_s=0.7 * seconds, faults=faults)):
        expected, got = _verdicts(eager.on_block(block)), _verdicts(holding.on_block(block))
        assert [v[:3] for v in got] == [v[:3] for v in expected], f"block {number}"
        scores = [[v[3] for v in verdicts if v[0] == "window"] for verdicts in (got, expected)]
        assert scores[0] == pytest.approx(scores[1], rel=1e-9), f"block {number}"
        windows += sum(v[0] == "window" for v in expected)
        most_held = max(most_held, holding.blocks_batched)
        learned, _ = holding.detector.learning_progress
        assert learned <= eager.detector.learning_progress[0] <= (
            learned + CONFIG.hop_revolutions + revolutions_per_block + 1)
    assert windows >= 40
    assert eager.detector.level is holding.detector.level
    assert eager.detector.level.value == "error"
    if revolutions_per_block < CONFIG.hop_revolutions - 1:
        assert most_held >= 2
