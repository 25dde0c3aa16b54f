"""The crack monitor across operating points, on the simulator (StreamingEngine, no ROS).

Healthy variability (speed a little off the baseline's, load within tolerance, steps and
excursions) must not raise WARN or ERROR; a crack must still be found off the baseline's speed.
The channel is the mesh deflection delta at 51.2 kHz (the output the simulator moves to); at
20 kHz the acceleration channels still alias (see docs/monitor.md).
"""

from __future__ import annotations

import dataclasses

import pytest

from gear_monitor.detection.alarms import AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import CrackDetector, DetectorConfig
from gear_monitor.detection.indicators import RegularComponents
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    samples_per_block,
)

SAMPLE_RATE_HZ = 51_200.0  # explicit, not the default: see the module docstring
BLOCK = samples_per_block(SAMPLE_RATE_HZ)
CHANNEL = "mesh_deflection_m"
CONFIG = DetectorConfig(channel=CHANNEL, points_per_revolution=1024)
SPEED_RPM, TORQUE_NM = DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM
#: Torques 3 % and 30 % off the baseline's: inside and outside its 10 % load tolerance.
TORQUE_NEAR_NM, TORQUE_FAR_NM = 1.03 * TORQUE_NM, 1.3 * TORQUE_NM
CRACK_ANGLE_DEG = 50.0


class Run:
    """One simulated run into one detector; the declared operating point may lag the engine's."""

    def __init__(self, engine: StreamingEngine, detector: CrackDetector):
        self.engine, self.detector = engine, detector
        self.results, self.transitions = [], []
        self.declared = OperatingPoint(engine.speed_rpm, engine.torque_Nm)

    def advance(self, seconds: float, declare: bool = True) -> None:
        """Run ``seconds``; ``declare`` = report the engine's operating point (else keep the
        last declared one, as a monitor does between two 1 Hz statuses)."""
        if declare:
            self.declared = OperatingPoint(self.engine.speed_rpm, self.engine.torque_Nm)
        for _ in range(int(round(seconds * SAMPLE_RATE_HZ / BLOCK))):
            block = self.engine.advance(BLOCK)
            output = self.detector.feed(
                block.column("time_s"), block.column("pinion_angle_rad"), block.column(CHANNEL),
                operating_point=self.declared, sample_index=block.column("sample_index"))
            self.results += output.results
            self.transitions += [e for e in output.events if isinstance(e, AlarmTransition)]

    def alarms(self) -> list[AlarmTransition]:
        return [t for t in self.transitions if t.level.is_alarm]


@pytest.fixture(scope="module")
def healthy_engine(paper_pair):
    """Engine whose noise floor every run shares (one sensor)."""
    return StreamingEngine(paper_pair, sample_rate_hz=SAMPLE_RATE_HZ, seed=1)


@pytest.fixture(scope="module")
def baseline(healthy_engine):
    """Learned by the detector from 10 s of healthy running at the default speed and torque."""
    run = Run(healthy_engine, CrackDetector(CONFIG))
    run.advance(10.6)
    assert run.detector.baseline is not None
    assert run.detector.baseline.operating_point == OperatingPoint(SPEED_RPM, TORQUE_NM)
    return run.detector.baseline


def new_run(pair, baseline, noise_reference, *, seed, speed_rpm=SPEED_RPM, torque_Nm=TORQUE_NM,
            config=CONFIG):
    engine = StreamingEngine(pair, sample_rate_hz=SAMPLE_RATE_HZ, seed=seed,
                             noise_reference=noise_reference, speed_rpm=speed_rpm,
                             torque_Nm=torque_Nm)
    return Run(engine, CrackDetector(config, baseline))


@pytest.mark.parametrize("speed_rpm", [2400.0, 2401.0, 2404.0, 2424.0])
def test_healthy_run_near_the_baseline_speed_raises_nothing(paper_pair, baseline,
                                                            healthy_engine, speed_rpm):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=7,
                  speed_rpm=speed_rpm)
    run.advance(5.0)
    assert len(run.results) >= 30
    assert run.alarms() == []
    assert all(r.level is AlarmLevel.OK for r in run.results)
    assert max(r.score for r in run.results) < CONFIG.alarm.k_warn


def test_torque_within_tolerance_raises_nothing(paper_pair, baseline, healthy_engine):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=8, torque_Nm=TORQUE_NEAR_NM)
    run.advance(5.0)
    assert run.alarms() == [] and all(r.level is AlarmLevel.OK for r in run.results)


def test_torque_step_is_not_applicable_from_the_window_it_touches(paper_pair, baseline,
                                                                  healthy_engine):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=9)
    run.advance(2.0)
    step_s = run.engine.time
    run.engine.set_torque(TORQUE_FAR_NM)
    run.advance(1.0, declare=False)  # the simulator's status reports the new torque 1 s later
    run.advance(2.0)
    assert run.alarms() == []
    before = [r for r in run.results if r.end_time_s < step_s]
    touching = [r for r in run.results if r.end_time_s >= step_s]
    assert before and all(r.level is AlarmLevel.OK for r in before)
    # From the data (regular amplitude of the window's halves, then of the window), before the
    # declared torque changes.
    assert all(r.level is AlarmLevel.NOT_APPLICABLE for r in touching)


@pytest.mark.parametrize("excursion_rpm", [2401.0, 2460.0])
def test_speed_excursion_and_back_returns_to_ok(paper_pair, baseline, healthy_engine,
                                                excursion_rpm):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=10)
    run.advance(1.5)
    run.engine.set_speed(excursion_rpm)
    run.advance(1.0)
    run.engine.set_speed(SPEED_RPM)
    back_s = run.engine.time
    run.advance(3.0)
    assert run.alarms() == []
    assert run.results[-1].level is AlarmLevel.OK and run.detector.level is AlarmLevel.OK
    # Windows spanning a speed step are transients, not judged (a step of 1 rpm is below the
    # steadiness tolerance and judged like any other window).
    spanning = [r for r in run.results if r.start_time_s < back_s < r.end_time_s]
    if abs(excursion_rpm - SPEED_RPM) > CONFIG.alarm.steady_speed_fraction * SPEED_RPM:
        assert spanning and all(r.level is AlarmLevel.NOT_APPLICABLE for r in spanning)
    settled = [r for r in run.results if r.start_time_s > back_s]
    assert settled and all(r.level is AlarmLevel.OK for r in settled)


def test_start_at_another_speed_then_at_the_baseline_speed(paper_pair, baseline, healthy_engine):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=11,
                  speed_rpm=3000.0)
    run.advance(1.5)
    run.engine.set_speed(SPEED_RPM)
    run.advance(3.0)
    assert run.alarms() == []
    assert run.results[0].level is AlarmLevel.NOT_APPLICABLE
    assert run.results[-1].level is AlarmLevel.OK


@pytest.mark.parametrize("declared_rpm", [2300.0, SPEED_RPM])
def test_unseen_operating_point_is_not_applicable(paper_pair, baseline, healthy_engine,
                                                  declared_rpm):
    """2300 rpm, declared or only measured (declared 2400), is outside the baseline's 3 %."""
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=12,
                  speed_rpm=2300.0)
    run.declared = OperatingPoint(declared_rpm, TORQUE_NM)
    run.advance(3.0, declare=False)
    assert run.results and all(r.level is AlarmLevel.NOT_APPLICABLE for r in run.results)
    assert [t.level for t in run.transitions] == [AlarmLevel.NOT_APPLICABLE]


def test_unseen_load_is_not_applicable_even_if_declared_as_the_baseline(paper_pair, baseline,
                                                                        healthy_engine):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=13, torque_Nm=TORQUE_FAR_NM)
    run.declared = OperatingPoint(SPEED_RPM, TORQUE_NM)
    run.advance(3.0, declare=False)
    assert run.results and all(r.level is AlarmLevel.NOT_APPLICABLE for r in run.results)
    assert "regular amplitude" in run.transitions[0].reason


@pytest.mark.parametrize("depth_mm, within_s", [(1.0, 5.0), (2.0, 1.0)])
def test_crack_is_found_off_the_baseline_speed(paper_pair, baseline, healthy_engine, depth_mm,
                                               within_s):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=14,
                  speed_rpm=2410.0)
    run.advance(1.0)
    assert run.alarms() == []
    onset_s = run.engine.time
    run.engine.set_crack(RootCrack.from_mm_deg(depth_mm, CRACK_ANGLE_DEG))
    run.advance(within_s)
    errors = [t for t in run.alarms() if t.level is AlarmLevel.ERROR]
    assert errors and errors[0].time_s - onset_s <= within_s


def test_alarm_clears_when_the_evidence_is_healthy_again(paper_pair, baseline, healthy_engine):
    run = new_run(paper_pair, baseline, healthy_engine.noise_reference, seed=15)
    run.advance(1.0)
    run.engine.set_crack(RootCrack.from_mm_deg(1.5, CRACK_ANGLE_DEG))
    run.advance(1.0)
    assert run.detector.level is AlarmLevel.ERROR
    run.engine.set_crack(None)
    run.advance(2.0)
    assert run.detector.level is AlarmLevel.OK
    assert [t.level for t in run.transitions] == [AlarmLevel.ERROR, AlarmLevel.OK]


def test_another_gear_pair_detects_a_crack_and_stays_quiet_off_speed(paper_pair):
    """23/37 teeth instead of 25/30: mesh order 23 in the regular components."""
    pair = dataclasses.replace(paper_pair, pinion=dataclasses.replace(paper_pair.pinion, teeth=23),
                               gear=dataclasses.replace(paper_pair.gear, teeth=37))
    config = DetectorConfig(channel=CHANNEL, points_per_revolution=1024,
                            components=RegularComponents(mesh_order=23, mesh_sidebands=1))
    learner = Run(StreamingEngine(pair, sample_rate_hz=SAMPLE_RATE_HZ, seed=1),
                  CrackDetector(config))
    learner.advance(10.6)
    reference = learner.detector.baseline
    healthy = new_run(pair, reference, learner.engine.noise_reference, seed=2, speed_rpm=2424.0,
                      config=config)
    healthy.advance(3.0)
    assert healthy.alarms() == [] and all(r.level is AlarmLevel.OK for r in healthy.results)
    cracked = new_run(pair, reference, learner.engine.noise_reference, seed=3, speed_rpm=2410.0,
                      config=config)
    cracked.engine.set_crack(RootCrack.from_mm_deg(2.0, CRACK_ANGLE_DEG))
    cracked.advance(1.0)
    assert any(t.level is AlarmLevel.ERROR for t in cracked.alarms())
