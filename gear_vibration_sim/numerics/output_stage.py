"""Compiled output stage: the kernel's internal samples to the measured channels.

Every ``D``-th internal sample of the rows the kernel stores (``kernel.OUTPUT_ROWS``) is passed
through the anti-aliasing filter (``anti_alias.anti_alias_taps``), the channels that are exact
linear combinations of filtered rows are completed (see :func:`measure`), and the measurement
noise is added, drawn from the engine's generator in a fixed order, so the stream does not depend
on how a run is cut into calls.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit

from gear_vibration_sim.errors import ParameterError

from .channels import CHANNEL_NAMES, MEASURED_CHANNELS, VELOCITY_NAMES
from .kernel import ANGLE_ROW, GEOMETRY_FIELDS, OUTPUT_ROWS, STIFFNESS_ROW, gear_per_pinion, unpack_model

_R_BP, _R_BG = GEOMETRY_FIELDS.index("r_bp"), GEOMETRY_FIELDS.index("r_bg")

#: The channels ``measure`` produces, in order (``channels.MEASURED_CHANNELS``).
MEASURED = MEASURED_CHANNELS
#: The stored row each measured channel is filtered from; the others are derived from the
#: filtered rows (see ``measure``).
_STORED_ROW = {"pinion_x_m": "x_p", "pinion_y_m": "y_p", "pinion_theta_rad": "theta_p",
               "gear_x_m": "x_g", "gear_y_m": "y_g", "pinion_x_acc_m_s2": "ax_p",
               "pinion_theta_acc_rad_s2": "atheta_p", "mesh_force_N": "force",
               "pinion_x_vel_m_s": "vx_p", "pinion_y_vel_m_s": "vy_p",
               "pinion_theta_vel_rad_s": "vtheta_p", "gear_x_vel_m_s": "vx_g",
               "gear_y_vel_m_s": "vy_g"}
_MEASURED_SOURCE = tuple(OUTPUT_ROWS.index(_STORED_ROW[name]) if name in _STORED_ROW else -1
                         for name in MEASURED)
_NAMED = frozenset(CHANNEL_NAMES + VELOCITY_NAMES)
#: The measured channels each of the others is combined from (the formulas in ``measure``).
DERIVED_FROM: dict[str, tuple[str, ...]] = {
    "gear_theta_rad": ("pinion_theta_rad",),
    "gear_theta_acc_rad_s2": ("pinion_theta_acc_rad_s2",),
    "gear_theta_vel_rad_s": ("pinion_theta_vel_rad_s",),
    "pinion_y_acc_m_s2": ("pinion_y_vel_m_s", "pinion_y_m", "mesh_force_N"),
    "gear_y_acc_m_s2": ("gear_y_vel_m_s", "gear_y_m", "mesh_force_N"),
    "gear_x_acc_m_s2": ("pinion_x_acc_m_s2", "pinion_x_vel_m_s", "pinion_x_m", "gear_x_vel_m_s",
                        "gear_x_m"),
    "mesh_deflection_m": ("pinion_y_m", "gear_y_m", "pinion_theta_rad"),
}
# Positions in MEASURED of the channels ``measure`` reads or combines (numba reads module
# constants as compile-time values).
_X_P, _Y_P, _THETA_P = (MEASURED.index(n) for n in ("pinion_x_m", "pinion_y_m", "pinion_theta_rad"))
_X_G, _Y_G, _THETA_G = (MEASURED.index(n) for n in ("gear_x_m", "gear_y_m", "gear_theta_rad"))
_AX_P, _AY_P, _ATHETA_P = (MEASURED.index(n) for n in (
    "pinion_x_acc_m_s2", "pinion_y_acc_m_s2", "pinion_theta_acc_rad_s2"))
_AX_G, _AY_G, _ATHETA_G = (MEASURED.index(n) for n in (
    "gear_x_acc_m_s2", "gear_y_acc_m_s2", "gear_theta_acc_rad_s2"))
_DELTA, _FORCE = MEASURED.index("mesh_deflection_m"), MEASURED.index("mesh_force_N")
_VX_P, _VY_P, _VTHETA_P = (MEASURED.index(n) for n in (
    "pinion_x_vel_m_s", "pinion_y_vel_m_s", "pinion_theta_vel_rad_s"))
_VX_G, _VY_G, _VTHETA_G = (MEASURED.index(n) for n in (
    "gear_x_vel_m_s", "gear_y_vel_m_s", "gear_theta_vel_rad_s"))


@njit(cache=True, fastmath=True, error_model="numpy")
def measure(history, taps, first, step, n_out, model, geometry, noise_scale, rng, out, columns,
            wanted, filtered_rows):
    """The measured channels at every ``step``-th internal sample: anti-aliased, with noise.

    Fills ``out[k, columns[c]]`` for the channels ``c`` of ``MEASURED`` and then, in
    ``columns[-2:]``, the point samples of the stiffness and the angle, for ``k < n_out``.
    Only the channels ``wanted[c]`` are measured, the others are NaN; ``filtered_rows[c]`` says
    which stored rows to filter, those wanted and those a wanted channel is combined from
    (:func:`selection`). A channel is the same whatever else is wanted.
    A measured row is the linear-phase FIR ``sum_j taps[j] history[row, first + k step + j]``
    (``taps`` symmetric, so no reversal; the point samples are taken at its centre). The
    gear's rotation (its velocity, its acceleration) is a fixed multiple of the pinion's (no rigid
    rotation: ``w_2 theta_p + w_5 theta_g = 0``); the equation of motion holds at every internal
    sample, so the accelerations along the line of action are linear in filtered rows
    (``m_y a_y = -c_y v_y - k_y y -+ F``) and so is the gear's across it (the friction forces on
    the wheels are opposite: ``sum over the wheels of m a_x + c v_x + k x = 0``); delta is linear
    too. These are combined from the filtered rows, exactly, instead of filtered. Then
    ``noise_scale[c] N_kc`` is added, with the standard normal deviates ``N`` drawn from the
    NumPy generator ``rng`` sample by sample, channel by channel (the order of
    ``rng.standard_normal((n_out, len(MEASURED)))``), and only when some ``noise_scale`` is
    non-zero.
    """
    mass, k_s, c_s, _, _, rigid = unpack_model(model)
    r_bp, r_bg = geometry[_R_BP], geometry[_R_BG]
    rho = gear_per_pinion(rigid)
    n_taps = taps.shape[0]
    n_measured = len(_MEASURED_SOURCE)
    filtered = np.empty((n_measured, n_out))
    for c in range(n_measured):
        source = _MEASURED_SOURCE[c]
        if source < 0:
            continue
        row = filtered[c]
        if not filtered_rows[c]:
            row[:] = 0.0        # the combinations below stay finite; not output
            continue
        series = history[source]
        # Eight outputs per pass share the loads of the taps (slices, not indices, so that the
        # dot products vectorise). A last, partial pass repeats its last window: every output
        # goes through the same arithmetic, so the result does not depend on how a run is cut
        # into calls.
        last = n_out - 1
        for k in range(0, n_out, 8):
            b0, b1 = first + k * step, first + min(k + 1, last) * step
            b2, b3 = first + min(k + 2, last) * step, first + min(k + 3, last) * step
            b4, b5 = first + min(k + 4, last) * step, first + min(k + 5, last) * step
            b6, b7 = first + min(k + 6, last) * step, first + min(k + 7, last) * step
            w0, w1 = series[b0:b0 + n_taps], series[b1:b1 + n_taps]
            w2, w3 = series[b2:b2 + n_taps], series[b3:b3 + n_taps]
            w4, w5 = series[b4:b4 + n_taps], series[b5:b5 + n_taps]
            w6, w7 = series[b6:b6 + n_taps], series[b7:b7 + n_taps]
            a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 0.0
            for j in range(n_taps):
                tap = taps[j]
                a0 += tap * w0[j]
                a1 += tap * w1[j]
                a2 += tap * w2[j]
                a3 += tap * w3[j]
                a4 += tap * w4[j]
                a5 += tap * w5[j]
                a6 += tap * w6[j]
                a7 += tap * w7[j]
            sums = (a0, a1, a2, a3, a4, a5, a6, a7)
            for i in range(min(8, n_out - k)):
                row[k + i] = sums[i]
    f = filtered
    for k in range(n_out):
        force = f[_FORCE, k]
        f[_THETA_G, k] = rho * f[_THETA_P, k]
        f[_ATHETA_G, k] = rho * f[_ATHETA_P, k]
        f[_VTHETA_G, k] = rho * f[_VTHETA_P, k]
        f[_AY_P, k] = -(c_s[1] * f[_VY_P, k] + k_s[1] * f[_Y_P, k] + force) / mass[1]
        f[_AY_G, k] = -(c_s[4] * f[_VY_G, k] + k_s[4] * f[_Y_G, k] - force) / mass[4]
        f[_AX_G, k] = -(mass[0] * f[_AX_P, k] + c_s[0] * f[_VX_P, k] + k_s[0] * f[_X_P, k]
                        + c_s[3] * f[_VX_G, k] + k_s[3] * f[_X_G, k]) / mass[3]
        f[_DELTA, k] = f[_Y_P, k] - f[_Y_G, k] + r_bp * f[_THETA_P, k] - r_bg * f[_THETA_G, k]
    noisy = np.any(noise_scale != 0.0)
    deviates = rng.standard_normal(n_out * n_measured if noisy else 0)
    centre = first + (n_taps - 1) // 2
    for k in range(n_out):
        record = out[k]
        for c in range(n_measured):
            if not wanted[c]:
                record[columns[c]] = np.nan
            elif noisy:
                record[columns[c]] = filtered[c, k] + noise_scale[c] * deviates[k * n_measured + c]
            else:
                record[columns[c]] = filtered[c, k]
        sample = centre + k * step
        record[columns[n_measured]] = history[STIFFNESS_ROW, sample]
        record[columns[n_measured + 1]] = history[ANGLE_ROW, sample]


@dataclass(frozen=True, eq=False)
class Selection:
    """The measured channels :func:`measure` gives (``wanted``) and the stored rows it filters
    for them (``filtered_rows``), both boolean over ``MEASURED``."""

    wanted: np.ndarray
    filtered_rows: np.ndarray


@functools.lru_cache(maxsize=16)
def selection(names: frozenset[str] | None = None) -> Selection:
    """What :func:`measure` computes to give the channels ``names`` (None: all), of
    ``CHANNEL_NAMES`` and ``VELOCITY_NAMES``; those not measured (the index, the time, the angle
    and the stiffness, model state) are given whatever is asked.

    Raises
    ------
    ParameterError
        If a name is not one of those.
    """
    if names is None:
        names = frozenset(MEASURED)
    if not names <= _NAMED:
        raise ParameterError("channels", sorted(names - _NAMED, key=repr)[0],
                             f"names of {', '.join(CHANNEL_NAMES + VELOCITY_NAMES)}")
    needed = set(names)
    for name in names:
        needed.update(DERIVED_FROM.get(name, ()))
    return Selection(_flags(name in names for name in MEASURED),
                     _flags(name in needed for name in MEASURED))


def _flags(values) -> np.ndarray:
    """A read-only boolean array (the selections are cached and shared)."""
    flags = np.fromiter(values, dtype=np.bool_)
    flags.flags.writeable = False
    return flags
