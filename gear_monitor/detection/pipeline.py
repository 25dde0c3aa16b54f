"""The monitor's stream pipeline: decoded blocks in, the crack detector's verdicts out.

:class:`StreamMonitor` holds everything between decoded messages and the detector's verdicts
(operating point, held blocks, stream time) and imports neither ROS nor MCAP, so the live node
(:mod:`gear_monitor.nodes.monitor_node`) and the offline analysis
(:mod:`gear_monitor.offline.analysis`) run exactly the same code.

Time. The detector is fed stream time: sample ``k`` of a block is at ``stamp + time_s[k] -
time_s[0]``, so window ends and alarm transitions are ROS stamps (the simulator's clock), and a
looped replay or a restarted simulator shows up as a stream event (time or ``sample_index``
going back), after which the detector starts new windows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gear_vibration_sim.numerics.sample_block import BlockFormatError, SampleBlock
from gear_vibration_sim.units import NS_PER_S

from .baseline import Baseline, OperatingPoint
from .detector import CrackDetector, DetectorConfig, Event, WindowResult, bad_samples
from .interpolation import SINC_HALF_WIDTH
from .stream_events import StreamEvent, StreamEventKind

#: Longest stretch of samples held while no operating point is known, s; older blocks are dropped.
MAX_HELD_S = 5.0

@dataclass(frozen=True)
class MonitorUpdate:
    """What one message produced: window verdicts and events, in time order within each list."""

    results: list[WindowResult] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)

    def extend(self, other: MonitorUpdate) -> None:
        """Append ``other``'s results and events."""
        self.results.extend(other.results)
        self.events.extend(other.events)


@dataclass(frozen=True)
class _Columns:
    """The four columns the detector needs from one or more consecutive blocks."""

    sample_index: np.ndarray
    time_s: np.ndarray
    angle_rad: np.ndarray
    values: np.ndarray

    @property
    def duration_s(self) -> float:
        """Samples times their step (0 for fewer than two samples)."""
        n = self.time_s.size
        return 0.0 if n < 2 else n * abs(float(self.time_s[1] - self.time_s[0]))

    def followed_by(self, other: _Columns) -> bool:
        """Whether ``other`` continues these samples (next index, later time)."""
        return (not self.time_s.size or not other.time_s.size
                or (other.sample_index[0] == self.sample_index[-1] + 1
                    and other.time_s[0] > self.time_s[-1]))


class _RevolutionCounter:
    """Counts the revolutions the resampler can complete from the samples seen so far.

    A revolution ends at a wrap of the shaft angle and is complete once ``SINC_HALF_WIDTH``
    samples follow the wrap's sample (:class:`~gear_monitor.detection.resampling.
    RevolutionResampler`). The count may run ahead of the resampler (a stream's first wrap starts
    a revolution, a discontinuity discards one), never behind it, so holding samples while it is
    below what the detector needs delays no verdict.
    """

    def __init__(self) -> None:
        self._last_angle = math.nan
        # Samples from each wrap not yet complete to the newest sample, that sample included.
        self._waiting: list[int] = []
        self.completed = 0

    def add(self, angle_rad: np.ndarray) -> None:
        """Count the wraps of one block's shaft angle."""
        n = angle_rad.size
        if not n:
            return
        steps = np.diff(angle_rad, prepend=self._last_angle)
        self._last_angle = float(angle_rad[-1])
        ages = [age + n for age in self._waiting] + list(n - np.flatnonzero(steps < 0.0))
        complete = [age > SINC_HALF_WIDTH for age in ages]
        self.completed += sum(complete)
        self._waiting = [age for age, done in zip(ages, complete) if not done]


class StreamMonitor:
    """Decoded blocks and reported operating points in, crack-detector verdicts out.

    Blocks received while no operating point is known (at the start, before the simulator's
    first 1 Hz status, and after a simulator restart, when its settings may have changed) are
    held, up to :data:`MAX_HELD_S` of samples, and judged once a status arrives; older ones are
    dropped. An operating point given by the caller is used throughout instead.

    Parameters
    ----------
    config : DetectorConfig
        Detector parameters.
    baseline : Baseline, optional
        Monitor against this baseline from the start instead of learning one.
    operating_point : OperatingPoint, optional
        Fixed operating point (statuses are then ignored).
    batch_samples : int
        Feed the detector once at least this many samples are collected (offline, where one call
        per ten blocks costs half as much as one per block); 0 feeds every block at once.
    hold_until_verdict : bool
        Hold blocks while they cannot complete a window (or the baseline) and feed them with the
        block that can: the detector is called once per window instead of once per block, and
        every verdict comes with the same block as without holding (live). A block with bad
        samples or a discontinuity is fed at once, so that it is reported at once.

    Raises
    ------
    BaselineMismatchError
        If ``baseline`` was not learned with ``config``'s channel, points and window.
    """

    def __init__(self, config: DetectorConfig, baseline: Baseline | None = None, *,
                 operating_point: OperatingPoint | None = None, batch_samples: int = 0,
                 hold_until_verdict: bool = False):
        self._detector = CrackDetector(config, baseline)
        self._fixed = operating_point
        self._reported: OperatingPoint | None = None
        self._held: list[_Columns] = []
        self._batch: list[_Columns] = []
        self._batch_samples = batch_samples
        self._revolutions = _RevolutionCounter() if hold_until_verdict else None
        #: The last block fed, to find discontinuities before they share a batch.
        self._previous: _Columns | None = None
        self.blocks_dropped = 0

    @property
    def detector(self) -> CrackDetector:
        """The detector (replaced by :meth:`reconfigure`)."""
        return self._detector

    @property
    def operating_point(self) -> OperatingPoint | None:
        """The operating point blocks are judged under now (``None``: blocks are held)."""
        return self._fixed if self._fixed is not None else self._reported

    @property
    def blocks_batched(self) -> int:
        """Blocks collected for the detector's next call (``batch_samples``,
        ``hold_until_verdict``)."""
        return len(self._batch)

    @property
    def blocks_held(self) -> int:
        """Blocks waiting for an operating point."""
        return len(self._held)

    def set_operating_point(self, operating_point: OperatingPoint | None) -> MonitorUpdate:
        """Use a fixed operating point, or (``None``) the simulator's statuses again."""
        update = self._flush()
        self._fixed = operating_point
        update.extend(self._release())
        return update

    def reconfigure(self, config: DetectorConfig) -> bool:
        """Use new detector parameters with the baseline in use; the windows start again.

        Returns
        -------
        bool
            True if baseline revolutions being learned were dropped (no baseline yet).
        """
        baseline = self._detector.baseline
        dropped = baseline is None and self._detector.learning_progress[0] > 0
        self._detector = CrackDetector(config, baseline)
        return dropped

    def on_reported_operating_point(self, operating_point: OperatingPoint) -> MonitorUpdate:
        """Take the operating point the simulator reports (ignored while a fixed one is used)."""
        if self._fixed is not None:
            return MonitorUpdate()
        update = self._flush() if operating_point != self._reported else MonitorUpdate()
        self._reported = operating_point
        update.extend(self._release())
        return update

    def on_block(self, block: SampleBlock) -> MonitorUpdate:
        """Judge one block (or hold it while no operating point is known).

        Raises
        ------
        BlockFormatError
            If the block lacks a column the detector needs.
        """
        columns = self._columns(block)
        if self.operating_point is None:
            self._hold(columns)
            return MonitorUpdate()
        last = self._batch[-1] if self._batch else self._previous
        if last is not None and not last.followed_by(columns):
            # A discontinuity is fed on its own, as live: after a restart the blocks that
            # follow wait for the new run's status instead of sharing a batch with it.
            update = self._flush()
            self._add_to_batch(columns)
            update.extend(self._flush())
            return update
        self._add_to_batch(columns)
        if self._revolutions is not None:
            if (self._revolutions.completed < self._detector.revolutions_before_output()
                    and not bad_samples(columns.time_s, columns.angle_rad, columns.values).any()):
                return MonitorUpdate()
        elif sum(c.time_s.size for c in self._batch) < self._batch_samples:
            return MonitorUpdate()
        return self._flush()

    def finish(self) -> MonitorUpdate:
        """Feed the samples still batched (end of a recording)."""
        return self._flush()

    def _columns(self, block: SampleBlock) -> _Columns:
        channel = self._detector.config.channel
        try:
            index, times, angle, values = (block.column(name) for name in (
                "sample_index", "time_s", "pinion_angle_rad", channel))
        except KeyError as error:
            raise BlockFormatError(error.args[0]) from None
        start_s = block.stamp_ns / NS_PER_S
        return _Columns(index, start_s + (times - times[0]) if times.size else times, angle, values)

    def _add_to_batch(self, columns: _Columns) -> None:
        self._batch.append(columns)
        if self._revolutions is not None:
            self._revolutions.add(columns.angle_rad)

    def _hold(self, columns: _Columns) -> None:
        self._held.append(columns)
        while sum(c.duration_s for c in self._held) > MAX_HELD_S:
            self._held.pop(0)
            self.blocks_dropped += 1

    def _release(self) -> MonitorUpdate:
        """Judge the held blocks once an operating point is known."""
        update = MonitorUpdate()
        while self._held and self.operating_point is not None:
            self._add_to_batch(self._held.pop(0))
            update.extend(self._flush())
        return update

    def _flush(self) -> MonitorUpdate:
        if not self._batch:
            return MonitorUpdate()
        parts, self._batch = self._batch, []
        self._previous = parts[-1]
        if self._revolutions is not None:
            self._revolutions.completed = 0
        if len(parts) == 1:
            columns = parts[0]
        else:
            columns = _Columns(*(np.concatenate([getattr(p, name) for p in parts])
                                 for name in ("sample_index", "time_s", "angle_rad", "values")))
        output = self._detector.feed(columns.time_s, columns.angle_rad, columns.values,
                                     operating_point=self.operating_point,
                                     sample_index=columns.sample_index)
        restarted = any(isinstance(e, StreamEvent) and e.kind is StreamEventKind.RESTART
                        for e in output.events)
        if restarted and self._fixed is None:
            # A restarted simulator may run at other settings: wait for its next status.
            self._reported = None
        return MonitorUpdate(list(output.results), list(output.events))


def monitor_state(detector: CrackDetector) -> str:
    """``bad_data`` while the detector is blind (:attr:`CrackDetector.bad_samples`), else
    ``learning`` before a baseline exists, else the alarm level's name (``ok``, ``warn``...)."""
    if detector.bad_samples:
        return "bad_data"
    level = detector.level
    return "learning" if level is None else level.value


def window_values(result: WindowResult) -> dict[str, Any]:
    """The KeyValues of one window: each indicator and its z-score, score, severity, fired."""
    values: dict[str, Any] = {}
    for name, value in result.indicators.as_dict().items():
        values[name] = value
    for name, value in result.z_scores.as_dict().items():
        values[f"{name}_z"] = value
    values.update(score=result.score, severity=result.severity, fired=",".join(result.fired),
                  fired_count=len(result.fired), speed_rpm_measured=result.speed_rpm)
    return values
