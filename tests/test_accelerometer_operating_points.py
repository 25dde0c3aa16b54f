"""The review's rows on the default accelerometer channel at the default output rate.

The review measured them on ``pinion_y_acc_m_s2`` at the default output, against a baseline at
exactly 2400 rpm, a speed at which the simulator's internal grid locks to the mesh: 2401 rpm
raised ERROR after 0.77 s, 0.70 N m after 0.78 s. ``tests/test_operating_points.py`` runs the
same rows on delta at 51.2 kHz; these are the accelerometer's, through the band-limited jumps of
the kernel and the monitor's alias-free band (the fixes of 9ea9f14 already passed the steady
rows; the wandering run below is the one the alias-free band decides).
"""

from __future__ import annotations

import dataclasses

import pytest

from gear_monitor.detection.alarms import AlarmTransition
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import CrackDetector, DetectorConfig
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    samples_per_block,
)
from gear_vibration_sim.numerics.operating import OperatingProfile

CONFIG = DetectorConfig()                       # the defaults: pinion_y_acc_m_s2
BLOCKS_PER_S = round(1.0 / DEFAULT_BLOCK_DURATION_S)


def run(engine: StreamingEngine, detector: CrackDetector, seconds: float) -> list[AlarmTransition]:
    block_size = samples_per_block(engine.sample_rate)
    point = OperatingPoint(engine.speed_rpm, engine.torque_Nm)
    alarms = []
    for _ in range(round(seconds * BLOCKS_PER_S)):
        block = engine.advance(block_size)
        output = detector.feed(block.column("time_s"), block.column("pinion_angle_rad"),
                               block.column(CONFIG.channel), operating_point=point,
                               sample_index=block.column("sample_index"))
        alarms += [e for e in output.events if isinstance(e, AlarmTransition) and e.level.is_alarm]
    return alarms


@pytest.fixture(scope="module")
def sensor(paper_pair):
    """The baseline learned at exactly the default 2400 rpm (grid-locked) and torque, and the
    noise floor every run shares (one accelerometer)."""
    engine = StreamingEngine(paper_pair, seed=1)
    detector = CrackDetector(CONFIG)
    run(engine, detector, 10.6)
    assert detector.baseline is not None
    return detector.baseline, engine.noise_reference


@pytest.mark.parametrize("speed_rpm, torque_Nm", [
    (DEFAULT_SPEED_RPM + 1.0, DEFAULT_TORQUE_NM), (DEFAULT_SPEED_RPM + 4.0, DEFAULT_TORQUE_NM),
    (DEFAULT_SPEED_RPM + 24.0, DEFAULT_TORQUE_NM), (DEFAULT_SPEED_RPM, 1.03 * DEFAULT_TORQUE_NM),
    (DEFAULT_SPEED_RPM, DEFAULT_TORQUE_NM)])
def test_healthy_runs_near_the_baseline_raise_nothing(paper_pair, sensor, speed_rpm, torque_Nm):
    baseline, noise = sensor
    detector = CrackDetector(CONFIG, baseline)
    engine = StreamingEngine(paper_pair, speed_rpm=speed_rpm, torque_Nm=torque_Nm, seed=7,
                             noise_reference=noise)
    assert run(engine, detector, 6.0) == []


def test_a_1_mm_crack_off_the_baseline_speed_is_an_error_within_5_s(paper_pair, sensor):
    baseline, noise = sensor
    detector = CrackDetector(CONFIG, baseline)
    engine = StreamingEngine(paper_pair, speed_rpm=DEFAULT_SPEED_RPM + 10.0, seed=8,
                             noise_reference=noise)
    assert run(engine, detector, 1.0) == []
    engine.set_crack(RootCrack.from_mm_deg(1.0, 50.0))
    onset_s = engine.time
    alarms = run(engine, detector, 5.0)
    errors = [a for a in alarms if a.level.value == "error"]
    assert errors and errors[0].time_s - onset_s <= 5.0


@pytest.mark.parametrize("band_fraction, alarms_expected", [(CONFIG.band_fraction, False), (0.5, True)])
def test_a_wandering_healthy_run_raises_nothing_in_the_alias_free_band(paper_pair, band_fraction,
                                                                      alarms_expected):
    """Speed wandering +-0.5 % about the baseline's: quiet when the monitor keeps to the
    alias-free band; analysed up to the Nyquist frequency, the folded transition-band content
    (its level slides along the filter's slope with the speed) raises alarms (the control)."""
    config = dataclasses.replace(CONFIG, band_fraction=band_fraction)
    engine = StreamingEngine(paper_pair, seed=3)
    detector = CrackDetector(config)
    run(engine, detector, 10.6)
    wandering = StreamingEngine(paper_pair, seed=4, noise_reference=engine.noise_reference,
                                profile=OperatingProfile(speed_wander_fraction=0.005, speed_wander_time_s=1.0))
    assert bool(run(wandering, detector, 20.0)) is alarms_expected
