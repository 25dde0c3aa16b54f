"""6-DOF dynamics and the streaming Newmark engine (paper section 4, eqs. 26-30)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_vibration_sim.errors import GearSimError, ParameterError
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.dynamics import GearDynamics
from gear_vibration_sim.model.stiffness import MeshStiffnessModel
from gear_vibration_sim.numerics import kernel, simulate
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_INTERNAL_RATE_HZ

QUIET = dict(noise_std=0.0, seed=0)


def _peak(pair, crack, duration=0.06, **engine):
    result = simulate.run(StreamingEngine(pair, crack=crack, **QUIET, **engine), duration)
    return result.as_dict()["max_mesh_displacement_m"]


def test_quasi_static_ramp_matches_force_over_stiffness(paper_pair):
    """At a crawl, after a slow torque ramp, delta = F / k_m and F = T / r_bp (no friction)."""
    pair = paper_pair.replace(friction_coefficient=0.0)
    torque = 2.0
    engine = StreamingEngine(pair, speed_rpm=20.0, torque_Nm=0.0, torque_ramp_s=0.2, **QUIET)
    engine.set_torque(torque)
    block = engine.advance(int(0.59 * engine.sample_rate))   # a tooth enters at 0.6 s: stay clear
    tail = slice(int(0.3 * engine.sample_rate), None)
    force_expected = torque / engine.dynamics.r_bp
    delta = block.column("mesh_deflection_m")[tail]
    stiffness = block.column("mesh_stiffness_N_m")[tail]
    # A stiffness jump rings the mesh modes for about a millisecond: leave 2 ms around each out.
    jumps = np.abs(np.diff(stiffness, prepend=stiffness[0])) > 1e6
    near_jump = np.convolve(jumps, np.ones(int(4e-3 * engine.sample_rate)), mode="same") > 0
    assert np.allclose(delta[~near_jump], force_expected / stiffness[~near_jump], rtol=5e-3)
    assert block.column("mesh_force_N")[tail].mean() == pytest.approx(force_expected, rel=2e-3)
    # The bearings carry the mesh force: y_p = -F / k_py.
    assert block.column("pinion_y_m")[tail].mean() == pytest.approx(-force_expected / 6.7e8, rel=5e-3)


def test_response_is_linear_in_torque(paper_pair):
    one = StreamingEngine(paper_pair, torque_Nm=0.5, **QUIET).advance(2000)
    two = StreamingEngine(paper_pair, torque_Nm=1.0, **QUIET).advance(2000)
    for name in ("mesh_deflection_m", "pinion_y_acc_m_s2", "gear_x_m", "mesh_force_N"):
        assert np.allclose(two.column(name), 2.0 * one.column(name), rtol=1e-9, atol=1e-12 * np.abs(two.column(name)).max())


@pytest.mark.parametrize("speed_rpm", [2400.0, 1200.0])
def test_crack_impacts_repeat_at_the_pinion_rotation_period(paper_pair, speed_rpm):
    engine = StreamingEngine(paper_pair, speed_rpm=speed_rpm, crack=RootCrack.from_mm_deg(1.5, 50))
    result = simulate.run(engine, 6 * 60.0 / speed_rpm)
    assert result.impact_period_s() == pytest.approx(60.0 / speed_rpm, rel=0.01)
    healthy = simulate.run(StreamingEngine(paper_pair, speed_rpm=speed_rpm), 0.05)
    assert healthy.impact_period_s() == 0.0


def test_fifty_mesh_events_in_two_revolutions(paper_pair):
    engine = StreamingEngine(paper_pair, **QUIET)
    engine.advance(110)          # start between two mesh events
    block = engine.advance(int(round(0.05 * engine.sample_rate)))     # two revolutions at 2400 rpm
    stiffness = block.column("mesh_stiffness_N_m")
    entries = np.count_nonzero(np.diff(stiffness) > 0.3 * stiffness.mean())
    exits = np.count_nonzero(np.diff(stiffness) < -0.3 * stiffness.mean())
    assert entries == 50 and exits == 50


def test_peak_grows_with_depth_and_angle_depth_dominates(paper_pair):
    # On the model's own response (the integrator's samples, no output filter), as the paper's
    # Newmark solution: the default output's band limit keeps the healthy mesh-event peak within
    # 2 % but lowers the extra peak of the shallowest cracks below it.
    raw = dict(sample_rate_hz=DEFAULT_INTERNAL_RATE_HZ)
    depth = [_peak(paper_pair, RootCrack.from_mm_deg(q, 50), **raw) for q in (0.5, 1.0, 1.5, 2.0)]
    angle = [_peak(paper_pair, RootCrack.from_mm_deg(1.0, a), **raw) for a in (20, 30, 40, 50)]
    healthy = _peak(paper_pair, None, **raw)
    assert healthy == pytest.approx(1.25e-7, rel=0.01)           # the default torque's calibration
    assert _peak(paper_pair, None) == pytest.approx(healthy, rel=0.02)     # at the default output
    assert healthy < depth[0] and np.all(np.diff(depth) > 0)
    assert healthy < angle[0] and np.all(np.diff(angle) > 0)
    assert depth[-1] / depth[0] - 1 > angle[-1] / angle[0] - 1


def test_blocks_of_any_size_give_the_same_samples(paper_pair):
    crack = RootCrack.from_mm_deg(1.0, 40)
    whole = StreamingEngine(paper_pair, crack=crack, seed=3).advance(3001)
    engine = StreamingEngine(paper_pair, crack=crack, seed=3)
    parts = [engine.advance(n) for n in (1, 0, 2, 997, 1000, 1, 1000)]
    assert [p.start_index for p in parts] == [0, 1, 1, 3, 1000, 2000, 2001]
    assert np.array_equal(np.concatenate([p.columns for p in parts]), whole.columns)
    assert np.array_equal(np.concatenate([p.velocities for p in parts]), whole.velocities)


def test_crack_change_takes_effect_at_the_next_block(paper_pair):
    healthy = StreamingEngine(paper_pair, seed=5)
    changed = StreamingEngine(paper_pair, seed=5)
    before = changed.advance(1234)
    assert np.array_equal(before.columns, healthy.advance(1234).columns)
    changed.set_crack(RootCrack.from_mm_deg(2.0, 50))
    revolution = int(round(0.025 * changed.sample_rate))
    after = changed.advance(revolution)
    reference = healthy.advance(revolution)
    delta_after, delta_ref = after.column("mesh_deflection_m"), reference.column("mesh_deflection_m")
    assert after.start_index == 1234
    assert delta_after.max() > 1.15 * delta_ref.max()
    assert np.array_equal(after.column("sample_index"), reference.column("sample_index"))
    # Healing it again brings the healthy peak back within a revolution.
    changed.set_crack(None)
    changed.advance(revolution)
    assert changed.advance(revolution).column("mesh_deflection_m").max() == pytest.approx(
        healthy.advance(2 * revolution).column("mesh_deflection_m")[revolution:].max(), rel=0.05)


def test_speed_and_torque_changes_are_smooth(paper_pair):
    engine = StreamingEngine(paper_pair, **QUIET)
    engine.advance(2000)
    engine.set_torque(1.36)                       # ramped: no ringing beyond the steady peak
    ramp = engine.advance(int(0.05 * engine.sample_rate))
    steady = engine.advance(int(0.05 * engine.sample_rate))
    assert ramp.column("mesh_deflection_m").max() <= 1.02 * steady.column("mesh_deflection_m").max()
    angle_before = steady.column("pinion_angle_rad")[-1]
    engine.set_speed(1200.0)
    slower = engine.advance(100)
    step = np.mod(np.diff(np.concatenate([[angle_before], slower.column("pinion_angle_rad")])), 2 * math.pi)
    old, new = 2400.0 * math.pi / 30.0 / engine.sample_rate, 1200.0 * math.pi / 30.0 / engine.sample_rate
    # The engine integrates a filter delay ahead (a quarter of a millisecond), already at the old
    # speed; from then on the new speed, and the angle never jumps.
    lead = engine._lead // engine.decimation
    assert np.allclose(step[:lead], old, rtol=1e-9)
    assert np.allclose(step[lead + 1:], new, rtol=1e-9)
    assert new * (1 - 1e-12) <= step[lead] <= old * (1 + 1e-12)


def test_rigid_rotation_is_removed(paper_pair):
    engine = StreamingEngine(paper_pair, crack=RootCrack.from_mm_deg(1.0, 50), **QUIET)
    block = engine.advance(4000)
    d = engine.dynamics
    rigid = (d.inertia_p * block.column("pinion_theta_rad") / d.r_bp
             + d.inertia_g * block.column("gear_theta_rad") / d.r_bg)
    scale = d.inertia_p * np.abs(block.column("pinion_theta_rad")).max() / d.r_bp
    assert np.abs(rigid).max() < 1e-9 * scale


def test_noise_level_and_seed(paper_pair):
    quiet = StreamingEngine(paper_pair, noise_std=0.0).advance(4000)
    noisy = StreamingEngine(paper_pair, noise_std=0.05, seed=11).advance(4000)
    again = StreamingEngine(paper_pair, noise_std=0.05, seed=11).advance(4000)
    other = StreamingEngine(paper_pair, noise_std=0.05, seed=12).advance(4000)
    assert np.array_equal(noisy.columns, again.columns)
    assert not np.array_equal(noisy.columns, other.columns)
    for name in ("pinion_y_acc_m_s2", "mesh_deflection_m"):
        noise = noisy.column(name) - quiet.column(name)
        reference = quiet.column(name)[500:].std()
        assert noise.std() == pytest.approx(0.05 * reference, rel=0.15)
    assert np.array_equal(noisy.column("mesh_stiffness_N_m"), quiet.column("mesh_stiffness_N_m"))


@pytest.mark.parametrize("kwargs, name", [
    ({"torque_Nm": -1.0}, "torque_Nm"),
    ({"speed_rpm": 0.0}, "speed_rpm"),
    ({"speed_rpm": -100.0}, "speed_rpm"),
    ({"speed_rpm": float("nan")}, "speed_rpm"),
    ({"torque_Nm": float("nan")}, "torque_Nm"),
    ({"sample_rate_hz": 400e3}, "sample_rate_hz"),
    ({"noise_std": -0.1}, "noise_std"),
    ({"newmark_beta": 0.5}, "newmark_beta"),
    ({"newmark_beta": 1 / 12, "internal_rate_hz": 20e3}, "internal_rate_hz"),
])
def test_bad_parameters_raise_clear_errors(paper_pair, kwargs, name):
    with pytest.raises(ParameterError, match=name):
        StreamingEngine(paper_pair, **kwargs)


def test_bad_runtime_changes_leave_the_engine_unchanged(paper_pair):
    engine = StreamingEngine(paper_pair, crack=RootCrack.from_mm_deg(1.0, 50), **QUIET)
    engine.advance(100)
    for change, name in ((lambda: engine.set_speed(-1), "speed_rpm"), (lambda: engine.set_torque(float("nan")), "torque_Nm"),
                         (lambda: engine.set_crack(RootCrack.from_mm_deg(3.0, 50)), "crack_depth_mm"),
                         (lambda: engine.set_noise(2.0), "noise_std"), (lambda: engine.advance(-1), "n_samples")):
        with pytest.raises(ParameterError, match=name):
            change()
    assert engine.speed_rpm == 2400.0 and engine.crack.depth_mm == pytest.approx(1.0)
    assert len(engine.advance(10)) == 10


def test_interpolated_mesh_stiffness_matches_the_direct_evaluation(paper_pair):
    """The integrator reads k_m from its phase table; at every output sample of a cracked run it
    agrees with the direct evaluation from the pair tables, on both sides of every event."""
    engine = StreamingEngine(paper_pair, crack=RootCrack.from_mm_deg(2.0, 50), **QUIET)
    block = engine.advance(int(0.05 * engine.sample_rate))             # two revolutions
    angles = block.column("pinion_angle_rad")
    direct = np.array([engine._tables.state(engine.dynamics, angle)[0] for angle in angles])
    period = engine.dynamics.mesh_period_angle
    phase = np.mod(angles, period)
    events = engine.dynamics.event_phases()
    off_event = np.min(np.abs(phase[:, None] - np.append(events, period)[None, :]), axis=1) > 1e-6 * period
    table = block.column("mesh_stiffness_N_m")
    assert np.max(np.abs(table - direct)[off_event] / direct[off_event]) < 2e-6
    # ... over single and double contact alike, the cracked tooth included.
    assert off_event.mean() > 0.9 and direct.max() > 1.5 * direct.min()


def test_kernel_refuses_a_model_of_another_structure(paper_pair):
    dynamics = GearDynamics(MeshStiffnessModel(paper_pair))
    kernel.pack_model(dynamics)
    dynamics.support_stiffness = dynamics.support_stiffness + np.array([0.0, 0.0, 1.0e3, 0.0, 0.0, 0.0])
    with pytest.raises(GearSimError, match="unsupported rotations"):
        kernel.pack_model(dynamics)
