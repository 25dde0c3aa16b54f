"""The compiled Newmark kernel against a textbook implementation of the same model.

The reference below forms the 6x6 matrices of ``dynamics.py`` at every step, solves the implicit
Newmark system with numpy, removes the rigid rotation after the solve and splits steps at the
mesh events the same way; the kernel (closed-form Sherman-Morrison step, five integrated
coordinates, phase-table lookups) must give the same response.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics import kernel
from gear_vibration_sim.numerics.engine import StreamingEngine

DURATION_S = 0.006      # six mesh periods at 2400 rpm
TORQUE_NM = 0.68


def _reference(engine, beta, rate_hz, steps):
    """(delta, theta_p, y_g acceleration) at every step of a numpy Newmark loop; the
    acceleration's jumps at mesh events are band-limited as ``kernel.integrate`` promises."""
    dyn, tables = engine.dynamics, engine._tables
    h, gamma = 1.0 / rate_hz, kernel.GAMMA
    omega = engine.speed_rpm * math.pi / 30.0
    mass = np.diag(dyn.mass)
    load = np.zeros(6)
    load[2], load[5] = TORQUE_NM, -dyn.gear_torque(TORQUE_NM)
    weight = dyn.mass * dyn.rigid_mode / np.sum(dyn.mass * dyn.rigid_mode ** 2)
    period = dyn.mesh_period_angle
    events = np.concatenate([dyn.event_phases() + n * period for n in range(steps)])
    offset = kernel.EVENT_OFFSET * period

    def matrices(angle):
        k, u = tables.state(dyn, angle % (2 * math.pi))
        return (np.diag(dyn.support_stiffness) + k * np.outer(u, dyn.mesh_vector),
                np.diag(dyn.support_damping) + dyn.mesh_damping * np.outer(u, dyn.mesh_vector))

    def without_rigid(x):
        return x - dyn.rigid_mode * (weight @ x)

    def step(d, v, a, hs, angle):
        stiffness, damping = matrices(angle)
        d_pred = d + hs * v + (0.5 - beta) * hs * hs * a
        v_pred = v + (1 - gamma) * hs * a
        a = without_rigid(np.linalg.solve(mass + gamma * hs * damping + beta * hs * hs * stiffness,
                                          load - damping @ v_pred - stiffness @ d_pred))
        return d_pred + beta * hs * hs * a, v_pred + gamma * hs * a, a

    d = dyn.static_deflection(*tables.state(dyn, 0.0), TORQUE_NM)
    v = np.zeros(6)
    stiffness, damping = matrices(0.0)
    a = without_rigid(np.linalg.solve(mass, load - damping @ v - stiffness @ d))
    rows = [[dyn.mesh_vector @ d, d[2], a[4]]]
    for n in range(steps - 1):
        t, t_end = n * h, (n + 1) * h
        end_correction = 0.0
        for event in events[(events > omega * t + 1e-9 * period) & (events <= omega * t_end + 1e-9 * period)]:
            # Up to the event with its left-hand limit, then restart from the right-hand limit.
            d, v, a = step(d, v, a, event / omega - t, event - offset)
            t = event / omega
            stiffness, damping = matrices(event + offset)
            before = a[4]
            a = without_rigid(np.linalg.solve(mass, load - damping @ v - stiffness @ d))
            # The acceleration's jump, sampled through the linear B-spline (the hat function of
            # the step's width) centred on each sample: the sample before the event sees the
            # share (1 - f)^2 / 2 of it, the sample after misses f^2 / 2.
            f = t / h - n
            rows[n][2] += 0.5 * (1 - f) ** 2 * (a[4] - before)
            end_correction -= 0.5 * f ** 2 * (a[4] - before)
        if t_end - t > 1e-9 * h:
            d, v, a = step(d, v, a, t_end - t, omega * t_end)
        rows.append([dyn.mesh_vector @ d, d[2], a[4] + end_correction])
    return np.array(rows)


# A coarse step too: the sub-steps at events are then long, so how they are handled shows.
@pytest.mark.parametrize("beta, rate_hz", [(kernel.AVERAGE_ACCELERATION, 200e3), (kernel.FOX_GOODWIN, 200e3),
                                           (kernel.AVERAGE_ACCELERATION, 60e3)])
def test_kernel_matches_a_textbook_newmark_loop(paper_pair, beta, rate_hz):
    engine = StreamingEngine(paper_pair, crack=RootCrack.from_mm_deg(2.0, 50), torque_Nm=TORQUE_NM,
                             sample_rate_hz=rate_hz, internal_rate_hz=rate_hz, newmark_beta=beta,
                             noise_std=0.0)
    assert len(engine._taps) == 1                       # no decimation: raw internal samples
    steps = round(DURATION_S * rate_hz)
    block = engine.advance(steps)
    expected = _reference(engine, beta, rate_hz, steps)
    for column, name in enumerate(("mesh_deflection_m", "pinion_theta_rad", "gear_y_acc_m_s2")):
        got = block.column(name)
        scale = np.abs(expected[:, column]).max()
        # The kernel reads the mesh state from its phase table (within ~1e-6 of the direct
        # evaluation the reference uses); everything else is the same arithmetic.
        assert np.abs(got - expected[:, column]).max() < 5e-6 * scale, name
