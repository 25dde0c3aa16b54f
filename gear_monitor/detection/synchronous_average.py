"""Sliding windows of resampled revolutions: their means are the time-synchronous averages the
indicators are computed from.
"""


from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.validation import require_int

from .resampling import TWO_PI, RevolutionBatch


@dataclass(frozen=True)
class WindowBatch:
    """Synchronous averages of sliding windows of ``N`` consecutive revolutions.

    Attributes
    ----------
    averages : ndarray, shape (W, P)
        Mean of the window's resampled revolutions (its TSA).
    start_time_s, end_time_s : ndarray, shape (W,)
        Start of the window's first and end of its last revolution.
    speed_rad_s : ndarray, shape (W,)
        Mean pinion speed over the window, ``2 pi N / (end - start)``.
    last_revolution_index : ndarray of int64, shape (W,)
        :attr:`RevolutionBatch.index` of the window's last revolution.
    """

    averages: np.ndarray
    start_time_s: np.ndarray
    end_time_s: np.ndarray
    speed_rad_s: np.ndarray
    last_revolution_index: np.ndarray

    def __len__(self) -> int:
        return self.averages.shape[0]

    @property
    def speed_rpm(self) -> np.ndarray:
        """Mean pinion speed over each window in rev/min."""
        return self.speed_rad_s * (60.0 / TWO_PI)


def window_ends(count_before: int, count_after: int, window_revolutions: int,
                hop_revolutions: int) -> np.ndarray:
    """Revolution counts at which a window ends, among ``count_before + 1 .. count_after``.

    Windows end after ``N, N + H, N + 2H, ...`` revolutions of a contiguous run.
    """
    first_hop = max(0, -(-(count_before + 1 - window_revolutions) // hop_revolutions))
    first = window_revolutions + first_hop * hop_revolutions
    return np.arange(first, count_after + 1, hop_revolutions, dtype=np.int64)


def window_means(samples: np.ndarray, ends: np.ndarray, window_revolutions: int) -> np.ndarray:
    """Means of ``samples[e - N : e]`` for every ``e`` in ``ends`` (rows = revolutions).

    A cumulative sum makes the cost independent of ``N`` and of the overlap of the windows.
    """
    cumulative = np.empty((samples.shape[0] + 1, samples.shape[1]))
    cumulative[0] = 0.0
    np.cumsum(samples, axis=0, out=cumulative[1:])
    return (cumulative[ends] - cumulative[ends - window_revolutions]) / window_revolutions


class SlidingSynchronousAverage:
    """Stream of synchronous averages over ``N`` revolutions, one every ``H`` revolutions.

    A window never spans two segments of the stream: a discontinuity restarts the count, so the
    first window of a segment ends after its ``N``-th revolution.

    Parameters
    ----------
    window_revolutions : int
        Revolutions ``N`` averaged per window (>= 1).
    hop_revolutions : int
        Revolutions ``H`` between the ends of consecutive windows (>= 1).
    """

    def __init__(self, window_revolutions: int, hop_revolutions: int):
        self._window = require_int("window_revolutions", window_revolutions, 1)
        self._hop = require_int("hop_revolutions", hop_revolutions, 1)
        self.reset()

    def reset(self) -> None:
        """Forget the revolutions collected; the next one starts a new count."""
        self._tail: RevolutionBatch | None = None
        self._tail_segment: int | None = None
        self._count = 0

    def revolutions_to_next_window(self, segment: int) -> int:
        """Revolutions of ``segment`` still to be pushed before the next window ends."""
        count = self._count if self._tail_segment == segment else 0
        return int(window_ends(count, count + self._window + self._hop, self._window,
                               self._hop)[0]) - count

    def push(self, revolutions: RevolutionBatch) -> WindowBatch:
        """Add revolutions (in stream order); return the windows they complete."""
        if len(revolutions) == 0:
            return empty_windows(revolutions.points_per_revolution)
        segment = revolutions.segment
        starts = np.flatnonzero(np.diff(segment, prepend=segment[0] - 1))
        pieces = []
        for lo, hi in zip(starts, np.append(starts[1:], len(revolutions))):
            pieces.append(self._push_run(revolutions.select(slice(int(lo), int(hi)))))
        if len(pieces) == 1:
            return pieces[0]
        return WindowBatch(*(np.concatenate([getattr(p, name) for p in pieces])
                             for name in ("averages", "start_time_s", "end_time_s",
                                          "speed_rad_s", "last_revolution_index")))

    def _push_run(self, run: RevolutionBatch) -> WindowBatch:
        """Add revolutions of one segment."""
        if self._tail_segment is not None and self._tail_segment != run.segment[0]:
            self.reset()
        self._tail_segment = int(run.segment[0])
        combined = run if self._tail is None else RevolutionBatch.concatenate(
            [self._tail, run], run.points_per_revolution)
        offset = self._count - (0 if self._tail is None else len(self._tail))
        ends = window_ends(self._count, self._count + len(run), self._window, self._hop) - offset
        self._count += len(run)
        keep = min(self._window - 1, len(combined))
        self._tail = combined.select(slice(len(combined) - keep, None)) if keep else None
        if ends.size == 0:
            return empty_windows(run.points_per_revolution)
        starts = ends - self._window
        start_time = combined.start_time_s[starts]
        end_time = combined.end_time_s[ends - 1]
        return WindowBatch(window_means(combined.samples, ends, self._window), start_time,
                           end_time, TWO_PI * self._window / (end_time - start_time),
                           combined.index[ends - 1])


def empty_windows(points_per_revolution: int) -> WindowBatch:
    return WindowBatch(np.empty((0, points_per_revolution)), np.empty(0), np.empty(0),
                       np.empty(0), np.empty(0, dtype=np.int64))
