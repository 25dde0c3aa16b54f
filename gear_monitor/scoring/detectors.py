"""The detector interface the scorer drives, and two detectors that implement it.

A detector is any object with the two methods of :class:`Detector`: the scorer calls
``reset(info)`` at the start of every recording, then ``update(block)`` with each decoded block
of the recording in stream order, and collects the :class:`Decision` each call returns (``None``:
nothing new to say). A detector never sees the ground truth; :class:`StreamInfo` holds only what a
live monitor knows too (the stream's sample rate and the operating point the simulator reports).

Time. A block's sample ``k`` is at ``stamp + time_s[k] - time_s[0]`` (stream time, ROS stamp in
s), as :mod:`gear_monitor.detection.pipeline` counts; a decision's ``time_s`` is the stream time
of the last sample it was made from (see :func:`block_times_s`).

``module:Class`` names (:func:`load_detector`) plug any importable class in.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, fields
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gear_monitor.detection.alarms import AlarmLevel
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.indicators import INDICATOR_DIRECTIONS
from gear_monitor.detection.pipeline import StreamMonitor
from gear_monitor.errors import MonitorError
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.sample_block import SampleBlock
from gear_vibration_sim.units import NS_PER_S
from gear_vibration_sim.validation import require_range

#: Decision levels, in increasing order.
LEVELS = ("ok", "warn", "error")


class DetectorLoadError(MonitorError):
    """A ``module:Class`` does not name a detector that can be made."""


@dataclass(frozen=True)
class StreamInfo:
    """What a detector knows of a recording before its first block.

    Attributes
    ----------
    recording : str
        The file.
    gearbox : str
        Blocks' ``frame_id``.
    sample_rate_hz : float
        Sample rate of the blocks.
    speed_rpm, torque_Nm : float
        Set points at the start: the values the simulator reports on ``/diagnostics``, taken from
        the first ``sim/truth`` message, which holds them from the first sample on.
    """

    recording: str
    gearbox: str
    sample_rate_hz: float
    speed_rpm: float
    torque_Nm: float


@dataclass(frozen=True)
class Decision:
    """A detector's verdict.

    Attributes
    ----------
    time_s : float
        Stream time of the last sample the verdict was made from, s.
    level : str
        ``"ok"``, ``"warn"`` or ``"error"``.
    score : float
        The detector's own measure of how far from healthy (NaN: none).
    severity : float or None
        The detector's estimate of the crack grade, if it makes one (the monitor's 0-4).
    indicators : dict of str to float, or None
        Scores of the detector's separate indicators, each growing with evidence of a crack
        (the monitor's one-sided z-scores), for ROC curves per indicator.
    """

    time_s: float
    level: str
    score: float = math.nan
    severity: float | None = None
    indicators: dict[str, float] | None = None

    def __post_init__(self) -> None:
        if self.level not in LEVELS:
            raise ParameterError("level", self.level, " or ".join(LEVELS))

    @property
    def rank(self) -> int:
        """0 ok, 1 warn, 2 error."""
        return LEVELS.index(self.level)


@runtime_checkable
class Detector(Protocol):
    """A crack detector the scorer can run over recordings.

    Implementations keep their own state between calls; ``reset`` starts it again for the next
    recording (a detector that learns a baseline learns it again there). A detector may also
    define ``on_operating_point(speed_rpm, torque_Nm)``: the scorer then passes it every
    operating point the recording's simulator status reports (``/diagnostics``, once a second
    and at every change, as a live monitor receives them), in recording order between blocks.
    """

    def reset(self, info: StreamInfo) -> None:
        """Start a new recording."""

    def update(self, block: SampleBlock) -> Decision | None:
        """Take the next block; return a verdict, or ``None`` if there is nothing new to say."""


def block_times_s(block: SampleBlock) -> np.ndarray:
    """Stream time of every sample of ``block``, s (see the module docstring)."""
    relative = block.column("time_s")
    return block.stamp_ns / NS_PER_S + (relative - relative[0])


def load_detector(spec: str, options: dict[str, Any] | None = None) -> Detector:
    """The detector ``module:Class`` made with keyword arguments ``options``.

    Raises
    ------
    DetectorLoadError
        If ``spec`` is not ``module:Class``, does not import, or the object made lacks ``reset``
        and ``update``.
    """
    module_name, _, class_name = spec.partition(":")
    if not module_name or not class_name:
        raise DetectorLoadError(f"--detector {spec!r}: expected module:Class, e.g. "
                                f"gear_monitor.scoring.detectors:RmsDetector")
    try:
        cls = getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as error:
        raise DetectorLoadError(f"--detector {spec!r}: {error}") from None
    try:
        detector = cls(**(options or {}))
    except TypeError as error:
        raise DetectorLoadError(f"--detector {spec!r}: {error}") from None
    if not isinstance(detector, Detector):
        raise DetectorLoadError(f"--detector {spec!r}: {class_name} has no reset(info) and update(block)")
    return detector


class MonitorDetector:
    """The built-in monitor (:class:`~gear_monitor.detection.pipeline.StreamMonitor` around the
    :class:`~gear_monitor.detection.detector.CrackDetector`), learning its baseline from the first
    healthy revolutions of each recording as ``gear-monitor analyze`` does.

    It follows the operating point the recording's simulator status reports
    (:meth:`on_operating_point`), as the live monitor node does. Each decision is the first window
    of the highest level among the windows one block completes
    (``time_s`` its end, ``score`` its largest one-sided z-score, ``severity`` the monitor's grade
    0-4, ``indicators`` the one-sided z-score of each indicator, monitored or not); windows whose
    baseline does not apply give no decision.

    Parameters
    ----------
    **config
        Fields of :class:`~gear_monitor.detection.detector.DetectorConfig` to change (e.g.
        ``baseline_revolutions=80`` for short recordings).
    """

    def __init__(self, **config: Any):
        names = {f.name for f in fields(DetectorConfig)}
        unknown = sorted(set(config) - names)
        if unknown:
            raise ParameterError("MonitorDetector option", unknown[0],
                                 f"a DetectorConfig field ({', '.join(sorted(names))})")
        self.config = DetectorConfig(**config)
        self._monitor: StreamMonitor | None = None
        self._pending: list = []

    def reset(self, info: StreamInfo) -> None:
        self._monitor = StreamMonitor(self.config, None)
        self._pending = []
        self.on_operating_point(info.speed_rpm, info.torque_Nm)

    @property
    def operating_point(self) -> OperatingPoint | None:
        """The operating point the monitor judges against now."""
        return None if self._monitor is None else self._monitor.operating_point

    def on_operating_point(self, speed_rpm: float, torque_Nm: float) -> None:
        """The simulator's status reported this operating point."""
        self._pending += self._monitor.on_reported_operating_point(OperatingPoint(speed_rpm, torque_Nm)).results

    def update(self, block: SampleBlock) -> Decision | None:
        results, self._pending = self._pending + self._monitor.on_block(block).results, []
        judged = [w for w in results if w.level is not AlarmLevel.NOT_APPLICABLE]
        if not judged:
            return None
        window = max(judged, key=lambda w: LEVELS.index(w.level.value))
        one_sided = {name: direction * z for (name, z), direction
                     in zip(window.z_scores.as_dict().items(), INDICATOR_DIRECTIONS)}
        return Decision(window.end_time_s, window.level.value, float(window.score), float(window.severity),
                        one_sided)


class RmsDetector:
    """Deliberately simple: the RMS of one channel over each revolution-long chunk, against the
    mean and standard deviation of the chunk RMS learned over the first ``learn_s`` of the
    recording; WARN from ``mean + k_warn std``, ERROR from ``mean + k_error std``.

    The score is the z-score ``(rms - mean) / std``. A chunk is ``round(sample_rate * 60 /
    speed_rpm)`` samples (one pinion revolution at the start's speed); samples carried over
    between blocks make the chunks independent of how the stream is cut.

    Parameters
    ----------
    channel : str
        Channel (default: the monitor's).
    learn_s : float
        Healthy stretch learned from, s (after ``settle_s``), (0, 3600].
    settle_s : float
        Start skipped (the simulator's start-up), s, [0, 3600].
    k_warn, k_error : float
        Thresholds in standard deviations, 0 < k_warn <= k_error.
    """

    def __init__(self, channel: str = DetectorConfig.channel, learn_s: float = 2.0, settle_s: float = 0.25,
                 k_warn: float = 4.0, k_error: float = 8.0):
        self.channel = channel
        self.learn_s = require_range("learn_s", learn_s, 0.0, 3600.0, low_open=True, unit="s")
        self.settle_s = require_range("settle_s", settle_s, 0.0, 3600.0, unit="s")
        self.k_warn = require_range("k_warn", k_warn, 0.0, math.inf, low_open=True)
        self.k_error = require_range("k_error", k_error, self.k_warn, math.inf, unit="(at least k_warn)")
        self._chunk = 1
        self._pending = np.empty(0)
        self._pending_end_s = 0.0
        self._skip = self._learn = 0
        self._learned: list[float] = []
        self._mean = self._std = math.nan

    def reset(self, info: StreamInfo) -> None:
        self._chunk = max(1, round(info.sample_rate_hz * 60.0 / info.speed_rpm))
        self._pending = np.empty(0)
        self._skip = round(self.settle_s * info.sample_rate_hz)
        self._learn = max(2, round(self.learn_s * info.sample_rate_hz / self._chunk))
        self._learned = []
        self._mean = self._std = math.nan

    def update(self, block: SampleBlock) -> Decision | None:
        values, times = block.column(self.channel), block_times_s(block)
        if self._skip:
            cut = min(self._skip, len(values))
            values, times = values[cut:], times[cut:]
            self._skip -= cut
        data = np.concatenate([self._pending, values])
        n_chunks = len(data) // self._chunk
        used = n_chunks * self._chunk
        self._pending = data[used:]
        if n_chunks == 0:
            return None
        rms = np.sqrt(np.mean(data[:used].reshape(n_chunks, self._chunk) ** 2, axis=1))
        # The last chunk ends at the sample len(pending) before the block's end.
        end_s = float(times[len(times) - 1 - len(self._pending)])
        decision = None
        for value in rms:
            if len(self._learned) < self._learn:
                self._learned.append(float(value))
                if len(self._learned) == self._learn:
                    self._mean = float(np.mean(self._learned))
                    self._std = max(float(np.std(self._learned, ddof=1)), 1e-12 * abs(self._mean))
                continue
            score = (float(value) - self._mean) / self._std
            level = "error" if score >= self.k_error else "warn" if score >= self.k_warn else "ok"
            if decision is None or LEVELS.index(level) > decision.rank:
                decision = Decision(end_s, level, score)
        return decision
