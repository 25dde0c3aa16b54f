"""Compiled Newmark-beta integrator of the 6-DOF gear model (numba).

The model is that of ``dynamics.py``: ``M q'' + C_s q' + K_s q + F u(phi) = Q`` with diagonal
``M, C_s, K_s`` (no support on the rotations), the mesh force ``F = k_m delta + c_m delta'``,
``delta = v . q`` with ``v = [0, 1, r_bp, 0, -1, -r_bg]`` and ``u = [u_0, 1, u_2, -u_0, -1, u_5]``.

One implicit Newmark step in closed form: with the predictors ``p = d + h v + (1/2 - beta) h^2 a``,
``q = v + (1 - gamma) h a`` and ``D_i = m_i + gamma h c_i + beta h^2 k_i``, every coordinate obeys
``a_i = (Q_i - c_i q_i - k_i p_i - u_i F) / D_i`` and the mesh force at the end of the step is the
scalar ``F = (k_m v.p + c_m v.q + w v.r) / (1 + w v.y)`` (``r_i`` the first term without ``F``,
``y_i = u_i / D_i``, ``w = gamma h c_m + beta h^2 k_m``): the Sherman-Morrison solution of the
rank-one system, in O(DOF) operations, with the state in registers. The rigid rotation
``phi_rb = [0, 0, 1/r_bp, 0, 0, 1/r_bg]`` is projected out of ``y`` and of the torque terms (not
of ``a`` after the fact), which is the ideal speed-governed drive of ``dynamics.py``; without it
the gear's rotation is a fixed multiple of the pinion's, ``theta_g = rho theta_p``, so only five
coordinates are integrated and ``theta_g`` follows exactly (no drift of the rigid rotation can
build up either).

Mesh state: between two events the mesh stiffness and the friction arms are smooth functions of
the pinion angle. :func:`phase_table` samples them once (per crack) on a uniform grid of each
segment between events, from the pair-stiffness tables (:func:`mesh_state` is the definition);
:func:`step_table` turns them into the coefficients of a full step, so a regular step reads
those by one linear interpolation.

Discontinuities: the mesh force jumps where a tooth pair enters or leaves contact (``k_m`` jumps)
and where a pair crosses the pitch point (friction reverses). Their pinion angles are known, so
each step that contains one is split at the exact instant: the sub-step up to it uses the
left-hand limit of the mesh state (the segment's last grid point), then the acceleration is
re-evaluated from the equation of motion with the right-hand limit (a Newmark step of length 0),
and integration goes on. Accuracy then depends on the step only through the smooth parts of the
response (convergence study in ``docs/dynamics.md``).

Band-limited jumps: the accelerations and the mesh force jump at those events, and a jump
point-sampled on the internal grid lands on the grid point after it whatever its instant, so its
timing is quantised to a step. The quantisation error is periodic wherever the steps per mesh
period form a ratio of small integers (1024 / 5 at 204.8 kHz and 2400 rpm) and folds onto
non-mesh orders of the synchronous average, where a crack shows. The stored samples of those
rows are therefore the signal seen through the linear B-spline of the step's width (the hat
function): a jump ``J`` at the fraction ``f`` of a step adds ``J (1 - f)^2 / 2`` to the sample
before it and ``-J f^2 / 2`` to the sample after it, the two-point band-limited step
("polyBLEP") of Valimaki & Huovilainen (2007, "Antialiasing oscillators in subtractive
synthesis", IEEE Signal Processing Magazine 24(2)). Its images near multiples of the internal
rate are attenuated by ``sinc^2``, so the error no longer depends on where the event falls
between two samples. Only the jumps go through the hat (the smooth part stays point-sampled);
in the usable band, below 5 % of the internal rate at the default rates, the hat's droop on them
is under 0.1 dB.

Output: :func:`integrate` stores the independent rows of every internal step (``OUTPUT_ROWS``);
``output_stage.measure`` filters them to the output rate, completes the channels that are exact
linear combinations of them and adds the measurement noise.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from gear_vibration_sim.errors import GearSimError

if TYPE_CHECKING:
    from gear_vibration_sim.model.dynamics import GearDynamics

#: Newmark gamma: 1/2, second-order accurate and free of numerical damping. beta is a parameter:
#: 1/4 (average acceleration, unconditionally stable, the default) or down to 1/12 (Fox-Goodwin,
#: fourth-order accurate period, stable for omega h < sqrt(6)).
GAMMA = 0.5
AVERAGE_ACCELERATION = 0.25
FOX_GOODWIN = 1.0 / 12.0

#: One-sided evaluations of the mesh state sit this fraction of a mesh period off the event.
EVENT_OFFSET = 1e-7

#: Grid points per segment of the phase table; its interpolation error is below 1e-7 of k_m
#: (tests/test_dynamics.py).
PHASE_TABLE_POINTS = 257

GEOMETRY_FIELDS = ("teeth", "mesh_period_angle", "contact_start", "contact_end", "r_bp", "r_bg",
                   "pitch_point", "tangent_length", "friction", "slots", "friction_dominant")
# Positions in GEOMETRY_FIELDS (numba reads module constants as compile-time values).
(_TEETH, _PERIOD, _CONTACT_START, _CONTACT_END, _R_BP, _R_BG, _PITCH_POINT, _TANGENT_LENGTH,
 _FRICTION, _SLOTS, _FRICTION_DOMINANT) = range(len(GEOMETRY_FIELDS))

#: Rows of the kernel's output, one column per internal step (channel-major, so that the
#: decimating filter reads each channel contiguously). The gear's rotation, three accelerations
#: and delta are not stored: they are exact linear combinations of stored rows (see
#: ``output_stage.measure``).
OUTPUT_ROWS = ("x_p", "y_p", "theta_p", "x_g", "y_g",
               "ax_p", "atheta_p", "force",
               "vx_p", "vy_p", "vtheta_p", "vx_g", "vy_g",
               "stiffness", "angle")

STIFFNESS_ROW = OUTPUT_ROWS.index("stiffness")
ANGLE_ROW = OUTPUT_ROWS.index("angle")
_AX_P_ROW, _ATHETA_P_ROW, _FORCE_ROW, _VX_P_ROW = (OUTPUT_ROWS.index(n) for n in ("ax_p", "atheta_p", "force", "vx_p"))


def pack_geometry(dynamics: GearDynamics) -> np.ndarray:
    """The mesh geometry of ``dynamics`` in the layout of :data:`GEOMETRY_FIELDS`."""
    return np.array([dynamics.pinion_teeth, dynamics.mesh_period_angle, dynamics.contact_start,
                     dynamics.contact_end, dynamics.r_bp, dynamics.r_bg, dynamics.pitch_point,
                     dynamics.tangent_length, dynamics.friction, dynamics.slots,
                     float(dynamics.friction_on_dominant_pair)], dtype=np.float64)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _mesh(phase, newest, geometry, positions, healthy, cracked, cracked_tooth, u):
    """Mesh stiffness for the pair that entered last being pinion tooth ``newest`` at ``phase``
    (rad, [0, mesh period)) past its entry; fills ``u`` (see dynamics.py). With
    ``friction_dominant`` set, the whole friction force ``f F`` acts at the stiffest pair in
    contact, with its sign (``GearPair.friction_pairs = "dominant"``)."""
    teeth = int(geometry[_TEETH])
    period = geometry[_PERIOD]
    start, end = geometry[_CONTACT_START], geometry[_CONTACT_END]
    r_bp, r_bg = geometry[_R_BP], geometry[_R_BG]
    pitch, tangent, friction = geometry[_PITCH_POINT], geometry[_TANGENT_LENGTH], geometry[_FRICTION]
    slots = int(geometry[_SLOTS])
    inv_spacing = 1.0 / (positions[1] - positions[0])
    last = positions.shape[0] - 2
    # A pair is in contact for s in [start, end): right-continuous at entry and exit alike.
    leave = end - 1e-9 * r_bp * period
    total = 0.0
    arm = 0.0
    arm_p = 0.0
    arm_g = 0.0
    dominant = 0.0
    dominant_sign = 1.0
    dominant_s = start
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
        if k > dominant:
            dominant = k
            dominant_sign, dominant_s = sign, s
        tooth = tooth - 1 if tooth > 0 else teeth - 1
    scale = friction / total
    if geometry[_FRICTION_DOMINANT] != 0.0:
        arm, arm_p, arm_g = (dominant_sign * total, dominant_sign * total * dominant_s,
                             dominant_sign * total * (tangent - dominant_s))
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
    phase, newest = split_angle(angle, geometry[_PERIOD], int(geometry[_TEETH]))
    return _mesh(phase, newest, geometry, positions, healthy, cracked, cracked_tooth, u)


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


# -- phase table -------------------------------------------------------------------------------
@njit(cache=True, fastmath=True, error_model="numpy")
def _segment_bounds(events, period):
    """(first, last) grid phase of each segment between events, EVENT_OFFSET inside its ends."""
    inset = EVENT_OFFSET * period
    n = events.shape[0]
    first = np.empty(n)
    last = np.empty(n)
    for i in range(n):
        first[i] = events[i] + inset
        last[i] = (events[i + 1] if i + 1 < n else period) - inset
    return first, last


@njit(cache=True, fastmath=True, error_model="numpy")
def _fill_phase_table(geometry, first, last, tooth_of_variant, positions, healthy, cracked, cracked_tooth, table):
    points = table.shape[1]
    n_seg = first.shape[0]
    u = np.empty(6)
    for variant in range(tooth_of_variant.shape[0]):
        for seg in range(n_seg):
            row = table[variant * n_seg + seg]
            for i in range(points):
                phase = first[seg] + (last[seg] - first[seg]) * i / (points - 1)
                row[i, 0] = _mesh(phase, tooth_of_variant[variant], geometry, positions, healthy, cracked,
                                  cracked_tooth, u)
                row[i, 1] = u[0]
                row[i, 2] = u[2]
                row[i, 3] = u[5]


def phase_table(geometry, events, positions, healthy, cracked, cracked_tooth, points=PHASE_TABLE_POINTS):
    """Mesh state ``(k_m, u_0, u_2, u_5)`` sampled on ``points`` phases of every segment between events.

    Returns ``(table, variant_of)``: ``table[variant * len(events) + segment, i]`` is the state at
    the ``i``-th grid phase of that segment while the newest pair is pinion tooth ``newest`` with
    ``variant_of[newest] == variant``. Variant 0 has only healthy teeth in contact; variant
    ``j + 1`` has the cracked tooth in the ``j``-th pair (the one that entered ``j`` mesh periods
    earlier).
    """
    teeth, period, slots = int(geometry[_TEETH]), geometry[_PERIOD], int(geometry[_SLOTS])
    variant_of = np.zeros(teeth, dtype=np.int64)
    tooth_of_variant = [(cracked_tooth + slots) % teeth if cracked_tooth >= 0 else 0]
    if cracked_tooth >= 0:
        for j in range(slots):
            newest = (cracked_tooth + j) % teeth
            variant_of[newest] = j + 1
            tooth_of_variant.append(newest)
    first, last = _segment_bounds(events, period)
    table = np.empty((len(tooth_of_variant) * len(events), points, 4))
    _fill_phase_table(geometry, first, last, np.array(tooth_of_variant, dtype=np.int64), positions, healthy,
                      cracked, cracked_tooth, table)
    return table, variant_of


@njit(cache=True, fastmath=True, error_model="numpy")
def step_table(table, h, beta, model, geometry):
    """The phase table turned into the coefficients of a full step of ``h`` seconds (see
    ``_coefficients``), so that a regular step interpolates them instead of deriving them."""
    mass, k_s, c_s, c_m, _, rigid = unpack_model(model)
    inv = _inverse_diagonal(h, beta, mass, c_s, k_s)
    steps = np.empty((table.shape[0], table.shape[1], 6))
    for row in range(table.shape[0]):
        for i in range(table.shape[1]):
            mesh = (table[row, i, 0], table[row, i, 1], table[row, i, 2], table[row, i, 3])
            coefficients = _coefficients(mesh, h, beta, inv, c_m, geometry[_R_BP], geometry[_R_BG], rigid)
            for c in range(6):
                steps[row, i, c] = coefficients[c]
    return steps


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _lookup_step(row, phase, first, scale):
    """Linear interpolation of one segment's row of the step table at ``phase`` (written out like
    ``_lookup``: built from a shared per-column helper, the kernel was much slower)."""
    x = (phase - first) * scale
    i = min(max(int(x), 0), row.shape[0] - 2)
    w = x - i
    return (row[i, 0] + w * (row[i + 1, 0] - row[i, 0]), row[i, 1] + w * (row[i + 1, 1] - row[i, 1]),
            row[i, 2] + w * (row[i + 1, 2] - row[i, 2]), row[i, 3] + w * (row[i + 1, 3] - row[i, 3]),
            row[i, 4] + w * (row[i + 1, 4] - row[i, 4]), row[i, 5] + w * (row[i + 1, 5] - row[i, 5]))


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _lookup(row, phase, first, scale):
    """Linear interpolation of one segment's row of the phase table at ``phase``."""
    x = (phase - first) * scale
    i = min(max(int(x), 0), row.shape[0] - 2)
    w = x - i
    return (row[i, 0] + w * (row[i + 1, 0] - row[i, 0]), row[i, 1] + w * (row[i + 1, 1] - row[i, 1]),
            row[i, 2] + w * (row[i + 1, 2] - row[i, 2]), row[i, 3] + w * (row[i + 1, 3] - row[i, 3]))


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _end_point(row, last):
    i = row.shape[0] - 1 if last else 0
    return row[i, 0], row[i, 1], row[i, 2], row[i, 3]


# -- one Newmark step ------------------------------------------------------------------------------
@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _inverse_diagonal(hs, beta, mass, c_s, k_s):
    """``1 / D_i`` of the translations (0, 1, 3, 4), then ``1 / m`` of the rotations (2, 5)."""
    gh, bh2 = GAMMA * hs, beta * hs * hs
    return (1.0 / (mass[0] + gh * c_s[0] + bh2 * k_s[0]), 1.0 / (mass[1] + gh * c_s[1] + bh2 * k_s[1]),
            1.0 / (mass[3] + gh * c_s[3] + bh2 * k_s[3]), 1.0 / (mass[4] + gh * c_s[4] + bh2 * k_s[4]),
            1.0 / mass[2], 1.0 / mass[5])


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _drive(torque, gear_ratio, mass, r_bp, r_bg, rigid):
    """The torque term of the pinion's rotation, rigid part removed, and the torques' share of
    ``v . r``."""
    z2 = torque / mass[2]
    z5 = -torque * gear_ratio / mass[5]
    along = rigid[0] * z2 + rigid[1] * z5
    return z2 - rigid[2] * along, r_bp * z2 - r_bg * z5


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _coefficients(mesh, hs, beta, inv, c_m, r_bp, r_bg, rigid):
    """What a step of ``hs`` seconds needs of the mesh state ``(k_m, u_0, u_2, u_5)``:
    ``(k_m, y_0, y_2, y_3, 1 / (1 + w v.y), w)`` with ``y = u / D`` (``y_2`` without the rigid
    rotation; ``v . phi_rb = 0`` leaves ``v . y`` alone) and ``w = gamma h c + beta h^2 k_m``,
    ``c = c_m[0] + c_m[1] k_m`` (see :func:`pack_model`)."""
    k, u0, u2, u5 = mesh
    i0, i1, i3, i4, i2, i5 = inv
    y2, y5 = u2 * i2, u5 * i5
    along = rigid[0] * y2 + rigid[1] * y5
    w = GAMMA * hs * (c_m[0] + c_m[1] * k) + beta * hs * hs * k
    return (k, u0 * i0, y2 - rigid[2] * along, -u0 * i3,
            1.0 / (1.0 + w * (i1 + i4 + r_bp * y2 - r_bg * y5)), w)


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _newmark(d, v, a, hs, beta, inv, c_s, k_s, c_m, lever, coefficients, drive):
    """One Newmark step of ``hs`` seconds (see the module docstring): new ``(d, v, a, F)`` of the
    five coordinates ``x_p, y_p, theta_p, x_g, y_g``.

    Free of rigid rotation, the gear's rotation is ``theta_g = rho theta_p`` (``rho = -w_2 / w_5``),
    so it is not integrated: it enters delta through the torsional lever
    ``lever = r_bp - rho r_bg``. ``hs = 0`` with ``inv`` and ``coefficients`` of ``hs = 0``
    re-evaluates ``a`` and ``F`` from the equation of motion at the current state (after an
    event)."""
    k, y0, y2, y3, scale, w = coefficients
    i0, i1, i3, i4 = inv[0], inv[1], inv[2], inv[3]
    z2, drive_v = drive
    pb, bh2 = (0.5 - beta) * hs * hs, beta * hs * hs
    qh, gh = (1.0 - GAMMA) * hs, GAMMA * hs
    p0, p1, p2 = d[0] + hs * v[0] + pb * a[0], d[1] + hs * v[1] + pb * a[1], d[2] + hs * v[2] + pb * a[2]
    p3, p4 = d[3] + hs * v[3] + pb * a[3], d[4] + hs * v[4] + pb * a[4]
    q0, q1, q2 = v[0] + qh * a[0], v[1] + qh * a[1], v[2] + qh * a[2]
    q3, q4 = v[3] + qh * a[3], v[4] + qh * a[4]
    r0 = -(c_s[0] * q0 + k_s[0] * p0) * i0
    r1 = -(c_s[1] * q1 + k_s[1] * p1) * i1
    r3 = -(c_s[3] * q3 + k_s[3] * p3) * i3
    r4 = -(c_s[4] * q4 + k_s[4] * p4) * i4
    c = c_m[0] + c_m[1] * k
    force = (k * (p1 - p4 + lever * p2) + c * (q1 - q4 + lever * q2) + w * (r1 - r4 + drive_v)) * scale
    a = (r0 - y0 * force, r1 - i1 * force, z2 - y2 * force, r3 - y3 * force, r4 + i4 * force)
    d = (p0 + bh2 * a[0], p1 + bh2 * a[1], p2 + bh2 * a[2], p3 + bh2 * a[3], p4 + bh2 * a[4])
    v = (q0 + gh * a[0], q1 + gh * a[1], q2 + gh * a[2], q3 + gh * a[3], q4 + gh * a[4])
    return d, v, a, force


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def gear_per_pinion(rigid):
    """``rho``: the gear's rotation per pinion rotation when there is no rigid rotation
    (``w_2 theta_p + w_5 theta_g = 0``)."""
    return -rigid[0] / rigid[1]


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def _store(state, rho, target):
    """The six coordinates of a five-coordinate ``state`` into ``target``."""
    for i in range(5):
        target[i] = state[i]
    target[5] = rho * state[2]


def pack_model(dynamics: GearDynamics) -> np.ndarray:
    """Mass, support and mesh-damping constants of a :class:`~gear_vibration_sim.dynamics.GearDynamics`
    as a float array (see ``MODEL_FIELDS``), after checking that the model has the structure the
    kernel is written for (mesh vector, rigid mode, rotations without supports)."""
    r_bp, r_bg = dynamics.r_bp, dynamics.r_bg
    mass, k_s, c_s = dynamics.mass, dynamics.support_stiffness, dynamics.support_damping
    rigid = dynamics.rigid_mode
    if not (np.allclose(dynamics.mesh_vector, [0.0, 1.0, r_bp, 0.0, -1.0, -r_bg], rtol=1e-12, atol=0.0)
            and np.allclose(rigid, [0.0, 0.0, 1.0 / r_bp, 0.0, 0.0, 1.0 / r_bg], rtol=1e-12, atol=0.0)
            and k_s[2] == k_s[5] == c_s[2] == c_s[5] == 0.0 and np.all(mass > 0.0)):
        raise GearSimError("kernel: the model must have the mesh vector, rigid mode and unsupported "
                           "rotations of dynamics.GearDynamics")
    # M-orthogonal projection on the rigid rotation: x -> x - phi (w . x), w = M phi / (phi^T M phi).
    weight = mass * rigid / float(np.sum(mass * rigid * rigid))
    return np.concatenate([mass, k_s, c_s, [dynamics.mesh_damping, r_bg / r_bp],
                           [weight[2], weight[5], rigid[2], rigid[5]], [dynamics.mesh_damping_per_stiffness]])


#: Layout of :func:`pack_model`: masses/inertias, support stiffnesses, support dampings (each in
#: the order of ``dynamics.DOF_NAMES``), mesh damping, gear ratio ``r_bg / r_bp``, rigid-rotation
#: projection ``(w_2, w_5, phi_2, phi_5)``, mesh damping per unit mesh stiffness. The mesh
#: damping at stiffness ``k_m`` is ``c_m + c_m_per_k k_m``; ``unpack_model`` returns the pair.
MODEL_FIELDS = ("mass[6]", "k_s[6]", "c_s[6]", "c_m", "gear_ratio", "rigid[4]", "c_m_per_k")


@njit(cache=True, fastmath=True, error_model="numpy", inline="always")
def unpack_model(model):
    return model[0:6], model[6:12], model[12:18], (model[18], model[24]), model[19], model[20:24]


# -- integration -------------------------------------------------------------------------------
def new_clock(angle, geometry, events):
    """Mesh clock at pinion angle ``angle``: [phase, newest tooth, index of the next event,
    rotation left until it]. The integrator carries it across calls, so that the result does
    not depend on how a run is cut into calls."""
    period, teeth = geometry[_PERIOD], int(geometry[_TEETH])
    phase, newest = split_angle(angle, period, teeth)
    upcoming = int(np.searchsorted(events, phase + 1e-9 * period, side="right"))
    ahead = (events[upcoming] if upcoming < len(events) else events[0] + period) - phase
    return np.array([phase, newest, upcoming, ahead], dtype=np.float64)


@njit(cache=True, fastmath=True, error_model="numpy")
def initial_acceleration(d, v, a, clock, torque, model, geometry, events, table, variant_of):
    """Fill ``a`` from the equation of motion at the current state and mesh ``clock`` (at
    start-up and after a crack change); ``model`` from :func:`pack_model`, ``table, variant_of``
    from :func:`phase_table`."""
    mass, k_s, c_s, c_m, gear_ratio, rigid = unpack_model(model)
    n_seg = events.shape[0]
    first, last = _segment_bounds(events, geometry[_PERIOD])
    seg = int(clock[2]) - 1
    row = table[variant_of[int(clock[1])] * n_seg + seg]
    mesh = _lookup(row, clock[0], first[seg], (row.shape[0] - 1) / (last[seg] - first[seg]))
    rho = gear_per_pinion(rigid)
    position = (d[0], d[1], d[2], d[3], d[4])
    inv = _inverse_diagonal(0.0, 0.0, mass, c_s, k_s)
    _, _, acc, _ = _newmark(position, (v[0], v[1], v[2], v[3], v[4]), position, 0.0, 0.0, inv, c_s, k_s, c_m,
                            geometry[_R_BP] - rho * geometry[_R_BG],
                            _coefficients(mesh, 0.0, 0.0, inv, c_m, geometry[_R_BP], geometry[_R_BG], rigid),
                            _drive(torque, gear_ratio, mass, geometry[_R_BP], geometry[_R_BG], rigid))
    _store(acc, rho, a)


@njit(cache=True, fastmath=True, error_model="numpy")
def integrate(d_in, v_in, a_in, clock, first_step, n_steps, h, beta, omega, torque_from, torque_to, ramp_start,
              ramp_duration, model, geometry, events, table, steps, variant_of, out):
    """Advance ``n_steps`` steps of ``h`` seconds from step number ``first_step`` (time
    ``first_step * h``).

    ``d, v, a`` and the mesh ``clock`` (see :func:`new_clock`) are updated in place and the
    ``OUTPUT_ROWS`` of step ``n`` are written to ``out[:, n + 1]``; ``out[:, 0]`` holds the
    sample before the first step, to which a jump in the first step adds its share (see
    "Band-limited jumps" above), so it must not have been filtered yet; ``model`` comes from
    :func:`pack_model`, ``table, variant_of`` from :func:`phase_table` and ``steps`` from
    :func:`step_table` (of the same ``h`` and ``beta``). Returns the number of steps split at
    events.
    """
    mass, k_s, c_s, c_m, gear_ratio, rigid = unpack_model(model)
    teeth = int(geometry[_TEETH])
    period, r_bp, r_bg = geometry[_PERIOD], geometry[_R_BP], geometry[_R_BG]
    n_seg = events.shape[0]
    first, last = _segment_bounds(events, period)
    scale = (table.shape[1] - 1) / (last - first)
    inv_h = _inverse_diagonal(h, beta, mass, c_s, k_s)
    inv_0 = _inverse_diagonal(0.0, beta, mass, c_s, k_s)
    phase = clock[0]
    newest = int(clock[1])
    seg = int(clock[2]) - 1           # segment of the mesh period the phase is in
    ahead = clock[3]                  # pinion rotation left until its end
    base = variant_of[newest] * n_seg
    rho = gear_per_pinion(rigid)
    lever = r_bp - rho * r_bg
    d = (d_in[0], d_in[1], d_in[2], d_in[3], d_in[4])
    v = (v_in[0], v_in[1], v_in[2], v_in[3], v_in[4])
    a = (a_in[0], a_in[1], a_in[2], a_in[3], a_in[4])
    t0 = first_step * h
    torque_steady = ramp_duration <= 0.0 or t0 >= ramp_start + ramp_duration
    drive = _drive(torque_to, gear_ratio, mass, r_bp, r_bg, rigid)
    splits = 0
    stiffness = 0.0
    force = 0.0
    pending_ax = pending_atheta = pending_force = 0.0   # jump corrections of the step's end sample
    # The current segment's rows of the two tables (they change at events only).
    table_row, step_row = table[base + seg], steps[base + seg]
    seg_first, seg_scale = first[seg], scale[seg]
    for n in range(n_steps):
        remaining = h
        while True:
            if ahead <= omega * remaining * (1.0 + 1e-9):
                # An event inside the step: integrate up to it with the left-hand limit ...
                hs = min(ahead / omega, remaining)
                mesh = _end_point(table_row, True)
                if not torque_steady:
                    drive = _drive(torque_at(t0 + n * h + (h - remaining) + hs, torque_from, torque_to,
                                             ramp_start, ramp_duration), gear_ratio, mass, r_bp, r_bg, rigid)
                inv = _inverse_diagonal(hs, beta, mass, c_s, k_s)
                d, v, a, force = _newmark(d, v, a, hs, beta, inv, c_s, k_s, c_m, lever,
                                          _coefficients(mesh, hs, beta, inv, c_m, r_bp, r_bg, rigid), drive)
                remaining -= hs
                seg += 1
                if seg == n_seg:                      # the next tooth enters: a new mesh period
                    seg = 0
                    newest = newest + 1 if newest < teeth - 1 else 0
                    base = variant_of[newest] * n_seg
                    phase = 0.0
                else:
                    phase = events[seg]
                ahead = (events[seg + 1] if seg + 1 < n_seg else period) - phase
                table_row, step_row = table[base + seg], steps[base + seg]
                seg_first, seg_scale = first[seg], scale[seg]
                # ... and restart from the equation of motion with the right-hand limit.
                mesh = _end_point(table_row, False)
                left_ax, left_atheta, left_force = a[0], a[2], force
                d, v, a, force = _newmark(d, v, a, 0.0, beta, inv_0, c_s, k_s, c_m, lever,
                                          _coefficients(mesh, 0.0, beta, inv_0, c_m, r_bp, r_bg, rigid), drive)
                jump_ax, jump_atheta, jump_force = a[0] - left_ax, a[2] - left_atheta, force - left_force
                # The jump sits at the fraction ``f`` of the step: spread it over the step's two
                # samples as the linear B-spline prefilter does (see "Band-limited jumps").
                f = 1.0 - remaining / h
                w_start, w_end = 0.5 * (1.0 - f) * (1.0 - f), -0.5 * f * f
                out[_AX_P_ROW, n] += w_start * jump_ax
                out[_ATHETA_P_ROW, n] += w_start * jump_atheta
                out[_FORCE_ROW, n] += w_start * jump_force
                pending_ax += w_end * jump_ax
                pending_atheta += w_end * jump_atheta
                pending_force += w_end * jump_force
                stiffness = mesh[0]
                splits += 1
                if remaining <= 1e-9 * h:
                    break
            else:
                hs = remaining
                phase += omega * hs
                ahead -= omega * hs
                if not torque_steady:
                    drive = _drive(torque_at(t0 + (n + 1) * h, torque_from, torque_to, ramp_start, ramp_duration),
                                   gear_ratio, mass, r_bp, r_bg, rigid)
                if hs == h:                           # the common case: coefficients ready-made
                    inv = inv_h
                    coefficients = _lookup_step(step_row, phase, seg_first, seg_scale)
                else:                                 # the rest of a step split at an event
                    inv = _inverse_diagonal(hs, beta, mass, c_s, k_s)
                    coefficients = _coefficients(_lookup(table_row, phase, seg_first, seg_scale), hs,
                                                 beta, inv, c_m, r_bp, r_bg, rigid)
                d, v, a, force = _newmark(d, v, a, hs, beta, inv, c_s, k_s, c_m, lever, coefficients, drive)
                stiffness = coefficients[0]
                break
        column = n + 1
        for i in range(5):                    # x_p .. y_g and vx_p .. vy_g
            out[i, column] = d[i]
            out[_VX_P_ROW + i, column] = v[i]
        out[_AX_P_ROW, column] = a[0] + pending_ax
        out[_ATHETA_P_ROW, column] = a[2] + pending_atheta
        out[_FORCE_ROW, column] = force + pending_force
        out[STIFFNESS_ROW, column] = stiffness
        out[ANGLE_ROW, column] = newest * period + phase
        pending_ax = pending_atheta = pending_force = 0.0
    _store(d, rho, d_in)
    _store(v, rho, v_in)
    _store(a, rho, a_in)
    clock[0] = phase
    clock[1] = newest
    clock[2] = seg + 1
    clock[3] = ahead
    return splits
