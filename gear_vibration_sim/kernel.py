"""Compiled Newmark-beta integrator of the 6-DOF gear model (numba).

The model is that of ``dynamics.py``. Every matrix but the mesh term is diagonal and the mesh term
is the rank-one ``(k_m + ...) u v^T``, so one implicit Newmark step is a Sherman-Morrison solve in
O(DOF) operations; no matrix is formed or factorised.

Discontinuities: the mesh force jumps where a tooth pair enters or leaves contact (``k_m`` jumps)
and where a pair crosses the pitch point (friction reverses). Their pinion angles are known, so
each step that contains one is split at the exact instant: the sub-step up to it uses the
left-hand limit of the mesh state, then the acceleration is re-evaluated from the equation of
motion with the right-hand limit, and integration goes on. Accuracy then depends on the step only
through the smooth parts of the response (convergence study in ``docs/dynamics.md``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Newmark gamma: 1/2, second-order accurate and free of numerical damping. beta is a parameter:
#: 1/4 (average acceleration, unconditionally stable, the default) or down to 1/12 (Fox-Goodwin,
#: fourth-order accurate period, stable for omega h < sqrt(6)).
GAMMA = 0.5
AVERAGE_ACCELERATION = 0.25
FOX_GOODWIN = 1.0 / 12.0

#: One-sided evaluations of the mesh state sit this fraction of a mesh period off the event.
EVENT_OFFSET = 1e-7

#: Steps between two removals of the rigid rotation from d and v (see ``_integrate``).
RIGID_CLEANUP_STEPS = 1 << 16

GEOMETRY_FIELDS = ("teeth", "mesh_period_angle", "contact_start", "contact_end", "r_bp", "r_bg",
                   "pitch_point", "tangent_length", "friction", "slots")

#: Rows of the kernel's output, one column per internal step (channel-major, so that the
#: decimating filter reads each channel contiguously).
OUTPUT_ROWS = ("x_p", "y_p", "theta_p", "x_g", "y_g", "theta_g",
               "vx_p", "vy_p", "vtheta_p", "vx_g", "vy_g", "vtheta_g",
               "ax_p", "ay_p", "atheta_p", "ax_g", "ay_g", "atheta_g",
               "delta", "force", "stiffness", "angle")


def pack_geometry(dynamics) -> np.ndarray:
    """Constants of a :class:`~gear_vibration_sim.dynamics.GearDynamics` as a float array."""
    return np.array([dynamics.pinion_teeth, dynamics.mesh_period_angle, dynamics.contact_start,
                     dynamics.contact_end, dynamics.r_bp, dynamics.r_bg, dynamics.pitch_point,
                     dynamics.tangent_length, dynamics.friction, dynamics.slots], dtype=np.float64)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _mesh(phase, newest, geometry, positions, healthy, cracked, cracked_tooth, u):
    """Mesh stiffness for the pair that entered last being pinion tooth ``newest`` at ``phase``
    (rad, [0, mesh period)) past its entry; fills ``u`` (see dynamics.py)."""
    teeth = int(geometry[0])
    period = geometry[1]
    start, end = geometry[2], geometry[3]
    r_bp, r_bg = geometry[4], geometry[5]
    pitch, tangent, friction = geometry[6], geometry[7], geometry[8]
    slots = int(geometry[9])
    inv_spacing = 1.0 / (positions[1] - positions[0])
    last = positions.shape[0] - 2
    # A pair is in contact for s in [start, end): right-continuous at entry and exit alike.
    leave = end - 1e-9 * r_bp * period
    total = 0.0
    arm = 0.0
    arm_p = 0.0
    arm_g = 0.0
    tooth = newest
    for slot in range(slots):
        s = start + r_bp * (phase + slot * period)
        if s >= leave:
            break
        x = (s - start) * inv_spacing
        i = min(int(x), last)
        w = x - i
        if tooth == cracked_tooth:
            k = cracked[i] * (1.0 - w) + cracked[i + 1] * w
        else:
            k = healthy[i] * (1.0 - w) + healthy[i + 1] * w
        sign = 1.0 if s >= pitch else -1.0
        total += k
        arm += sign * k
        arm_p += sign * k * s
        arm_g += sign * k * (tangent - s)
        tooth = tooth - 1 if tooth > 0 else teeth - 1
    scale = friction / total
    u[0] = arm * scale
    u[1] = 1.0
    u[2] = r_bp + arm_p * scale
    u[3] = -arm * scale
    u[4] = -1.0
    u[5] = -(r_bg + arm_g * scale)
    return total


@njit(cache=True, fastmath=True, error_model="numpy")
def split_angle(angle, period, teeth):
    """(phase, newest tooth) of a pinion angle in [0, 2 pi); an angle within rounding below a
    tooth's entry counts as entered."""
    newest = math.floor(angle / period + 1e-9)
    phase = max(angle - newest * period, 0.0)
    return phase, int(newest) % teeth


@njit(cache=True, fastmath=True, error_model="numpy")
def mesh_state(angle, geometry, positions, healthy, cracked, cracked_tooth, u):
    """Mesh stiffness at pinion angle ``angle`` (rad, [0, 2 pi)); fills ``u`` (see dynamics.py).

    Right-continuous: at an event angle the state after the event is returned.
    """
    phase, newest = split_angle(angle, geometry[1], int(geometry[0]))
    return _mesh(phase, newest, geometry, positions, healthy, cracked, cracked_tooth, u)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _remove_rigid(x, rigid, rigid_weight):
    """Remove the M-orthogonal projection on the rigid rotation (``rigid_weight = M phi / m_rb``)."""
    c = 0.0
    for i in range(6):
        c += rigid_weight[i] * x[i]
    for i in range(6):
        x[i] -= c * rigid[i]


@njit(cache=True, fastmath=True, error_model="numpy")
def torque_at(t, torque_from, torque_to, ramp_start, ramp_duration):
    """Pinion torque at time ``t`` of a raised-cosine ramp from ``torque_from`` to ``torque_to``
    starting at ``ramp_start`` (a step when ``ramp_duration`` is 0)."""
    if ramp_duration <= 0.0 or t >= ramp_start + ramp_duration:
        return torque_to
    if t <= ramp_start:
        return torque_from
    x = (t - ramp_start) / ramp_duration
    return torque_from + (torque_to - torque_from) * 0.5 * (1.0 - math.cos(math.pi * x))


@njit(cache=True, fastmath=True, error_model="numpy")
def _acceleration(d, v, a, k, u, torque, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid, rigid_weight):
    """a = M^-1 (Q - C q' - K q) without the rigid-body part."""
    delta = 0.0
    rate = 0.0
    for i in range(6):
        delta += mesh_vec[i] * d[i]
        rate += mesh_vec[i] * v[i]
    force = k * delta + c_m * rate
    for i in range(6):
        a[i] = (-c_s[i] * v[i] - k_s[i] * d[i] - u[i] * force) / mass[i]
    a[2] += torque / mass[2]
    a[5] -= torque * gear_ratio / mass[5]
    _remove_rigid(a, rigid, rigid_weight)


def _rigid_weight(mass, rigid):
    return mass * rigid / float(np.sum(mass * rigid * rigid))


@njit(cache=True, fastmath=True, error_model="numpy")
def _initial_acceleration(d, v, a, angle, torque, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid,
                          rigid_weight, geometry, positions, healthy, cracked, cracked_tooth):
    u = np.empty(6)
    k = mesh_state(angle, geometry, positions, healthy, cracked, cracked_tooth, u)
    _acceleration(d, v, a, k, u, torque, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid, rigid_weight)


def initial_acceleration(d, v, a, angle, torque, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid,
                         geometry, positions, healthy, cracked, cracked_tooth):
    """Fill ``a`` from the equation of motion at the current state (at start-up and after a
    crack change)."""
    _initial_acceleration(d, v, a, angle, torque, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid,
                          _rigid_weight(mass, rigid), geometry, positions, healthy, cracked, cracked_tooth)


def new_clock(angle, geometry, events):
    """Mesh clock at pinion angle ``angle``: [phase, newest tooth, index of the next event,
    rotation left until it]. The integrator carries it across calls, so that the result does
    not depend on how a run is cut into calls."""
    period, teeth = geometry[1], int(geometry[0])
    phase, newest = split_angle(angle, period, teeth)
    upcoming = int(np.searchsorted(events, phase + 1e-9 * period, side="right"))
    ahead = (events[upcoming] if upcoming < len(events) else events[0] + period) - phase
    return np.array([phase, newest, upcoming, ahead], dtype=np.float64)


def clock_angle(clock, geometry) -> float:
    """Pinion angle (rad, [0, 2 pi)) of a mesh clock."""
    return float(clock[1] * geometry[1] + clock[0])


def integrate(d, v, a, clock, first_step, n_steps, h, beta, omega, torque_from, torque_to, ramp_start,
              ramp_duration, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid, geometry, events,
              positions, healthy, cracked, cracked_tooth, out):
    """Advance ``n_steps`` steps of ``h`` seconds from step number ``first_step`` (time
    ``first_step * h``).

    ``d, v, a`` and the mesh ``clock`` (see :func:`new_clock`) are updated in place and the
    ``OUTPUT_ROWS`` of every step are written to ``out[:, step]``. Returns the number of steps
    split at events.
    """
    return _integrate(d, v, a, clock, first_step, n_steps, h, beta, omega, torque_from, torque_to, ramp_start,
                      ramp_duration, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid,
                      _rigid_weight(mass, rigid), geometry, events, positions, healthy, cracked,
                      cracked_tooth, out)


@njit(cache=True, fastmath=True, error_model="numpy")
def _integrate(d, v, a, clock, first_step, n_steps, h, beta, omega, torque_from, torque_to, ramp_start, ramp_duration,
               gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid, rigid_weight, geometry, events,
               positions, healthy, cracked, cracked_tooth, out):
    teeth = int(geometry[0])
    period = geometry[1]
    n_events = events.shape[0]
    u = np.empty(6)
    d_pred = np.empty(6)
    v_pred = np.empty(6)
    z = np.empty(6)
    y = np.empty(6)
    inv_diag_h = np.empty(6)
    for i in range(6):
        inv_diag_h[i] = 1.0 / (mass[i] + GAMMA * h * c_s[i] + beta * h * h * k_s[i])
    inv_diag = np.empty(6)
    phase = clock[0]
    newest = int(clock[1])
    upcoming = int(clock[2])          # index into ``events`` of the next event
    ahead = clock[3]                  # pinion rotation left until it
    splits = 0
    k = 0.0
    t0 = first_step * h
    torque_steady = ramp_duration <= 0.0 or t0 >= ramp_start + ramp_duration
    torque = torque_to
    for n in range(n_steps):
        remaining = h
        while remaining > 0.0:
            hit = ahead <= omega * remaining * (1.0 + 1e-9)
            if hit:
                hs = min(ahead / omega, remaining)
                phase += ahead
                if upcoming >= n_events:           # the next tooth enters: a new mesh period
                    phase = 0.0
                    newest = newest + 1 if newest < teeth - 1 else 0
                    upcoming = 0
                # Left-hand limit of the mesh state at the end of the sub-step.
                if phase > 0.0:
                    k = _mesh(phase - EVENT_OFFSET * period, newest, geometry, positions, healthy, cracked,
                              cracked_tooth, u)
                else:
                    k = _mesh(period * (1.0 - EVENT_OFFSET), newest - 1 if newest > 0 else teeth - 1,
                              geometry, positions, healthy, cracked, cracked_tooth, u)
                for i in range(6):
                    inv_diag[i] = 1.0 / (mass[i] + GAMMA * hs * c_s[i] + beta * hs * hs * k_s[i])
            else:
                hs = remaining
                phase += omega * hs
                ahead -= omega * hs
                k = _mesh(phase, newest, geometry, positions, healthy, cracked, cracked_tooth, u)
                for i in range(6):
                    inv_diag[i] = inv_diag_h[i] if hs == h else 1.0 / (
                        mass[i] + GAMMA * hs * c_s[i] + beta * hs * hs * k_s[i])
            if not torque_steady:
                torque = torque_at(t0 + n * h + (h - remaining) + hs, torque_from, torque_to, ramp_start,
                                 ramp_duration)
            beta_h2 = beta * hs * hs
            gamma_h = GAMMA * hs
            delta_pred = 0.0
            rate_pred = 0.0
            for i in range(6):
                d_pred[i] = d[i] + hs * v[i] + (0.5 - beta) * hs * hs * a[i]
                v_pred[i] = v[i] + (1.0 - GAMMA) * hs * a[i]
                delta_pred += mesh_vec[i] * d_pred[i]
                rate_pred += mesh_vec[i] * v_pred[i]
            force_pred = k * delta_pred + c_m * rate_pred
            w_scale = gamma_h * c_m + beta_h2 * k
            wz = 0.0
            wy = 0.0
            for i in range(6):
                rhs = -c_s[i] * v_pred[i] - k_s[i] * d_pred[i] - u[i] * force_pred
                if i == 2:
                    rhs += torque
                elif i == 5:
                    rhs -= torque * gear_ratio
                z[i] = rhs * inv_diag[i]
                y[i] = u[i] * inv_diag[i]
                wz += mesh_vec[i] * z[i]
                wy += mesh_vec[i] * y[i]
            factor = w_scale * wz / (1.0 + w_scale * wy)
            for i in range(6):
                a[i] = z[i] - y[i] * factor
            # d and v stay free of rigid rotation as long as a does (they are sums of a's).
            _remove_rigid(a, rigid, rigid_weight)
            for i in range(6):
                d[i] = d_pred[i] + beta_h2 * a[i]
                v[i] = v_pred[i] + gamma_h * a[i]
            remaining -= hs
            if hit:
                splits += 1
                k = _mesh(phase, newest, geometry, positions, healthy, cracked, cracked_tooth, u)
                _acceleration(d, v, a, k, u, torque, gear_ratio, mass, k_s, c_s, mesh_vec, c_m, rigid,
                              rigid_weight)
                upcoming += 1
                ahead = (events[upcoming] if upcoming < n_events else events[0] + period) - phase
                if remaining <= 1e-9 * h:
                    remaining = 0.0
        delta = 0.0
        rate = 0.0
        for i in range(6):
            out[i, n] = d[i]
            out[6 + i, n] = v[i]
            out[12 + i, n] = a[i]
            delta += mesh_vec[i] * d[i]
            rate += mesh_vec[i] * v[i]
        out[18, n] = delta
        out[19, n] = k * delta + c_m * rate
        out[20, n] = k
        out[21, n] = newest * period + phase
        # Rounding could let a trace of rigid rotation into d and v over a long run: clear it
        # now and then, at fixed step numbers so that the result does not depend on how the run
        # is cut into calls.
        if (first_step + n + 1) % RIGID_CLEANUP_STEPS == 0:
            _remove_rigid(d, rigid, rigid_weight)
            _remove_rigid(v, rigid, rigid_weight)
    clock[0] = phase
    clock[1] = newest
    clock[2] = upcoming
    clock[3] = ahead
    return splits


@njit(cache=True, fastmath=True, error_model="numpy")
def fir_decimate(history, taps, first, step, n_out, rows, out):
    """Linear-phase FIR at every ``step``-th sample: ``out[r, k] = sum_j taps[j] history[rows[r],
    first + k step + j]`` for the listed ``rows`` (``taps`` symmetric, so no reversal)."""
    n_taps = taps.shape[0]
    for r in range(rows.shape[0]):
        series = history[rows[r]]
        for k in range(n_out):
            window = series[first + k * step:first + k * step + n_taps]
            acc = 0.0
            for j in range(n_taps):
                acc += taps[j] * window[j]
            out[r, k] = acc
