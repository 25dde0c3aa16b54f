"""Band-limited interpolation of a uniformly sampled signal at given values of a monotone abscissa.

The sample position of each target is found by linear interpolation of the abscissa (the unwrapped
shaft angle, exact at constant speed between two samples), and the signal is evaluated there with
a Kaiser-windowed sinc kernel of ``2 SINC_HALF_WIDTH`` taps, tabulated at ``SINC_PHASES``
fractional positions (see :mod:`gear_monitor.detection.resampling` for why not linear
interpolation of the signal). The weighted sums are compiled (numba): gathering a row of the
table and a window of samples per target is what the vectorised form spent its time on.
"""


from __future__ import annotations

import numpy as np
from numba import njit

from gear_monitor.errors import SignalShapeError


def _interpolation_table(half_width: int, phases: int, beta: float,
                         cutoff: float) -> np.ndarray:
    """Kaiser-windowed sinc weights, row ``p`` for the fractional position ``p / phases``.

    ``cutoff`` is the low-pass edge in cycles per sample. Columns are the samples
    ``floor(u) - W + 1 .. floor(u) + W``; rows are normalised to a sum of one so that a constant
    is interpolated exactly. The Kaiser window is shifted to reach zero at ``|d| = W``, so that
    the row for a fraction of 1 equals the row for 0 one sample on (no jump as ``u`` crosses a
    sample).
    """
    offsets = np.arange(-half_width + 1, half_width + 1)
    distance = np.arange(phases + 1)[:, None] / phases - offsets[None, :]
    kaiser = np.i0(beta * np.sqrt(np.clip(1.0 - (distance / half_width) ** 2, 0.0, None)))
    window = (kaiser - 1.0) / (np.i0(beta) - 1.0)
    weights = 2.0 * cutoff * np.sinc(2.0 * cutoff * distance) * window
    return weights / weights.sum(axis=1, keepdims=True)


#: Half-width W (samples) of the band-limited interpolation kernel (2 W taps).
SINC_HALF_WIDTH = 16
#: Kaiser window parameter and low-pass edge (cycles per sample) of the kernel: flat (0.1 dB) to
#: 0.40 fs, -4 dB at 0.45 fs, -24 dB at 0.5 fs, below -70 dB from 0.55 fs. Content between 0.45
#: and 0.55 fs is ambiguous after sampling at fs; attenuating it keeps its images out of the grid.
SINC_KAISER_BETA = 7.2
SINC_CUTOFF = 0.46
#: Where the kernel's rejection reaches -70 dB, cycles per sample: content below it survives
#: resampling, so a revolution of ``S`` samples resampled onto ``P < S`` points folds orders up
#: to ``SINC_STOP * S`` back down to ``P - SINC_STOP * S``.
SINC_STOP = 0.55
#: Fractional positions are rounded to 1/SINC_PHASES of a sample: a timing error below 2.5e-4
#: sample, -64 dB at 0.4 fs; a table of 0.5 MB still fits the cache (twice the phases made the
#: sums slower).
SINC_PHASES = 2048
_SINC_TABLE = _interpolation_table(SINC_HALF_WIDTH, SINC_PHASES, SINC_KAISER_BETA, SINC_CUTOFF)


def band_limited_interpolation(abscissa: np.ndarray, values: np.ndarray,
                               targets: np.ndarray) -> np.ndarray:
    """``values`` at the ``targets`` of the monotone ``abscissa``, by the windowed-sinc kernel.

    The fractional sample position ``u`` of a target is ``np.interp(target, abscissa,
    arange(n))``; the value is the kernel's ``2 SINC_HALF_WIDTH``-tap weighted sum of the samples
    ``floor(u) - SINC_HALF_WIDTH + 1 .. floor(u) + SINC_HALF_WIDTH``, the row of the fraction
    ``u - floor(u)`` rounded to ``1 / SINC_PHASES``.

    Parameters
    ----------
    abscissa : ndarray, shape (n,)
        Strictly increasing abscissa of the samples (e.g. the unwrapped angle, rad).
    values : ndarray, shape (n,)
        The samples.
    targets : ndarray, shape (m,)
        Abscissae to evaluate at. Every target needs ``SINC_HALF_WIDTH`` samples on each side of
        its position (the callers keep them so).

    Returns
    -------
    ndarray, shape (m,)

    Raises
    ------
    SignalShapeError
        If ``values`` is not as long as ``abscissa`` or a target lacks those samples (the
        compiled sums read the samples unchecked).
    """
    if values.shape != abscissa.shape:
        raise SignalShapeError(f"band_limited_interpolation: {values.size} values for "
                               f"{abscissa.size} abscissae")
    positions = np.interp(targets, abscissa, np.arange(abscissa.size, dtype=np.float64))
    if positions.size and not (positions.min() >= SINC_HALF_WIDTH - 1
                               and positions.max() < abscissa.size - SINC_HALF_WIDTH):
        raise SignalShapeError(f"band_limited_interpolation: every target needs {SINC_HALF_WIDTH} "
                               f"samples on each side; positions {positions.min():g} .. "
                               f"{positions.max():g} of {abscissa.size} samples")
    result = np.empty(positions.size)
    _weighted_sums(positions, np.ascontiguousarray(values, dtype=np.float64), _SINC_TABLE, result)
    return result


def load_compiled_kernel() -> None:
    """Have numba load the compiled sums now, not at the first revolution.

    Its first call loads numba's compiler, seconds on a busy machine. A node calls this once its
    subscriptions exist, so that the first blocks wait in their history meanwhile instead of
    behind a stalled callback, and its start-up figures hold the cost."""
    abscissa = np.arange(2.0 * SINC_HALF_WIDTH + 2.0)
    band_limited_interpolation(abscissa, np.zeros(abscissa.size), np.array([SINC_HALF_WIDTH + 0.5]))


@njit(cache=True, fastmath=True, error_model="numpy")
def _weighted_sums(positions, values, table, out):
    """``out[m]``: the kernel row of the fraction of ``positions[m]`` times the samples around it
    (each target's own sum, in a fixed order: the result does not depend on how targets are
    grouped into calls)."""
    width = 2 * SINC_HALF_WIDTH
    for m in range(positions.size):
        base = int(positions[m])                  # floor: positions are >= 0
        row = table[int(np.rint((positions[m] - base) * SINC_PHASES))]
        first = base - (SINC_HALF_WIDTH - 1)
        total = 0.0
        for k in range(width):
            total += row[k] * values[first + k]
        out[m] = total
