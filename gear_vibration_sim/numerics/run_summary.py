"""The figures ``gear-sim simulate`` reports for a run, accumulated block by block.

Over the samples after the start-up transient (the last sample when the run is shorter):

* ``max_mesh_displacement_m``: the largest mesh deflection delta (eq. 27), the quantity of the
  paper's Figs. 10-12;
* ``max_abs_pinion_y_m``: the largest pinion displacement along the line of action;
* ``rms_pinion_y_acc_m_s2``: the RMS of the pinion acceleration along the line of action;
* ``impact_period_s``: the dominant repetition period of the crack's impacts, 0 for a healthy
  pinion. The mesh residual is delta minus its mesh-synchronous average (the mean over the run
  of each of :data:`MESH_PHASE_BINS` bins of the mesh-period phase of the nominal pinion
  angle), which removes the regular meshing vibration every tooth makes; the period is the lag
  of its largest autocorrelation between two mesh periods and half the analysed span.

The analysed span of the impact period is the last :data:`IMPACT_SPAN_REVOLUTIONS` nominal
revolutions of the run (all of a shorter run), so that a summary costs bounded memory and time
however long the run: the impacts recur once a revolution, and a span of many revolutions
resolves that lag with room to spare. The other figures and the bin means cover the whole run.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .channels import CHANNEL_INDEX

#: Phase bins of the mesh period in the mesh-synchronous average.
MESH_PHASE_BINS = 64
#: Nominal revolutions at the end of the run whose mesh residual the impact period is found in.
IMPACT_SPAN_REVOLUTIONS = 32

_DELTA = CHANNEL_INDEX["mesh_deflection_m"]
_PINION_Y = CHANNEL_INDEX["pinion_y_m"]
_PINION_Y_ACC = CHANNEL_INDEX["pinion_y_acc_m_s2"]
_ANGLE = CHANNEL_INDEX["pinion_angle_rad"]


class RunSummary:
    """The report's figures of the blocks added so far (see the module docstring).

    Parameters
    ----------
    sample_rate : float
        Of the blocks, Hz.
    speed_rpm : float
        Nominal pinion speed (the mesh period and the analysed span).
    pinion_teeth : int
    cracked : bool
        Whether the pinion has a crack (the impact period of a healthy one is 0).
    transient_s : float
        Leading time left out.
    """

    def __init__(self, *, sample_rate: float, speed_rpm: float, pinion_teeth: int, cracked: bool,
                 transient_s: float):
        self._sample_rate = float(sample_rate)
        self._mesh_period_s = 60.0 / (speed_rpm * pinion_teeth)
        self._mesh_period_rad = 2.0 * math.pi / pinion_teeth
        self._cracked = cracked
        self._span = max(1, math.ceil(IMPACT_SPAN_REVOLUTIONS * 60.0 / speed_rpm * self._sample_rate))
        self._to_skip = int(round(transient_s * self._sample_rate))
        self._settled = 0
        self._last_row: np.ndarray | None = None
        self._max_delta = self._max_abs_y = -math.inf
        self._sum_squares = 0.0
        self._bin_counts = np.zeros(MESH_PHASE_BINS)
        self._bin_sums = np.zeros(MESH_PHASE_BINS)
        self._tail: deque[tuple[np.ndarray, np.ndarray]] = deque()   # (phase bins, delta)
        self._tail_samples = 0

    def add(self, columns: np.ndarray) -> None:
        """Take the next block's samples, ``(n, channels)`` in ``CHANNEL_NAMES`` order."""
        if len(columns) == 0:
            return
        self._last_row = np.array(columns[-1])
        skipped = min(self._to_skip, len(columns))
        self._to_skip -= skipped
        settled = columns[skipped:]
        if len(settled) == 0:
            return
        self._take(settled)

    def _take(self, settled: np.ndarray) -> None:
        self._settled += len(settled)
        delta = settled[:, _DELTA]
        self._max_delta = max(self._max_delta, float(delta.max()))
        self._max_abs_y = max(self._max_abs_y, float(np.abs(settled[:, _PINION_Y]).max()))
        acceleration = settled[:, _PINION_Y_ACC]
        self._sum_squares += float(np.dot(acceleration, acceleration))
        if not self._cracked:
            return
        phase = np.mod(settled[:, _ANGLE], self._mesh_period_rad) / self._mesh_period_rad
        phase_bin = np.minimum((phase * MESH_PHASE_BINS).astype(np.intp), MESH_PHASE_BINS - 1)
        self._bin_counts += np.bincount(phase_bin, minlength=MESH_PHASE_BINS)
        self._bin_sums += np.bincount(phase_bin, weights=delta, minlength=MESH_PHASE_BINS)
        self._tail.append((phase_bin, delta.copy()))      # not a view that holds the block
        self._tail_samples += len(delta)
        while self._tail_samples - len(self._tail[0][1]) >= self._span:
            self._tail_samples -= len(self._tail.popleft()[1])

    def impact_period_s(self) -> float:
        """Dominant repetition period of the crack impacts in the analysed span, s (0 if healthy)."""
        if not self._cracked or self._settled == 0:
            return 0.0
        phase_bin = np.concatenate([bins for bins, _ in self._tail])[-self._span:]
        delta = np.concatenate([values for _, values in self._tail])[-self._span:]
        means = self._bin_sums / np.maximum(self._bin_counts, 1)
        residual = delta - means[phase_bin]
        residual -= residual.mean()
        n = residual.size
        spectrum = np.fft.rfft(residual, 2 * n)
        autocorrelation = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
        low = int(math.ceil(2 * self._mesh_period_s * self._sample_rate))
        high = n // 2
        if high <= low:
            return 0.0
        return (low + int(np.argmax(autocorrelation[low:high]))) / self._sample_rate

    def as_dict(self) -> dict[str, float]:
        """The four figures (SI)."""
        if self._settled == 0:
            if self._last_row is None:
                raise ValueError("the run summary has no samples")
            row = self._last_row              # a run within the transient: its last sample
            return {"max_mesh_displacement_m": float(row[_DELTA]),
                    "max_abs_pinion_y_m": abs(float(row[_PINION_Y])),
                    "rms_pinion_y_acc_m_s2": abs(float(row[_PINION_Y_ACC])),
                    "impact_period_s": 0.0}
        return {
            "max_mesh_displacement_m": self._max_delta,
            "max_abs_pinion_y_m": self._max_abs_y,
            "rms_pinion_y_acc_m_s2": math.sqrt(self._sum_squares / self._settled),
            "impact_period_s": self.impact_period_s(),
        }
