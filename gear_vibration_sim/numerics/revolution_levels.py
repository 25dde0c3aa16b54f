"""Overall vibration levels per pinion revolution: RMS, peak and crest factor of a channel.

These are the classic overall condition indicators of a vibration signal (e.g. Randall,
*Vibration-based Condition Monitoring*, 2011, sec. 5.2; ISO 13373-1): over the samples
``x_1 .. x_n`` of one revolution,

* ``rms = sqrt(mean(x_i^2))`` (about zero, not about the mean, so the static mesh deflection
  counts in ``mesh_deflection_m``'s level as it does in its peak);
* ``peak = max |x_i|``;
* ``crest_factor = peak / rms`` (NaN for a signal that is zero throughout, e.g. ``x`` with no
  friction, where it is undefined).

A revolution runs from the first sample at or after one tach pulse (the nominal pinion angle
wrapping to 0) to the last sample before the next, so each sample belongs to exactly one
revolution; a revolution is complete when the next pulse is seen. They are computed on the
full-band samples, so the mesh-frequency vibration is in them, not averaged away. They are what a
person watching a dashboard reads at a glance, not a crack detector: in this model the
accelerations' peaks come from the mesh-stiffness jumps at tooth entry and exit, which every
tooth has, and a root crack changes them little; the cracked tooth's extra compliance shows in
the peak mesh deflection. Detection is the monitor's residual analysis (``gear_monitor``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numba import njit

from gear_vibration_sim.errors import ParameterError

from .channels import CHANNEL_INDEX, CHANNEL_NAMES

#: Channels whose levels the simulator publishes: each wheel's three accelerations and the mesh
#: deflection delta (its peak is the largest tooth deflection of the revolution).
LEVEL_CHANNELS: tuple[str, ...] = (
    "pinion_x_acc_m_s2", "pinion_y_acc_m_s2", "pinion_theta_acc_rad_s2",
    "gear_x_acc_m_s2", "gear_y_acc_m_s2", "gear_theta_acc_rad_s2",
    "mesh_deflection_m",
)
#: The levels of one channel, in this order.
LEVEL_NAMES: tuple[str, ...] = ("rms", "peak", "crest_factor")


def overall_levels(samples: np.ndarray) -> np.ndarray:
    """RMS, peak and crest factor of each column of ``samples`` (shape ``(n, channels)``, ``n >= 1``).

    Returns
    -------
    ndarray, shape (channels, 3)
        One row per column, in the order of :data:`LEVEL_NAMES`.
    """
    samples = np.asarray(samples, dtype=np.float64)
    sum_squares, peak = np.zeros(samples.shape[1]), np.zeros(samples.shape[1])
    _accumulate(samples, np.arange(samples.shape[1]), 0, len(samples), sum_squares, peak)
    levels = np.empty((samples.shape[1], len(LEVEL_NAMES)))
    _fill_levels(sum_squares, peak, len(samples), levels)
    return levels


@njit(cache=True, error_model="numpy")
def _accumulate(columns, picked, start, stop, sum_squares, peak):
    """Add the rows ``start .. stop - 1`` of ``columns[:, picked]`` to each picked column's sum
    of squares and peak magnitude, row after row (so sums carried from block to block make the
    same additions, in the same order, as one sum over the whole revolution; no fastmath, which
    could reorder them). A NaN sample makes its column's sum and peak NaN."""
    for row in range(start, stop):
        for c in range(picked.size):
            x = columns[row, picked[c]]
            sum_squares[c] += x * x
            magnitude = abs(x)
            if magnitude > peak[c] or magnitude != magnitude:
                peak[c] = magnitude


@njit(cache=True, error_model="numpy")
def _fill_levels(sum_squares, peak, count, levels):
    """``levels[c] = (rms, peak, crest factor)`` of each column from its sum of squares and peak
    over ``count`` samples (the crest factor NaN where the RMS is not positive)."""
    for c in range(sum_squares.size):
        rms = np.sqrt(sum_squares[c] / count)
        levels[c, 0] = rms
        levels[c, 1] = peak[c]
        levels[c, 2] = peak[c] / rms if rms > 0.0 else np.nan


@njit(cache=True, error_model="numpy")
def _add_block(columns, picked, positions, sum_squares, peak, progress, levels):
    """Carry the revolution in progress (its sums, ``progress[0]`` samples, ``progress[1]`` = 1
    once a pulse has been seen) through one block whose revolutions start at ``positions``;
    the levels of each revolution completed go to ``levels[k]``. Returns how many there were."""
    completed = 0
    start = 0
    for position in positions:
        if progress[1]:
            _accumulate(columns, picked, start, position, sum_squares, peak)
            progress[0] += position - start
            _fill_levels(sum_squares, peak, progress[0], levels[completed])
            completed += 1
        sum_squares[:] = 0.0
        peak[:] = 0.0
        progress[0] = 0
        progress[1] = 1
        start = position
    if progress[1]:
        _accumulate(columns, picked, start, columns.shape[0], sum_squares, peak)
        progress[0] += columns.shape[0] - start
    return completed


class RevolutionLevels:
    """Levels of :data:`LEVEL_CHANNELS` per revolution, from consecutive sample blocks.

    It carries the sums of the revolution in progress across blocks (sum of squares, peak,
    count), not its samples; a revolution that started before the first pulse seen (a run that
    does not start at angle 0) is never reported. The levels of a revolution do not depend on
    how the run is cut into blocks, bit for bit, and are those :func:`overall_levels` gives for
    all its samples together: both add the samples one after the other (``_accumulate``), so
    a sum carried into the next block continues the same additions in the same order.

    Parameters
    ----------
    channels : sequence of str
        Channels to follow (default :data:`LEVEL_CHANNELS`).
    """

    def __init__(self, channels: Sequence[str] = LEVEL_CHANNELS):
        self.channels = tuple(channels)
        self._columns = np.array([CHANNEL_INDEX[name] for name in self.channels])
        self.reset()

    def add(self, columns: np.ndarray, pulse_positions: Sequence[int]) -> np.ndarray:
        """Take one block and return the levels of the revolutions it completes.

        Parameters
        ----------
        columns : ndarray, shape (n, all channels)
            The block's samples, columns in :data:`~.channels.CHANNEL_NAMES` order.
        pulse_positions : sequence of int
            Positions in the block of the first sample of each revolution that starts in it
            (the first sample at or after a tach pulse), increasing.

        Returns
        -------
        ndarray, shape (len(pulse_positions) or one less, channels, 3)
            Levels of each revolution that ends before one of the pulses, in time order:
            revolution ``k`` ends at pulse ``k + 1`` (one less row when the block holds the
            first pulse ever seen).

        Raises
        ------
        ParameterError
            If ``columns`` is not a table of every channel or the positions are not increasing
            within the block (the compiled sums read the rows unchecked).
        """
        if columns.ndim != 2 or columns.shape[1] != len(CHANNEL_NAMES):
            raise ParameterError("columns", f"shape {columns.shape}",
                                 f"(samples, {len(CHANNEL_NAMES)}): every channel of CHANNEL_NAMES")
        bounds = [-1, *pulse_positions, len(columns)]
        if any(not before < after for before, after in zip(bounds, bounds[1:])):
            raise ParameterError("pulse_positions", list(pulse_positions),
                                 f"increasing positions in [0, {len(columns)})")
        positions = np.asarray(pulse_positions, dtype=np.int64)
        levels = np.empty((len(positions), len(self.channels), len(LEVEL_NAMES)))
        completed = _add_block(columns, self._columns, positions, self._sum_squares, self._peak,
                               self._progress, levels)
        return levels[:completed]

    def reset(self) -> None:
        """Forget the revolution in progress: after blocks that were not added, the next
        revolution reported is the first that starts at a pulse seen after this."""
        self._sum_squares = np.zeros(len(self.channels))
        self._peak = np.zeros(len(self.channels))
        self._progress = np.zeros(2, dtype=np.int64)     # samples so far, a pulse seen
