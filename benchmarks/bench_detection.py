"""Detection quality of the crack monitor over simulated runs (offline, faster than real time).

For the default channel (pinion y acceleration) and for the mesh deflection delta, at three noise
levels (1 %, 5 %, 20 % of each channel's healthy RMS), with the monitor's default parameters:

* a baseline is learned from a healthy run (the detector's own start-up learning);
* grades 1-4 (crack depth 0.5, 1.0, 1.5, 2.0 mm at 50 deg, the paper's depth series): after 1 s of
  healthy running the crack appears; the delay from onset to the first WARN (or worse) and to
  the first ERROR is recorded, over ``--trials`` runs with different noise seeds; a run that has
  not alarmed ``--horizon-s`` after onset counts as missed;
* false alarms: ``--healthy-minutes`` of healthy running against the same baseline.

    python benchmarks/bench_detection.py                # the README table (a few minutes)
    python benchmarks/bench_detection.py --quick        # smoke run
"""

from __future__ import annotations

import argparse
import statistics
import time

from gear_monitor.detection.alarms import AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import CrackDetector, DetectorConfig
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM

GRADES = {1: 0.5, 2: 1.0, 3: 1.5, 4: 2.0}
CRACK_ANGLE_DEG = 50.0
CHANNELS = ("pinion_y_acc_m_s2", "mesh_deflection_m")
NOISE_LEVELS = (0.01, 0.05, 0.20)
BLOCK = 1000
OPERATING_POINT = OperatingPoint(DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM)


def feed(detector: CrackDetector, engine: StreamingEngine, seconds: float) -> list[AlarmTransition]:
    """Run ``engine`` for ``seconds`` into ``detector``; return the alarm transitions."""
    transitions = []
    channel = detector.config.channel
    for _ in range(int(round(seconds * engine.sample_rate / BLOCK))):
        block = engine.advance(BLOCK)
        output = detector.feed(block.column("time_s"), block.column("pinion_angle_rad"), block.column(channel),
                               operating_point=OPERATING_POINT, sample_index=block.column("sample_index"))
        transitions += [e for e in output.events if isinstance(e, AlarmTransition)]
    return transitions


def learn_baseline(pair, config: DetectorConfig, noise: float, seed: int):
    engine = StreamingEngine(pair, noise_std=noise, seed=seed)
    detector = CrackDetector(config)
    revolution_s = 60.0 / DEFAULT_SPEED_RPM
    feed(detector, engine, (config.settle_revolutions + config.baseline_revolutions + 2) * revolution_s)
    if detector.baseline is None:
        raise RuntimeError("baseline not learned")
    return detector.baseline


def delays(pair, config, baseline, noise, depth_mm, seed, horizon_s):
    engine = StreamingEngine(pair, noise_std=noise, seed=seed)
    detector = CrackDetector(config, baseline=baseline)
    early = feed(detector, engine, 1.0)
    engine.set_crack(RootCrack.from_mm_deg(depth_mm, CRACK_ANGLE_DEG))
    onset = engine.time
    transitions = feed(detector, engine, horizon_s)
    warn = next((t.time_s - onset for t in transitions if t.level.is_alarm), None)
    error = next((t.time_s - onset for t in transitions if t.level is AlarmLevel.ERROR), None)
    return warn, error, len(early)


def false_alarms(pair, config, baseline, noise, minutes, seed):
    engine = StreamingEngine(pair, noise_std=noise, seed=seed)
    detector = CrackDetector(config, baseline=baseline)
    transitions = feed(detector, engine, 60.0 * minutes)
    return sum(1 for t in transitions if t.level.is_alarm)


def fmt(values, trials):
    hits = [v for v in values if v is not None]
    if not hits:
        return f"0/{trials}", "—"
    return f"{len(hits)}/{trials}", f"{statistics.median(hits):.2f} s" + (
        f" (max {max(hits):.2f})" if len(hits) > 1 else "")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3)
    parser.add_argument("--horizon-s", type=float, default=5.0)
    parser.add_argument("--healthy-minutes", type=float, default=10.0)
    parser.add_argument("--quick", action="store_true", help="1 trial, 1 healthy minute, 5 % noise only")
    args = parser.parse_args()
    noise_levels = (0.05,) if args.quick else NOISE_LEVELS
    trials = 1 if args.quick else args.trials
    minutes = 1.0 if args.quick else args.healthy_minutes
    pair = load_gear_pair()
    start = time.perf_counter()
    print(f"crack at 50 deg, onset after 1 s of healthy running, {trials} trial(s) per cell, "
          f"horizon {args.horizon_s:g} s; delays are medians over the detected trials")
    print("| channel | noise | grade (depth) | detected (WARN) | delay to WARN | detected (ERROR) | delay to ERROR |")
    print("|---|---|---|---|---|---|---|")
    healthy_rows = []
    for channel in CHANNELS:
        config = DetectorConfig(channel=channel)
        for noise in noise_levels:
            baseline = learn_baseline(pair, config, noise, seed=1)
            for grade, depth in GRADES.items():
                runs = [delays(pair, config, baseline, noise, depth, seed=100 + trial, horizon_s=args.horizon_s)
                        for trial in range(trials)]
                warn_p, warn_d = fmt([r[0] for r in runs], trials)
                error_p, error_d = fmt([r[1] for r in runs], trials)
                print(f"| {channel} | {100 * noise:g} % | {grade} ({depth:g} mm) | {warn_p} | {warn_d} | "
                      f"{error_p} | {error_d} |", flush=True)
            healthy_rows.append((channel, noise, false_alarms(pair, config, baseline, noise, minutes, seed=999)))
    print(f"\nfalse alarms in {minutes:g} simulated minutes of a healthy gearbox (same baselines)")
    print("| channel | noise | false alarms |")
    print("|---|---|---|")
    for channel, noise, count in healthy_rows:
        print(f"| {channel} | {100 * noise:g} % | {count} |")
    print(f"\nwall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
