"""Time-synchronous averaging (TSA) by pinion revolution, for streams and for whole recordings.

The stream is cut into pinion revolutions at the wrap-arounds of the wrapped pinion angle (or at
once-per-revolution tach pulses, :func:`angle_from_tach_pulses`), and every revolution is resampled
onto ``P`` points equally spaced in angle, ``theta_j = 2 pi j / P`` with ``j = 0 .. P-1`` (the
angle-domain resampling of McFadden 1987, "A revised model for the extraction of periodic
waveforms by time domain averaging", MSSP 1(1)). The sample position of each angle point is found
by linear interpolation of the unwrapped angle (exact at constant speed between two samples), and
the signal is evaluated there with a band-limited, Kaiser-windowed sinc kernel of 32 taps.
Averaging resampled revolutions keeps what is phase-locked to the pinion (its mesh harmonics and a
once-per-revolution crack impact) and attenuates the rest, noise by ``1/sqrt(N)`` for ``N``
revolutions.

Why not linear interpolation: the simulator's channels carry mesh harmonics up to 0.4 times the
sample rate, and a linear interpolator passes their images (at ``fs - f``) at -12 to -14 dB; with
640 samples per revolution (25.6 kHz at 2400 rpm) resampled onto 1024 points those images fall
on non-mesh orders, where they swamp the difference signal of FM4 and NA4. The windowed sinc keeps the band up to 0.40 fs
flat and rejects images by more than 70 dB (see ``SINC_CUTOFF``). ``P`` should still be at least
the number of samples per revolution (640 at 25.6 kHz and 2400 rpm), or orders above ``P / 2``
alias. The first revolution of a segment starts at the first wrap with ``SINC_HALF_WIDTH``
samples before it, and a revolution is complete once ``SINC_HALF_WIDTH`` samples follow its end
(0.625 ms at 25.6 kHz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_monitor.errors import SignalShapeError
from gear_vibration_sim.validation import require_int, require_range

from .interpolation import SINC_HALF_WIDTH, band_limited_interpolation
from .stream_events import EVENT_CODES, KIND_CODES, StreamEvent, StreamEventKind

TWO_PI = 2.0 * math.pi

#: Angle points per resampled revolution: at least the samples per revolution of the default
#: stream (640 at 25.6 kHz and 2400 rpm), so that no order of its usable band aliases.
DEFAULT_POINTS_PER_REVOLUTION = 1024

#: A valid step of the wrapped angle advances by more than 0 and less than this (rad); anything
#: else (standstill, reversal, a jump) breaks the revolution being collected.
MAX_ANGLE_STEP_RAD = math.pi


@dataclass(frozen=True)
class RevolutionBatch:
    """Complete pinion revolutions resampled in angle, in stream order.

    Attributes
    ----------
    samples : ndarray, shape (R, P)
        Revolution ``r`` at the angles ``2 pi j / P`` after its start (pinion angle 0).
    start_time_s, end_time_s : ndarray, shape (R,)
        Times at which the revolution's angle was 0 and 2 pi (interpolated).
    index : ndarray of int64, shape (R,)
        Revolutions counted since the resampler was created.
    segment : ndarray of int64, shape (R,)
        Contiguous segment of the stream the revolution belongs to.
    index_in_segment : ndarray of int64, shape (R,)
        Revolutions counted since the start of the segment (0 = first complete one).
    """

    samples: np.ndarray
    start_time_s: np.ndarray
    end_time_s: np.ndarray
    index: np.ndarray
    segment: np.ndarray
    index_in_segment: np.ndarray

    def __len__(self) -> int:
        return self.samples.shape[0]

    @property
    def points_per_revolution(self) -> int:
        """Number of angle points ``P`` of every revolution."""
        return self.samples.shape[1]

    @property
    def speed_rad_s(self) -> np.ndarray:
        """Mean pinion speed over each revolution, 2 pi / duration, in rad/s."""
        return TWO_PI / (self.end_time_s - self.start_time_s)

    @property
    def speed_rpm(self) -> np.ndarray:
        """Mean pinion speed over each revolution in rev/min."""
        return self.speed_rad_s * (60.0 / TWO_PI)

    def select(self, which: np.ndarray | slice) -> RevolutionBatch:
        """The revolutions picked by a boolean mask, an index array or a slice."""
        return RevolutionBatch(self.samples[which], self.start_time_s[which],
                               self.end_time_s[which], self.index[which], self.segment[which],
                               self.index_in_segment[which])

    @classmethod
    def empty(cls, points_per_revolution: int) -> RevolutionBatch:
        """A batch with no revolution."""
        no_int = np.empty(0, dtype=np.int64)
        no_float = np.empty(0)
        return cls(np.empty((0, points_per_revolution)), no_float, no_float, no_int, no_int,
                   no_int)

    @classmethod
    def concatenate(cls, batches: list[RevolutionBatch],
                    points_per_revolution: int) -> RevolutionBatch:
        """All revolutions of ``batches`` in order (an empty batch if the list is empty)."""
        if not batches:
            return cls.empty(points_per_revolution)
        if len(batches) == 1:
            return batches[0]
        return cls(*(np.concatenate([getattr(b, name) for b in batches])
                     for name in ("samples", "start_time_s", "end_time_s", "index", "segment",
                                  "index_in_segment")))


@dataclass(frozen=True)
class ResampleResult:
    """What one :meth:`RevolutionResampler.push` produced."""

    revolutions: RevolutionBatch
    events: tuple[StreamEvent, ...]


def as_1d(name: str, array: object) -> np.ndarray:
    values = np.asarray(array, dtype=np.float64)
    if values.ndim != 1:
        raise SignalShapeError(f"{name} must be one-dimensional, got shape {values.shape}")
    return values


class RevolutionResampler:
    """Cut a sample stream into pinion revolutions and resample each onto ``P`` angle points.

    Blocks of any length can be pushed; the unfinished revolution is kept between calls, so the
    output does not depend on how the stream is split into blocks. A revolution starts where the
    wrapped pinion angle wraps from 2 pi to 0 and is emitted once ``SINC_HALF_WIDTH`` samples
    follow its end (the interpolation kernel's reach). Stream discontinuities (see
    :class:`StreamEventKind`) drop the unfinished revolution, start a new segment and are returned
    as :class:`StreamEvent`; they never raise.

    Parameters
    ----------
    points_per_revolution : int
        Number ``P`` of angle points per revolution (>= 8).
    sample_rate_hz : float or None
        Nominal sample rate for the time-gap check; ``None`` estimates the sample period as the
        median time step of the first block with at least two contiguous samples.
    gap_tolerance : float
        A time step longer than ``(1 + gap_tolerance)`` nominal sample periods is a gap (> 0).
        ``sample_index`` jumps are detected exactly whatever this value.
    """

    def __init__(self, points_per_revolution: int = DEFAULT_POINTS_PER_REVOLUTION, *, sample_rate_hz: float | None = None,
                 gap_tolerance: float = 0.5):
        self._points = require_int("points_per_revolution", points_per_revolution, 8, 1 << 20)
        self._gap_tolerance = require_range("gap_tolerance", gap_tolerance, 0.0, 1e3,
                                            low_open=True)
        self._sample_period_s = (None if sample_rate_hz is None else 1.0 / require_range(
            "sample_rate_hz", sample_rate_hz, 0.0, low_open=True, unit="Hz"))
        self._angle_fractions = np.arange(self._points) / self._points
        self._revolutions_emitted = 0
        self._segment = 0
        self._pending_invalid = 0
        self._clear()

    def _clear(self) -> None:
        # The unfinished revolution: times, unwrapped angle (2 pi k = next boundary), values.
        self._buffer: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._last_raw_angle = math.nan
        self._last_time_s = math.nan
        self._last_sample_index = math.nan
        self._revolutions_in_segment = 0

    @property
    def points_per_revolution(self) -> int:
        """Number ``P`` of angle points per revolution."""
        return self._points

    @property
    def sample_period_s(self) -> float | None:
        """Nominal sample period used for the time-gap check (``None`` until estimated)."""
        return self._sample_period_s

    @property
    def segment(self) -> int:
        """Number of the current contiguous segment."""
        return self._segment

    @property
    def revolutions_in_segment(self) -> int:
        """Revolutions completed since the current segment began."""
        return self._revolutions_in_segment

    def reset(self) -> None:
        """Forget the unfinished revolution; the next sample starts a new segment (no event)."""
        if self._buffer is not None or math.isfinite(self._last_time_s):
            self._segment += 1
        self._pending_invalid = 0
        self._clear()

    def push(self, time_s: np.ndarray, angle_rad: np.ndarray, values: np.ndarray,
             sample_index: np.ndarray | None = None) -> ResampleResult:
        """Add a block of samples; return the revolutions completed by it and the events.

        Parameters
        ----------
        time_s : array_like, shape (n,)
            Sample times in s.
        angle_rad : array_like, shape (n,)
            Pinion angle wrapped to [0, 2 pi) in rad.
        values : array_like, shape (n,)
            The signal to average (any unit).
        sample_index : array_like, shape (n,), optional
            Index of each sample since the start of the run (float or int); enables exact gap and
            restart detection.

        Returns
        -------
        ResampleResult

        Raises
        ------
        SignalShapeError
            If the arrays are not one-dimensional and of equal length.
        """
        time_s = as_1d("time_s", time_s)
        angle_rad = as_1d("angle_rad", angle_rad)
        values = as_1d("values", values)
        index = None if sample_index is None else as_1d("sample_index", sample_index)
        n = time_s.size
        if angle_rad.size != n or values.size != n or (index is not None and index.size != n):
            raise SignalShapeError(
                f"block arrays differ in length: time_s {n}, angle_rad {angle_rad.size}, "
                f"values {values.size}" + ("" if index is None else f", sample_index {index.size}"))

        valid = np.isfinite(time_s) & np.isfinite(angle_rad) & np.isfinite(values)
        if index is not None:
            valid &= np.isfinite(index)
        invalid_before = None
        if not valid.all():
            kept = np.flatnonzero(valid)
            if kept.size == 0:
                self._pending_invalid += n
                return ResampleResult(RevolutionBatch.empty(self._points), ())
            invalid_before = np.diff(kept, prepend=-1) - 1
            invalid_before[0] += self._pending_invalid
            self._pending_invalid = n - 1 - int(kept[-1])
            time_s, angle_rad, values = time_s[kept], angle_rad[kept], values[kept]
            index = None if index is None else index[kept]
        elif self._pending_invalid and n:
            invalid_before = np.zeros(n, dtype=np.int64)
            invalid_before[0] = self._pending_invalid
            self._pending_invalid = 0
        if time_s.size == 0:
            return ResampleResult(RevolutionBatch.empty(self._points), ())

        codes = self._step_codes(time_s, angle_rad, index, invalid_before)
        return self._process(time_s, angle_rad, values, index, codes)

    def _step_codes(self, time_s: np.ndarray, angle_rad: np.ndarray, index: np.ndarray | None,
                    invalid_before: np.ndarray | None) -> np.ndarray:
        """Code of the step into each sample: 0 contiguous, else 1 + StreamEventKind position."""
        has_previous = math.isfinite(self._last_time_s)
        first_time = self._last_time_s if has_previous else time_s[0]
        dt = np.diff(time_s, prepend=first_time)
        first_angle = self._last_raw_angle if has_previous else angle_rad[0]
        angle_step = np.mod(np.diff(angle_rad, prepend=first_angle), TWO_PI)
        index_step = None
        if index is not None:
            previous_index = self._last_sample_index
            first_index = previous_index if math.isfinite(previous_index) else index[0] - 1.0
            index_step = np.diff(index, prepend=first_index)

        if self._sample_period_s is None:
            contiguous = dt[1:] > 0.0
            if index_step is not None:
                contiguous &= np.abs(index_step[1:] - 1.0) < 0.5
            if contiguous.any():
                self._sample_period_s = float(np.median(dt[1:][contiguous]))

        codes = np.zeros(time_s.size, dtype=np.int8)
        # Assigned from the lowest precedence up, so the highest one wins on a shared step.
        codes[(angle_step <= 0.0) | (angle_step >= MAX_ANGLE_STEP_RAD)] = \
            KIND_CODES[StreamEventKind.ANGLE_DISCONTINUITY]
        gap = np.zeros(time_s.size, dtype=bool)
        if self._sample_period_s is not None:
            gap |= dt > (1.0 + self._gap_tolerance) * self._sample_period_s
        if index_step is not None:
            gap |= index_step > 1.5
        codes[gap] = KIND_CODES[StreamEventKind.GAP]
        if invalid_before is not None:
            codes[invalid_before > 0] = KIND_CODES[StreamEventKind.INVALID_SAMPLES]
        codes[dt <= 0.0] = KIND_CODES[StreamEventKind.TIME_BACKWARDS]
        if index_step is not None:
            codes[index_step < 0.5] = KIND_CODES[StreamEventKind.RESTART]
        if not has_previous:
            codes[0] = 0  # the first sample of a stream or after reset() starts without an event
        return codes

    def _process(self, time_s: np.ndarray, angle_rad: np.ndarray, values: np.ndarray,
                 index: np.ndarray | None, codes: np.ndarray) -> ResampleResult:
        remembered_time, remembered_index = self._last_time_s, self._last_sample_index
        breaks = np.flatnonzero(codes)
        edges = np.concatenate(([0], breaks, [time_s.size]))
        pieces: list[RevolutionBatch] = []
        events: list[dict] = []
        for k in range(edges.size - 1):
            lo, hi = int(edges[k]), int(edges[k + 1])
            if k > 0:
                discarded = 0 if self._buffer is None else self._buffer[0].size
                self._clear()
                self._segment += 1
                if events and k > 1 and int(edges[k - 1]) == lo - 1:
                    # A run of discontinuous samples: one event for the whole run.
                    events[-1]["discarded_samples"] += discarded
                    events[-1]["segment"] = self._segment
                else:
                    previous_index = (math.nan if index is None else
                                      float(index[lo - 1]) if lo > 0 else remembered_index)
                    events.append(dict(
                        kind=EVENT_CODES[codes[lo]],
                        time_s=float(time_s[lo]),
                        previous_time_s=float(time_s[lo - 1]) if lo > 0 else remembered_time,
                        sample_index=None if index is None else int(index[lo]),
                        previous_sample_index=(int(previous_index)
                                               if math.isfinite(previous_index) else None),
                        discarded_samples=discarded,
                        segment=self._segment))
            if hi > lo:
                pieces.append(self._extend(time_s[lo:hi], angle_rad[lo:hi], values[lo:hi]))
                self._last_time_s = float(time_s[hi - 1])
                self._last_raw_angle = float(angle_rad[hi - 1])
                self._last_sample_index = math.nan if index is None else float(index[hi - 1])
        return ResampleResult(RevolutionBatch.concatenate(pieces, self._points),
                              tuple(StreamEvent(**event) for event in events))

    def _extend(self, time_s: np.ndarray, angle_rad: np.ndarray,
                values: np.ndarray) -> RevolutionBatch:
        """Append contiguous samples to the current segment; return the revolutions completed."""
        wraps = np.diff(angle_rad) < 0.0
        if self._buffer is None:
            turns = np.concatenate(([0], np.cumsum(wraps)))
            unwrapped = angle_rad + TWO_PI * turns
        else:
            buffered_time, buffered_angle, buffered_values = self._buffer
            turns_so_far = round((buffered_angle[-1] - self._last_raw_angle) / TWO_PI)
            first_wrap = angle_rad[0] < self._last_raw_angle
            turns = turns_so_far + np.cumsum(np.concatenate(([first_wrap], wraps)))
            unwrapped = np.concatenate((buffered_angle, angle_rad + TWO_PI * turns))
            time_s = np.concatenate((buffered_time, time_s))
            values = np.concatenate((buffered_values, values))

        # A grid point at fractional position u uses samples floor(u) - W + 1 .. floor(u) + W.
        half_width = SINC_HALF_WIDTH
        batch = RevolutionBatch.empty(self._points)
        if unwrapped.size < 2 * half_width:
            first_boundary = count = 0
            next_boundary = math.ceil(unwrapped[0] / TWO_PI)
        else:
            first_boundary = math.ceil(unwrapped[half_width - 1] / TWO_PI)
            last_boundary = math.floor(unwrapped[-1 - half_width] / TWO_PI)
            count = max(last_boundary - first_boundary, 0)
            next_boundary = first_boundary + count
        if count:
            turns_grid = (first_boundary + np.arange(count)[:, None]) + self._angle_fractions
            samples = band_limited_interpolation(unwrapped, values, TWO_PI * turns_grid.ravel())
            boundaries = np.interp(TWO_PI * (first_boundary + np.arange(count + 1.0)),
                                   unwrapped, time_s)
            in_segment = self._revolutions_in_segment + np.arange(count, dtype=np.int64)
            batch = RevolutionBatch(
                samples.reshape(count, self._points), boundaries[:-1], boundaries[1:],
                self._revolutions_emitted + np.arange(count, dtype=np.int64),
                np.full(count, self._segment, dtype=np.int64), in_segment)
            self._revolutions_emitted += count
            self._revolutions_in_segment += count

        # Keep the W samples up to the next boundary (or the last W): the kernel's left half.
        before_next = int(np.searchsorted(unwrapped, TWO_PI * next_boundary, "right")) - 1
        keep_from = max(before_next - (half_width - 1), 0)
        self._buffer = (time_s[keep_from:].copy(),
                        unwrapped[keep_from:] - TWO_PI * next_boundary,
                        values[keep_from:].copy())
        return batch


def resample_revolutions(time_s: np.ndarray, angle_rad: np.ndarray, values: np.ndarray,
                         points_per_revolution: int = DEFAULT_POINTS_PER_REVOLUTION,
                         sample_index: np.ndarray | None = None,
                         sample_rate_hz: float | None = None) -> ResampleResult:
    """Resample a whole recording at once (offline use of :class:`RevolutionResampler`).

    Parameters are those of :class:`RevolutionResampler` and :meth:`RevolutionResampler.push`.
    """
    resampler = RevolutionResampler(points_per_revolution, sample_rate_hz=sample_rate_hz)
    return resampler.push(time_s, angle_rad, values, sample_index)


def angle_from_tach_pulses(time_s: np.ndarray, pulse_times_s: np.ndarray) -> np.ndarray:
    """Wrapped shaft angle from once-per-revolution tach pulses, for :class:`RevolutionResampler`.

    The angle is 0 at each pulse and grows linearly in time up to the next pulse (constant speed
    within a revolution, the usual assumption of tach-based TSA). Samples before the first or
    after the last pulse get NaN, which the resampler drops as invalid, so in a live stream the
    last revolution can only be resampled once the pulse that ends it is known.

    Parameters
    ----------
    time_s : array_like, shape (n,)
        Sample times in s.
    pulse_times_s : array_like, shape (m,)
        Strictly increasing pulse times in s.

    Returns
    -------
    ndarray, shape (n,)
        Angle in [0, 2 pi) rad, NaN outside the pulses.
    """
    time_s = as_1d("time_s", time_s)
    pulses = as_1d("pulse_times_s", pulse_times_s)
    if pulses.size < 2 or not np.all(np.diff(pulses) > 0.0):
        raise SignalShapeError("pulse_times_s must hold at least two strictly increasing times")
    turns = np.interp(time_s, pulses, np.arange(pulses.size, dtype=np.float64),
                      left=np.nan, right=np.nan)
    return TWO_PI * np.mod(turns, 1.0)
