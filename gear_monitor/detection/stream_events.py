"""Discontinuities of a sample stream (gaps, restarts, time going back) as the resampler reports them.
"""


from __future__ import annotations

import enum
from dataclasses import dataclass


class StreamEventKind(enum.Enum):
    """Why a stream was cut; listed in order of precedence when several apply to one step."""

    #: ``sample_index`` did not increase: the simulator restarted or a replay looped.
    RESTART = "restart"
    #: Time did not increase although ``sample_index`` did (or is absent): a looped replay or a
    #: clock reset.
    TIME_BACKWARDS = "time_backwards"
    #: Non-finite time, angle, value or index samples were dropped.
    INVALID_SAMPLES = "invalid_samples"
    #: ``sample_index`` jumped by more than one, or time by more than the tolerance.
    GAP = "gap"
    #: The wrapped angle did not advance by a step in ``(0, MAX_ANGLE_STEP_RAD)``.
    ANGLE_DISCONTINUITY = "angle_discontinuity"


EVENT_CODES = (None,) + tuple(StreamEventKind)  # code 0 = contiguous step
KIND_CODES = {kind: code for code, kind in enumerate(EVENT_CODES) if kind is not None}


@dataclass(frozen=True)
class StreamEvent:
    """A discontinuity of the stream; the unfinished revolution is dropped and a new segment starts.

    Consecutive discontinuous samples inside one block are reported as one event (a standstill or
    a burst of invalid samples gives one event per block, not one per sample).

    Attributes
    ----------
    kind : StreamEventKind
        What was detected (the first of a run of discontinuities).
    time_s : float
        Time of the first sample after the discontinuity.
    previous_time_s : float
        Time of the last sample before it.
    sample_index, previous_sample_index : int or None
        The corresponding sample indices, when the stream carries them.
    discarded_samples : int
        Samples of the unfinished revolution and of the discontinuity itself that were dropped.
    segment : int
        Number of the segment that starts here (the first segment of a resampler is 0).
    """

    kind: StreamEventKind
    time_s: float
    previous_time_s: float
    sample_index: int | None
    previous_sample_index: int | None
    discarded_samples: int
    segment: int

    @property
    def message(self) -> str:
        """One-line human-readable description, for logs and diagnostics."""
        where = f"t = {self.previous_time_s:.6f} s -> {self.time_s:.6f} s"
        if self.sample_index is not None and self.previous_sample_index is not None:
            where += f", sample {self.previous_sample_index} -> {self.sample_index}"
        return (f"stream {self.kind.value} at {where}; dropped {self.discarded_samples} samples, "
                f"segment {self.segment} starts")
