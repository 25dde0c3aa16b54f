"""The paper's Fig. 13 under every normalisation a reader could have used: does any give its
shape, all indicators but Min falling from grade 1 to grade 3 and rising from 3 to 4?

Grades 0-4 as in ``gear_monitor.offline.fig13`` (depth series 0.5-2.0 mm at 50 deg, angle series
20-50 deg at 1.0 mm); indicators Max, Min, Peak, RMS, Variance (``compute_indicators``). Signals:

* ``SA residual``: synchronous average (40 revolutions, default 25.6 kHz output, noise off)
  minus the healthy one, as ``gear-monitor fig13``;
* ``SA residual / healthy RMS``: the same divided by the RMS of the healthy average (one
  constant per channel, printed to show that it cannot change a shape);
* ``SA residual / own RMS``: divided by the RMS of the condition's own average;
* ``raw signal``: the condition's time signal itself, two revolutions of the raw response
  (internal rate, no output filter, after the 10 ms start-up transient; the paper's "runs two
  revolutions"), noise off;
* ``time residual``: that time signal minus the healthy one, sample by sample, noise off;
* ``time residual, 5 % noise``: the same with the default measurement noise on both runs
  (different seeds), so grade 0 is the noise floor.

Each for the mesh deflection delta and the pinion acceleration along the line of action.
Arrows: the change from grade 0 to 1, 1 to 2, 2 to 3, 3 to 4 (``=`` within 1e-9 relative).

    python benchmarks/fig13_normalisations.py
"""

from __future__ import annotations

import math

import numpy as np

from gear_monitor.detection.indicators import compute_indicators
from gear_monitor.offline.fig13 import (
    ANGLE_SERIES_DEG,
    DEPTH_SERIES_MM,
    PAPER_INDICATORS,
    synchronous_average,
)
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_INTERNAL_RATE_HZ, DEFAULT_NOISE_STD, DEFAULT_SPEED_RPM
from gear_vibration_sim.numerics.simulate import DEFAULT_TRANSIENT_S

CHANNELS = ("mesh_deflection_m", "pinion_y_acc_m_s2")
REVOLUTIONS = 40
#: Fall from grade 1 to 3, rise from 3 to 4 (the paper's Fig. 13, all indicators but Min).
PAPER_SHAPE = "↓↓↑"


def series():
    """(name, [crack of grade 0 .. 4])."""
    return [("depth", [None] + [RootCrack.from_mm_deg(q, 50.0) for q in DEPTH_SERIES_MM]),
            ("angle", [None] + [RootCrack.from_mm_deg(1.0, a) for a in ANGLE_SERIES_DEG])]


def time_signal(pair, crack, channel, noise_std, seed):
    """Two revolutions of the raw response after the start-up transient."""
    engine = StreamingEngine(pair, crack=crack, noise_std=noise_std, seed=seed,
                             sample_rate_hz=DEFAULT_INTERNAL_RATE_HZ)
    skip = math.ceil(DEFAULT_TRANSIENT_S * engine.sample_rate)
    revolutions = round(2 * 60.0 / DEFAULT_SPEED_RPM * engine.sample_rate)
    return engine.advance(skip + revolutions).column(channel)[skip:]


def arrows(values) -> str:
    out = []
    for a, b in zip(values, values[1:]):
        scale = max(abs(a), abs(b), 1e-300)
        out.append("=" if abs(b - a) <= 1e-9 * scale else ("↑" if b > a else "↓"))
    return "".join(out)


def main() -> None:
    pair = load_gear_pair()
    cracks = {None: None}
    for _, grades in series():
        for crack in grades[1:]:
            cracks[(crack.depth_mm, crack.angle_deg)] = crack

    def key(crack):
        return None if crack is None else (crack.depth_mm, crack.angle_deg)

    shaped = [name for name in PAPER_INDICATORS if name != "min_value"]
    print(f"paper's shape: {PAPER_SHAPE} over grades 1-4 for {', '.join(shaped)}")
    print("| channel | signal | series | " + " | ".join(PAPER_INDICATORS)
          + " | paper's shape (all but Min) |")
    print("|---" * (len(PAPER_INDICATORS) + 4) + "|")
    matches = 0
    for channel in CHANNELS:
        average = {k: synchronous_average(pair, c, channel, REVOLUTIONS, 0.0, seed=2)
                   for k, c in cracks.items()}
        healthy_average = synchronous_average(pair, None, channel, REVOLUTIONS, 0.0, seed=1)
        healthy_rms = float(np.sqrt(np.mean(healthy_average ** 2)))
        raw = {k: time_signal(pair, c, channel, 0.0, seed=2) for k, c in cracks.items()}
        noisy = {k: time_signal(pair, c, channel, DEFAULT_NOISE_STD, seed=2) for k, c in cracks.items()}
        noisy_healthy = time_signal(pair, None, channel, DEFAULT_NOISE_STD, seed=1)
        signals = {
            "SA residual": lambda k: average[k] - healthy_average,
            "SA residual / healthy RMS": lambda k: (average[k] - healthy_average) / healthy_rms,
            "SA residual / own RMS":
                lambda k: (average[k] - healthy_average) / np.sqrt(np.mean(average[k] ** 2)),
            "raw signal": lambda k: raw[k],
            "time residual": lambda k: raw[k] - raw[None],
            "time residual, 5 % noise": lambda k: noisy[k] - noisy_healthy,
        }
        for signal, make in signals.items():
            for name, grades in series():
                values = [compute_indicators(make(key(c))).as_dict() for c in grades]
                shapes = {i: arrows([v[i] for v in values]) for i in PAPER_INDICATORS}
                paper = all(shapes[i][1:] == PAPER_SHAPE for i in shaped)
                matches += paper
                print(f"| {channel} | {signal} | {name} | " + " | ".join(shapes[i] for i in PAPER_INDICATORS)
                      + f" | {'yes' if paper else 'no'} |")
    print(f"\nrows with the paper's shape: {matches}")


if __name__ == "__main__":
    main()
