"""Operating conditions: speed wander and jitter, torque band, speed ramps (engine and profile)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX, MEASURED_CHANNELS
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_TORQUE_NM
from gear_vibration_sim.numerics.operating import DEMO_PROFILE, UPDATE_INTERVAL_S, OperatingProfile

QUIET = dict(noise_std=0.0, noise_reference=np.zeros(len(MEASURED_CHANNELS)))
#: Wide enough to see in 2 s; correlation times short enough to wander within the run.
PROFILE = OperatingProfile(speed_wander_fraction=0.02, speed_wander_time_s=0.2, speed_jitter_fraction=0.002,
                           speed_jitter_time_s=0.02, torque_band_fraction=0.1, torque_time_s=0.2)


def _run(pair, cuts, seed=5, profile=PROFILE, **options):
    engine = StreamingEngine(pair, seed=seed, profile=profile, **QUIET, **options)
    return np.concatenate([engine.advance(n).columns for n in cuts]), engine


def _speed_rpm(columns, rate):
    """Speed between samples from the pinion angle (which wraps at 2 pi)."""
    step = np.mod(np.diff(columns[:, CHANNEL_INDEX["pinion_angle_rad"]]), 2 * math.pi)
    return step * rate * 30.0 / math.pi


def test_speed_wanders_within_its_band_with_a_continuous_mesh_phase(paper_pair):
    columns, engine = _run(paper_pair, [40_000])
    rpm = _speed_rpm(columns, engine.sample_rate)
    band = PROFILE.speed_band_fraction * 2400.0
    assert rpm.min() >= 2400.0 - band and rpm.max() <= 2400.0 + band
    assert rpm.max() - rpm.min() > 0.5 * band                    # it does wander
    # Continuous phase: from sample to sample the angle advances by the speed of the moment,
    # which changes between two updates by no more than five deviations of the processes'
    # increments (sqrt(2 dt / tau) of their half widths).
    increment = sum(f * math.sqrt(2 * UPDATE_INTERVAL_S / tau) for f, tau in (
        (PROFILE.speed_wander_fraction, PROFILE.speed_wander_time_s),
        (PROFILE.speed_jitter_fraction, PROFILE.speed_jitter_time_s)))
    assert np.max(np.abs(np.diff(rpm))) < 5 * increment * 2400.0
    # The mesh stiffness follows the integrated angle: one entry per mesh period passed.
    stiffness = columns[:, CHANNEL_INDEX["mesh_stiffness_N_m"]]
    entries = np.count_nonzero(np.diff(stiffness) > 0.3 * stiffness.mean())
    meshes = np.sum(rpm) / engine.sample_rate / 60.0 * engine.dynamics.pinion_teeth
    assert abs(entries - meshes) <= 1


def test_torque_stays_within_its_band(paper_pair):
    engine = StreamingEngine(paper_pair, seed=2, profile=PROFILE, **QUIET)
    torques = []
    for _ in range(200):
        engine.advance(100)
        torques.append(engine.torque_now_Nm)
    torques = np.array(torques)
    assert np.all(np.abs(torques / DEFAULT_TORQUE_NM - 1.0) <= PROFILE.torque_band_fraction)
    assert np.ptp(torques) > 0.05 * DEFAULT_TORQUE_NM


def test_profile_is_deterministic_with_the_seed_and_the_same_however_the_run_is_cut(paper_pair):
    whole, _ = _run(paper_pair, [30_000])
    cut, _ = _run(paper_pair, [1, 4_999, 777, 10_000, 14_223])
    other, _ = _run(paper_pair, [30_000], seed=6)
    assert np.array_equal(whole, cut)
    assert not np.array_equal(whole, other)


def test_default_engine_has_no_variation(paper_pair):
    columns, engine = _run(paper_pair, [4_000], profile=None)
    assert not engine.profile.active
    assert np.allclose(_speed_rpm(columns, engine.sample_rate), 2400.0, rtol=1e-9)


def test_speed_ramp_is_linear_and_reaches_its_target(paper_pair):
    engine = StreamingEngine(paper_pair, **QUIET)
    engine.advance(100)
    engine.set_speed(1200.0, ramp_s=0.2)
    ramp = engine.advance(round(0.25 * engine.sample_rate)).columns
    rpm = _speed_rpm(ramp, engine.sample_rate)
    assert np.all(np.diff(rpm) <= 1e-6) and rpm[-1] == pytest.approx(1200.0, rel=1e-9)
    # Held over each update interval, begun the filter's half length (under 1 ms) ahead.
    third = len(rpm) // 3
    assert rpm[third] == pytest.approx(2400.0 - 1200.0 * third / (0.2 * engine.sample_rate),
                                       abs=1200.0 / 0.2 * (UPDATE_INTERVAL_S + 1e-3))
    assert engine.speed_rpm == 1200.0 and engine.speed_now_rpm == pytest.approx(1200.0)


@pytest.mark.parametrize("field, value", [
    ("speed_wander_fraction", -0.01), ("speed_wander_fraction", 0.5), ("speed_jitter_fraction", float("nan")),
    ("torque_band_fraction", 0.9), ("speed_wander_time_s", 0.0), ("speed_jitter_time_s", 1e4),
    ("torque_time_s", -1.0),
])
def test_bad_profile_values_name_the_parameter(field, value):
    with pytest.raises(ParameterError, match=field):
        OperatingProfile(**{field: value})


def test_bad_ramp_and_profile_type_name_the_parameter(paper_pair):
    engine = StreamingEngine(paper_pair, **QUIET)
    with pytest.raises(ParameterError, match="ramp_s"):
        engine.set_speed(2000.0, ramp_s=-1.0)
    with pytest.raises(ParameterError, match="profile"):
        StreamingEngine(paper_pair, profile={"speed_wander_fraction": 0.01}, **QUIET)


def test_demo_profile_is_within_the_monitors_applicability_limits():
    assert DEMO_PROFILE.active and DEMO_PROFILE.speed_band_fraction < 0.03 and DEMO_PROFILE.torque_band_fraction < 0.1
