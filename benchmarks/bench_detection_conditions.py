"""Detection quality of the crack monitor under realistic operating conditions (offline).

``bench_detection.py`` tests the monitor in a lab: baseline and runs at exactly 2400 rpm and
the default torque. Here the baseline is still learned at 2400 rpm and the default torque (10 s,
the detector's own start-up learning), but every run wanders:

* speed: 2400 rpm +- 0.5 % (two incommensurate slow sines, periods 7.3 s and 2.9 s), set every
  50 ms block;
* healthy schedule, repeated: steady wander; a load step to -3 % and +3 % of the torque (within
  the torque tolerance); a load step to +30 % and back (outside it); a speed ramp to 2480 rpm and
  back over 4 s (outside the speed tolerance at its top); the declared operating point is the
  engine's, reported once a second as the simulator's status does;
* ``--baseline-wander`` learns the baseline under the same wander (a machine never runs at
  exactly one speed; at exactly 2400 rpm the simulator's acceleration carries a synchronous
  pattern that vanishes at any other speed, see docs/monitor.md);
* crack grades 1-4 (0.5, 1.0, 1.5, 2.0 mm at 50 deg) appear after 1 s of wandering healthy
  running; probability of detection within ``--horizon-s`` and delay to the first WARN/ERROR,
  over ``--trials`` seeds.

False alarms are counted per hour of healthy running (WARN or ERROR transitions), with the share
of windows reported "baseline not applicable" (not judged). Channels: the mesh deflection delta
and the pinion y acceleration, at ``--sample-rate-hz`` (default: the simulator's default output
rate).

    python benchmarks/bench_detection_conditions.py            # the docs/monitor.md table
    python benchmarks/bench_detection_conditions.py --quick    # about a minute
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

from gear_monitor.detection.alarms import AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import CrackDetector, DetectorConfig
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ, DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM

GRADES = {1: 0.5, 2: 1.0, 3: 1.5, 4: 2.0}
CRACK_ANGLE_DEG = 50.0
CHANNELS = ("mesh_deflection_m", "pinion_y_acc_m_s2")
SPEED_RPM, TORQUE_NM = DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM
WANDER = 0.005
BLOCK_S = 0.05
STATUS_PERIOD_S = 1.0


def wander_rpm(t: float, phase: float) -> float:
    """Slow speed wander of +- WANDER around SPEED_RPM."""
    return SPEED_RPM * (1.0 + WANDER * (0.6 * math.sin(2 * math.pi * t / 7.3 + phase)
                                        + 0.4 * math.sin(2 * math.pi * t / 2.9 + 2 * phase)))


def healthy_schedule(t: float) -> tuple[float | None, float]:
    """(speed override in rpm or None, torque) at time ``t`` of the 60 s healthy cycle."""
    cycle = t % 60.0
    if 20.0 <= cycle < 25.0:
        return None, 0.97 * TORQUE_NM
    if 25.0 <= cycle < 30.0:
        return None, 1.03 * TORQUE_NM
    if 35.0 <= cycle < 40.0:
        return None, 1.3 * TORQUE_NM
    if 45.0 <= cycle < 49.0:  # ramp up to +80 rpm and back, 2 s each way
        x = cycle - 45.0
        return SPEED_RPM + 40.0 * (x if x < 2.0 else 4.0 - x), TORQUE_NM
    return None, TORQUE_NM


class Run:
    """An engine under a schedule feeding one detector; the declared point lags like a 1 Hz
    status."""

    def __init__(self, engine: StreamingEngine, detector: CrackDetector, schedule, phase: float):
        self.engine, self.detector, self.schedule, self.phase = engine, detector, schedule, phase
        self.block = int(round(BLOCK_S * engine.sample_rate))
        self.declared = OperatingPoint(engine.speed_rpm, engine.torque_Nm)
        self.next_status_s = 0.0
        self.transitions: list[AlarmTransition] = []
        self.windows = self.not_applicable = 0

    def advance(self, seconds: float) -> None:
        channel = self.detector.config.channel
        for _ in range(int(round(seconds / BLOCK_S))):
            t = self.engine.time
            speed, torque = self.schedule(t)
            self.engine.set_speed(wander_rpm(t, self.phase) if speed is None else speed)
            if torque != self.engine.torque_Nm:
                self.engine.set_torque(torque)
            if t >= self.next_status_s:
                self.declared = OperatingPoint(self.engine.speed_rpm, self.engine.torque_Nm)
                self.next_status_s += STATUS_PERIOD_S
            block = self.engine.advance(self.block)
            output = self.detector.feed(block.column("time_s"), block.column("pinion_angle_rad"),
                                        block.column(channel), operating_point=self.declared,
                                        sample_index=block.column("sample_index"))
            self.windows += len(output.results)
            self.not_applicable += sum(r.level is AlarmLevel.NOT_APPLICABLE
                                       for r in output.results)
            self.transitions += [e for e in output.events if isinstance(e, AlarmTransition)]


def learn(pair, config, rate, noise, wander):
    engine = StreamingEngine(pair, sample_rate_hz=rate, noise_std=noise, seed=1)
    detector = CrackDetector(config)
    run = Run(engine, detector, lambda t: (None if wander else SPEED_RPM, TORQUE_NM), 0.0)
    run.advance((config.settle_revolutions + config.baseline_revolutions + 4) * 60.0 / SPEED_RPM)
    if detector.baseline is None:
        raise RuntimeError("baseline not learned")
    return detector.baseline, engine.noise_reference


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--horizon-s", type=float, default=5.0)
    parser.add_argument("--healthy-minutes", type=float, default=10.0)
    parser.add_argument("--noise-std", type=float, default=0.05)
    parser.add_argument("--sample-rate-hz", type=float, default=DEFAULT_SAMPLE_RATE_HZ)
    parser.add_argument("--channel", choices=CHANNELS, action="append",
                        help="channel(s) to run (default: both)")
    parser.add_argument("--baseline-wander", action="store_true",
                        help="learn the baseline under the same speed wander (default: at "
                             "exactly 2400 rpm)")
    parser.add_argument("--quick", action="store_true", help="2 trials, 2 healthy minutes")
    args = parser.parse_args()
    trials = 2 if args.quick else args.trials
    minutes = 2.0 if args.quick else args.healthy_minutes
    channels = tuple(args.channel) if args.channel else CHANNELS
    rate = args.sample_rate_hz
    points = 1 << math.ceil(math.log2(rate * 60.0 / SPEED_RPM))  # >= samples per revolution
    pair = load_gear_pair()
    start = time.perf_counter()
    print(f"baseline {SPEED_RPM:g} rpm / {TORQUE_NM:g} N m{' with wander' if args.baseline_wander else ''}; "
          f"runs wander +- {100 * WANDER:g} % in speed; "
          f"{rate:g} Hz, {points} points/rev, noise {100 * args.noise_std:g} %; crack at "
          f"{CRACK_ANGLE_DEG:g} deg after 1 s, {trials} trials, horizon {args.horizon_s:g} s")
    print("| channel | grade (depth) | detected (WARN+) | delay to WARN+ | detected (ERROR) "
          "| delay to ERROR |")
    print("|---|---|---|---|---|---|")
    healthy_rows = []
    for channel in channels:
        config = DetectorConfig(channel=channel, points_per_revolution=points)
        baseline, reference = learn(pair, config, rate, args.noise_std, args.baseline_wander)
        for grade, depth in GRADES.items():
            warn, error = [], []
            for trial in range(trials):
                engine = StreamingEngine(pair, sample_rate_hz=rate, noise_std=args.noise_std,
                                         seed=100 + trial, noise_reference=reference)
                run = Run(engine, CrackDetector(config, baseline),
                          lambda t: (None, TORQUE_NM), phase=1.7 * trial)
                run.advance(1.0)
                early = len([t for t in run.transitions if t.level.is_alarm])
                onset = engine.time
                engine.set_crack(RootCrack.from_mm_deg(depth, CRACK_ANGLE_DEG))
                run.advance(args.horizon_s)
                alarms = [t for t in run.transitions if t.level.is_alarm and t.time_s >= onset]
                warn.append(None if early or not alarms else alarms[0].time_s - onset)
                first_error = next((t for t in alarms if t.level is AlarmLevel.ERROR), None)
                error.append(None if early or first_error is None
                             else first_error.time_s - onset)
            print(f"| {channel} | {grade} ({depth:g} mm) | {fmt(warn, trials)} | "
                  f"{fmt(error, trials)} |", flush=True)
        engine = StreamingEngine(pair, sample_rate_hz=rate, noise_std=args.noise_std, seed=999,
                                 noise_reference=reference)
        run = Run(engine, CrackDetector(config, baseline), healthy_schedule, phase=0.3)
        run.advance(60.0 * minutes)
        alarms = [t for t in run.transitions if t.level.is_alarm]
        healthy_rows.append((channel, len(alarms), run.not_applicable / max(run.windows, 1),
                             alarms[:3]))
    print(f"\nfalse alarms over {minutes:g} simulated minutes of the healthy schedule "
          "(wander, load steps within and outside tolerance, speed ramps)")
    print("| channel | false alarms | per hour | windows not applicable |")
    print("|---|---|---|---|")
    for channel, count, share, first in healthy_rows:
        print(f"| {channel} | {count} | {60.0 * count / minutes:.1f} | {100 * share:.0f} % |")
        for transition in first:
            print(f"    {transition.message}")
    print(f"\nwall time {time.perf_counter() - start:.0f} s")


def fmt(values, trials):
    hits = [v for v in values if v is not None]
    if not hits:
        return f"0/{trials} | —"
    return f"{len(hits)}/{trials} | {statistics.median(hits):.2f} s (max {max(hits):.2f})"


if __name__ == "__main__":
    main()
