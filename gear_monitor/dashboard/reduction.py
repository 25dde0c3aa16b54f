"""What the dashboard shows of one gearbox, reduced from its block stream (pure numpy, no ROS).

The browser never receives the 20 kHz samples. For the gearbox it displays the server keeps:

* the last second of the monitored channel, drawn as a **min/max envelope**: the second is cut
  into ``C`` columns (one per pixel column of the chart) and each column carries the smallest
  and the largest sample it covers, so an impact one sample long still reaches its full height
  (the decimation used by oscilloscopes' peak-detect mode);
* its **amplitude spectrum** (Hann window, scaled so a sinusoid of amplitude ``A`` shows ``A``)
  reduced to at most ``B`` bins by keeping the largest amplitude of each group of FFT bins, with
  the mesh-frequency harmonics ``k Z f_s`` and the shaft sidebands ``k Z f_s +- j f_s`` marked,
  ``Z`` the pinion tooth count and ``f_s`` the pinion shaft frequency measured from the
  ``pinion_angle_rad`` channel;
* the **synchronous average** of the last ``N`` revolutions, the healthy baseline average and
  their difference, the residual of Ren et al. (2022, Machines 10, 664, section 4.3), computed
  with the monitor's own resampler (:class:`~gear_monitor.detection.resampling.RevolutionResampler`)
  and window means (:func:`~gear_monitor.detection.synchronous_average.window_means`).
"""

from __future__ import annotations

import base64
import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.resampling import TWO_PI, RevolutionResampler
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.sample_block import BlockFormatError, SampleBlock
from gear_vibration_sim.units import NS_PER_S
from gear_vibration_sim.validation import require_int, require_range

#: Samples held before they are resampled in one call (0.2 s at 20 kHz).
RESAMPLE_BATCH = 4000
#: Channels every block must carry besides the displayed one.
_TIME, _ANGLE, _INDEX = "time_s", "pinion_angle_rad", "sample_index"


def minmax_envelope(values: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest sample of each of ``columns`` consecutive, equal slices of ``values``.

    Column ``c`` covers samples ``floor(c n / C)`` to ``floor((c + 1) n / C) - 1``; with fewer
    samples than columns there is one column per sample.

    Returns
    -------
    (ndarray, ndarray)
        Minima and maxima, one per column (empty for no samples).
    """
    values = np.asarray(values, dtype=np.float64)
    n = values.size
    if n == 0:
        return np.empty(0), np.empty(0)
    columns = min(require_int("columns", columns, 1), n)
    starts = (np.arange(columns) * n) // columns
    return np.minimum.reduceat(values, starts), np.maximum.reduceat(values, starts)


def amplitude_spectrum(values: np.ndarray, sample_rate_hz: float) -> tuple[np.ndarray, float]:
    """Single-sided amplitude spectrum of ``values`` with a Hann window.

    Scaled by ``2 / sum(w)`` so that a sinusoid of amplitude ``A`` on a bin shows ``A`` (the DC
    bin by ``1 / sum(w)``); the mean is removed first, so DC shows 0.

    Returns
    -------
    (ndarray, float)
        Amplitudes of bins ``0 .. n // 2`` and the bin spacing in Hz.
    """
    values = np.asarray(values, dtype=np.float64)
    n = values.size
    if n < 2:
        return np.zeros(1), 0.0
    window = _hann(n)
    amplitude = np.abs(np.fft.rfft((values - values.mean()) * window)) * (2.0 / window.sum())
    amplitude[0] *= 0.5
    return amplitude, sample_rate_hz / n


@functools.lru_cache(maxsize=4)
def _hann(n: int) -> np.ndarray:
    return np.hanning(n)


def peak_bins(amplitude: np.ndarray, bins: int) -> tuple[np.ndarray, int]:
    """The largest amplitude of each group of ``g = ceil(len / bins)`` consecutive bins.

    Returns
    -------
    (ndarray, int)
        At most ``bins`` values, and ``g`` (display bin ``i`` covers FFT bins ``i g .. i g + g - 1``).
    """
    group = max(1, math.ceil(amplitude.size / require_int("bins", bins, 1)))
    return np.maximum.reduceat(amplitude, np.arange(0, amplitude.size, group)), group


def mesh_marks(shaft_hz: float, teeth: int, max_hz: float,
               sidebands: int = 2) -> tuple[list[float], list[float]]:
    """Mesh harmonics ``k Z f_s`` and their sidebands ``k Z f_s +- j f_s`` (``j = 1..sidebands``)
    below ``max_hz``.

    Returns
    -------
    (list of float, list of float)
        Harmonic frequencies and sideband frequencies, Hz.
    """
    if not (math.isfinite(shaft_hz) and shaft_hz > 0.0):
        return [], []
    mesh_hz = teeth * shaft_hz
    harmonics = [k * mesh_hz for k in range(1, int(max_hz // mesh_hz) + 1)]
    bands = [f + sign * j * shaft_hz for f in harmonics for j in range(1, sidebands + 1)
             for sign in (-1.0, 1.0)]
    return harmonics, [f for f in bands if 0.0 < f < max_hz]


#: The monitor's defaults, which the dashboard's averages follow unless told otherwise.
_MONITOR = DetectorConfig()


@dataclass(frozen=True)
class DashboardConfig:
    """Settings of the reduction for display.

    Parameters
    ----------
    channel : str
        Block channel shown (the monitor's default, ``pinion_y_acc_m_s2``).
    pinion_teeth : int
        ``Z``, mesh frequency in shaft orders (the paper's pinion has 25 teeth).
    waveform_seconds : float
        Length of the waveform shown, s; also the spectrum's record length.
    waveform_columns : int
        Envelope columns of the waveform.
    spectrum_bins : int
        Most spectrum values sent.
    points_per_revolution : int
        Angle points of a resampled revolution.
    window_revolutions : int
        Revolutions averaged into the synchronous average shown.
    settle_revolutions, baseline_revolutions : int
        Revolutions skipped at the start of the stream, then averaged into the baseline when no
        baseline average is given (the monitor's defaults).
    """

    channel: str = _MONITOR.channel
    pinion_teeth: int = 25
    waveform_seconds: float = 1.0
    waveform_columns: int = 1000
    spectrum_bins: int = 2000
    points_per_revolution: int = _MONITOR.points_per_revolution
    window_revolutions: int = _MONITOR.window_revolutions
    settle_revolutions: int = _MONITOR.settle_revolutions
    baseline_revolutions: int = _MONITOR.baseline_revolutions

    def __post_init__(self) -> None:
        require_int("pinion_teeth", self.pinion_teeth, 1, 10000)
        require_range("waveform_seconds", self.waveform_seconds, 0.05, 10.0, unit="s")
        require_int("waveform_columns", self.waveform_columns, 10, 10000)
        require_int("spectrum_bins", self.spectrum_bins, 10, 100000)
        require_int("points_per_revolution", self.points_per_revolution, 8, 1 << 16)
        require_int("window_revolutions", self.window_revolutions, 1, 100000)
        require_int("settle_revolutions", self.settle_revolutions, 0, 10**7)
        require_int("baseline_revolutions", self.baseline_revolutions, 1, 10**7)


class GearboxView:
    """The displayed state of one gearbox, fed with its decoded blocks in stream order.

    Parameters
    ----------
    config : DashboardConfig
    baseline_average : ndarray, optional
        Regular signal to compare against (e.g. a monitor baseline file's ``average``); without
        it the baseline is the average of the first ``baseline_revolutions`` revolutions after
        ``settle_revolutions``.
    """

    def __init__(self, config: DashboardConfig, baseline_average: np.ndarray | None = None):
        self.config = config
        points = config.points_per_revolution
        if baseline_average is not None and np.shape(baseline_average) != (points,):
            raise ParameterError("baseline_average", f"shape {np.shape(baseline_average)}",
                                 f"({points},) (points_per_revolution)")
        self._resampler = RevolutionResampler(points)
        self._recent: deque[np.ndarray] = deque(maxlen=config.window_revolutions)
        self._baseline = None if baseline_average is None else np.array(baseline_average, float)
        self._baseline_sum = np.zeros(points)
        self._baseline_count = 0
        self._seen_revolutions = 0
        self._pending: list[tuple[np.ndarray, ...]] = []
        self._pending_samples = 0
        self.sample_rate_hz = math.nan
        self.blocks = 0
        self.samples = 0
        self.stream_events = 0
        self.last_stamp_ns: int | None = None
        self._capacity = 0
        self._ring = np.empty((2, 0))
        self._filled = 0
        self._end = 0
        self._last_angle = math.nan

    @property
    def baseline_learned(self) -> bool:
        return self._baseline is not None

    def restart(self) -> None:
        """Forget the waveform and the revolutions since the last block (the subscription was
        paused); the baseline, or its learning progress, is kept."""
        self._resampler.reset()
        self._recent.clear()
        self._pending.clear()
        self._pending_samples = 0
        self._filled = 0
        self._end = 0
        self._last_angle = math.nan

    @property
    def baseline_progress(self) -> tuple[int, int]:
        """Revolutions averaged into the baseline so far, and how many it needs."""
        if self._baseline is not None and self._baseline_count == 0:
            return self.config.baseline_revolutions, self.config.baseline_revolutions
        return self._baseline_count, self.config.baseline_revolutions

    def push(self, block: SampleBlock) -> None:
        """Add one block.

        Raises
        ------
        BlockFormatError
            If the block lacks the displayed channel, ``time_s``, ``pinion_angle_rad`` or
            ``sample_index``.
        """
        try:
            times, angle, index, values = (block.column(name) for name in
                                           (_TIME, _ANGLE, _INDEX, self.config.channel))
        except KeyError as error:
            raise BlockFormatError(error.args[0]) from None
        if times.size == 0:
            return
        if times.size > 1:
            rate = (times.size - 1) / (times[-1] - times[0]) if times[-1] > times[0] else math.nan
            # Stamps are rounded: only a real change of rate (a restarted stream) resizes.
            if math.isfinite(rate) and not abs(rate - self.sample_rate_hz) <= 1e-6 * rate:
                self._resize(rate)
        elif self._capacity == 0:
            return
        self.blocks += 1
        self.samples += times.size
        self.last_stamp_ns = block.stamp_ns
        self._append(values, self._angle_steps(angle))
        self._pending.append((block.stamp_ns / NS_PER_S + (times - times[0]), angle.copy(),
                              values.copy(), index.copy()))
        self._pending_samples += times.size
        if self._pending_samples >= RESAMPLE_BATCH:
            self._resample()

    def _resample(self) -> None:
        """Feed the blocks held to the resampler (batched: a call per block costs more)."""
        if not self._pending:
            return
        columns = [np.concatenate(parts) for parts in zip(*self._pending)]
        self._pending.clear()
        self._pending_samples = 0
        result = self._resampler.push(*columns)
        self.stream_events += len(result.events)
        if result.events:
            self._recent.clear()
        for revolution in result.revolutions.samples:
            self._add_revolution(revolution)

    def _resize(self, rate_hz: float) -> None:
        """A new sample rate (first block, or a restarted stream at another rate)."""
        self.sample_rate_hz = rate_hz
        capacity = self._capacity = max(2, round(self.config.waveform_seconds * rate_hz))
        # Rows: the channel and the pinion angle step to each sample. Every sample is held at
        # ring position p and at p + capacity, so the last second is one slice (no copy).
        self._ring = np.zeros((2, 2 * capacity))
        self._filled = 0
        self._end = 0
        self._last_angle = math.nan

    def _angle_steps(self, angle: np.ndarray) -> np.ndarray:
        """The angle advance to each sample from the one before, wrapped to [0, 2 pi) (NaN for
        the first sample of a stream)."""
        steps = np.empty(angle.size)
        steps[0] = angle[0] - self._last_angle
        np.subtract(angle[1:], angle[:-1], out=steps[1:])
        self._last_angle = angle[-1]
        return np.mod(steps, TWO_PI, out=steps)

    def _append(self, values: np.ndarray, steps: np.ndarray) -> None:
        capacity = self._capacity
        n = min(values.size, capacity)
        first = self._end
        stop = first + n                                # <= 2 capacity - 1
        rows = self._ring
        rows[0, first:stop], rows[1, first:stop] = values[-n:], steps[-n:]
        low = min(stop, capacity)                       # positions below capacity ...
        rows[:, first + capacity:low + capacity] = rows[:, first:low]
        if stop > capacity:                             # ... and those past it, mirrored
            rows[:, :stop - capacity] = rows[:, capacity:stop]
        self._end = stop % capacity
        self._filled = min(self._filled + n, capacity)

    def _add_revolution(self, revolution: np.ndarray) -> None:
        self._seen_revolutions += 1
        self._recent.append(revolution)
        if self._baseline is None and self._seen_revolutions > self.config.settle_revolutions:
            self._baseline_sum += revolution
            self._baseline_count += 1
            if self._baseline_count == self.config.baseline_revolutions:
                self._baseline = self._baseline_sum / self._baseline_count

    def last_samples(self) -> tuple[np.ndarray, np.ndarray]:
        """The last ``waveform_seconds`` of the channel and the angle steps to its samples
        (:meth:`_angle_steps`), oldest first; read-only views of the ring."""
        stop = self._end + self._capacity
        window = self._ring[:, stop - self._filled:stop]
        window.flags.writeable = False
        return window[0], window[1]

    def shaft_hz(self, steps: np.ndarray) -> float:
        """Mean pinion shaft frequency over the samples of :meth:`last_samples`, from their
        angle ``steps``, Hz (the step to the oldest sample reaches outside them)."""
        if steps.size < 2 or not math.isfinite(self.sample_rate_hz):
            return math.nan
        return float(steps[1:].mean() / TWO_PI * self.sample_rate_hz)

    def snapshot(self) -> dict:
        """Everything the gearbox view draws: numbers JSON-ready (NaN as ``None``), chart arrays
        :func:`packed`."""
        config = self.config
        self._resample()
        values, steps = self.last_samples()
        lows, highs = minmax_envelope(values, config.waveform_columns)
        amplitude, df = amplitude_spectrum(values, self.sample_rate_hz if values.size else 0.0)
        peaks, group = peak_bins(amplitude, config.spectrum_bins)
        shaft = self.shaft_hz(steps)
        nyquist = 0.5 * self.sample_rate_hz if math.isfinite(self.sample_rate_hz) else 0.0
        harmonics, sidebands = mesh_marks(shaft, config.pinion_teeth, nyquist)
        strongest = int(np.argmax(amplitude)) if amplitude.size > 1 else 0
        average = np.mean(self._recent, axis=0) if self._recent else None
        residual = (average - self._baseline if average is not None and self._baseline is not None
                    else None)
        return {
            "channel": config.channel,
            "sample_rate_hz": _number(self.sample_rate_hz),
            "waveform": {
                "seconds": values.size / self.sample_rate_hz if values.size else 0.0,
                "samples": int(values.size), "min": packed(lows), "max": packed(highs),
                "lowest": _number(lows.min()) if values.size else None,
                "highest": _number(highs.max()) if values.size else None,
                "rms": _number(np.sqrt(np.mean(values ** 2))) if values.size else None},
            "spectrum": {
                "bin_hz": df * group, "amplitude": packed(peaks),
                "peak_hz": strongest * df, "peak_amplitude": _number(amplitude[strongest]),
                "shaft_hz": _number(shaft), "mesh_hz": _number(config.pinion_teeth * shaft),
                "harmonics_hz": harmonics, "sidebands_hz": sidebands},
            "synchronous": {
                "points": config.points_per_revolution,
                "revolutions": len(self._recent),
                "baseline_progress": list(self.baseline_progress),
                "average": None if average is None else packed(average),
                "baseline": None if self._baseline is None else packed(self._baseline),
                "residual": None if residual is None else packed(residual),
                "residual_peak": None if residual is None else _number(np.abs(residual).max())},
            "blocks": self.blocks, "stream_events": self.stream_events,
        }


def _number(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def packed(values: np.ndarray) -> str:
    """An array as base64 of its little-endian float32 bytes (NaN stays NaN).

    A chart resolves far less than float32's 7 digits, and encoding 6000 floats as JSON text
    costs several ms per update; the page decodes this into a ``Float32Array``.
    """
    return base64.b64encode(np.asarray(values, dtype="<f4").tobytes()).decode("ascii")


def unpacked(text: str) -> np.ndarray:
    """The array of :func:`packed` (float64)."""
    return np.frombuffer(base64.b64decode(text), dtype="<f4").astype(np.float64)
