"""The healthy tail of the monitor's z-scores: long healthy streams, their extreme windows and false WARNs.

For each seed of ``--seeds``, a healthy gearbox at the defaults, as ``gear-sim run`` simulates
gearbox ``k`` of a fleet with ``-p seed:=0`` (seed ``k``, 5 % noise, 2400 rpm, 0.62 N m, no
crack), is simulated for ``--duration-s`` and fed as the node feeds it (its 50 ms blocks,
encoded and decoded as on the wire, held until one can complete a window) through the
monitor's own pipeline
(:class:`gear_monitor.detection.pipeline.StreamMonitor`, which learns its baseline from the first
revolutions of the stream, as ``gear-monitor monitor`` does). No recording is written.

Printed: per seed, the windows judged, the highest score (the largest one-sided z-score of the
monitored indicators), its window's end in stream time and the indicators over ``k_warn``, and
every alarm transition; over all seeds, per indicator (one-sided, in the direction a crack moves
it), the windows with ``z >= 4`` and ``>= 5``, what a Gaussian indicator would give (the windows
overlap, so this is an order of magnitude, not an expectation of independent events), the
largest ``z``, and the long-run standard deviation over the baseline's spread (median, lowest
and highest over the seeds: how well 400 revolutions estimate the spread); then the excursions
(runs of consecutive windows with a score ``>= k_warn``), those at least ``raise_windows`` long
(a WARN), and the false WARNs per gearbox-hour of judged stream.

    python benchmarks/healthy_tail.py --seeds 6 --duration-s 1430    # gearbox6 of bench_fleet.py
    python benchmarks/healthy_tail.py --seeds $(seq 1 24) --duration-s 1800
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from gear_monitor.detection.alarms import AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.indicators import INDICATOR_DIRECTIONS, INDICATOR_NAMES
from gear_monitor.detection.pipeline import StreamMonitor
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.topics import BLOCK_TOPIC, MessageBuilder
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    samples_per_block,
)
from gear_vibration_sim.units import NS_PER_S

OPERATING_POINT = OperatingPoint(DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM)
Z_LEVELS = (4.0, 5.0)


def gaussian_tail(z: float) -> float:
    """P(Z >= z) of a standard normal Z."""
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def excursions(over: np.ndarray) -> list[int]:
    """Lengths of the runs of consecutive ``True`` in ``over``."""
    edges = np.diff(np.concatenate(([0], over.astype(np.int8), [0])))
    return (np.flatnonzero(edges < 0) - np.flatnonzero(edges > 0)).tolist()


def run_seed(pair, seed: int, duration_s: float, start_stamp_ns: int, config: DetectorConfig):
    """Stream one healthy gearbox through the monitor's pipeline.

    Returns
    -------
    z, values : ndarray, shape (W, 9)
        One-sided z-scores and indicator values of the judged windows.
    ends_s : ndarray, shape (W,)
        Window ends, stream time (s since sample 0).
    transitions : list of AlarmTransition
    baseline : Baseline
    """
    engine = StreamingEngine(pair, seed=seed)  # the node's defaults: speed, torque, noise
    builder = MessageBuilder.for_engine(engine, f"gearbox{seed}", start_stamp_ns)
    monitor = StreamMonitor(config, operating_point=OPERATING_POINT, hold_until_verdict=True)
    block_samples = samples_per_block(engine.sample_rate)
    total = round(duration_s * engine.sample_rate)
    directions = np.array(INDICATOR_DIRECTIONS, dtype=float)
    z, values, ends, transitions = [], [], [], []
    while engine.samples_emitted < total:
        block = engine.advance(min(block_samples, total - engine.samples_emitted))
        for topic, data, _ in builder.build(block, levels=False):
            if topic != BLOCK_TOPIC:
                continue
            update = monitor.on_block(decode_block(data))
            transitions += [e for e in update.events if isinstance(e, AlarmTransition)]
            for result in update.results:
                if result.level is AlarmLevel.NOT_APPLICABLE:
                    continue
                z.append(directions * list(result.z_scores.as_dict().values()))
                values.append(list(result.indicators.as_dict().values()))
                ends.append(result.end_time_s - start_stamp_ns / NS_PER_S)
    return (np.array(z).reshape(-1, len(INDICATOR_NAMES)),
            np.array(values).reshape(-1, len(INDICATOR_NAMES)), np.array(ends), transitions,
            monitor.detector.baseline)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[2, 4, 6, 8])
    parser.add_argument("--duration-s", type=float, default=1800.0)
    parser.add_argument("--start-stamp-s", type=float, default=1.8e9,
                        help="ROS time of sample 0 (a live stream's times are ~1.8e9 s)")
    args = parser.parse_args()
    pair = load_gear_pair(None)
    config = DetectorConfig()
    monitored = [INDICATOR_NAMES.index(name) for name in config.alarm.indicators]
    start_stamp_ns = round(args.start_stamp_s * NS_PER_S)
    all_z, spread_ratios, runs, warns, judged_s = [], [], [], 0, 0.0
    print("seed  windows  max_score  at_s      over_k_warn                 transitions")
    for seed in args.seeds:
        started = time.perf_counter()
        z, values, ends, transitions, baseline = run_seed(pair, seed, args.duration_s,
                                                          start_stamp_ns, config)
        score = z[:, monitored].max(axis=1)
        worst = int(np.argmax(score))
        over = [INDICATOR_NAMES[i] for i in monitored if z[worst, i] >= config.alarm.k_warn]
        events = ", ".join(f"{(t.time_s - start_stamp_ns / NS_PER_S):.3f} s {t.level.value}"
                           f" ({'+'.join(t.fired)})" for t in transitions)
        print(f"{seed:4d}  {len(z):7d}  {score[worst]:9.2f}  {ends[worst]:8.3f}  "
              f"{','.join(over) or '-':26s}  {events or '-'}  [{time.perf_counter() - started:.0f} s]",
              flush=True)
        all_z.append(z)
        runs += excursions(score >= config.alarm.k_warn)
        spread_ratios.append(values.std(axis=0, ddof=1) / baseline.indicator_spread)
        warns += sum(t.level.is_alarm and not t.previous.is_alarm for t in transitions)
        judged_s += len(z) * config.hop_revolutions * 60.0 / DEFAULT_SPEED_RPM
    z = np.concatenate(all_z)
    ratios = np.array(spread_ratios)
    print(f"\n{len(z)} judged windows of {len(args.seeds)} seeds (one every "
          f"{config.hop_revolutions} revolutions, {config.window_revolutions} per window)")
    print("indicator     monitored  " + "  ".join(f"z>={k:g} (Gaussian)" for k in Z_LEVELS)
          + "   max_z  std/spread (lowest-highest)")
    for i, name in enumerate(INDICATOR_NAMES):
        counts = "  ".join(f"{np.sum(z[:, i] >= k):6d} ({len(z) * gaussian_tail(k):7.3f})"
                           for k in Z_LEVELS)
        print(f"{name:12s}  {'yes' if i in monitored else 'no ':9s}  {counts}   "
              f"{z[:, i].max():5.2f}  {np.median(ratios[:, i]):10.2f} "
              f"({ratios[:, i].min():.2f}-{ratios[:, i].max():.2f})")
    hours = judged_s / 3600.0
    long_runs = sum(run >= config.alarm.raise_windows for run in runs)
    print(f"\nexcursions of the score >= {config.alarm.k_warn:g}: {len(runs)} "
          f"({len(runs) / hours:.2f} per gearbox-hour), {long_runs} of them "
          f">= {config.alarm.raise_windows} windows long; lengths {sorted(runs)}")
    print(f"false WARN or ERROR: {warns} in {hours:.2f} gearbox-hours judged "
          f"({warns / hours:.2f} per gearbox-hour)")


if __name__ == "__main__":
    main()
