"""Alarm logic on indicator z-scores: thresholds, persistence, hysteresis, severity.

Each window's evidence is its **score**, the largest ``|z|`` over the monitored indicators, where
``z = (value - healthy mean) / healthy spread`` (:meth:`gear_monitor.baseline.Baseline.evaluate`).
Both directions count: the indicators of Ren et al. (2022, Fig. 13) do not all grow with the crack
(the Min value falls), and any departure from the healthy spread is a change of condition.

Levels (:class:`AlarmLevel`):

* ``WARN`` is raised after ``raise_windows`` (M) consecutive windows with score >= ``k_warn``,
  ``ERROR`` after M consecutive windows with score >= ``k_error`` (from OK or WARN directly),
  or at once by a single window with score >= ``k_immediate``: evidence that strong is not
  noise (healthy windows stay within a few spreads), and waiting M windows would only delay the
  alarm for a large crack.
* Hysteresis: ``ERROR`` steps down after ``clear_windows`` (N) consecutive windows with score
  < ``clear_ratio * k_error`` (to OK if, over the same windows, the score was also below
  ``clear_ratio * k_warn``), ``WARN`` clears after N consecutive windows with score
  < ``clear_ratio * k_warn``.
* ``NOT_APPLICABLE`` (not an alarm): the operating point is outside the baseline's by more than
  the speed or torque tolerance. The thresholds mean nothing there; the persistence counters are
  reset and monitoring restarts from ``OK`` once the operating point is back.

The thresholds are in units of the baseline's own spread, so their false-alarm rate depends on how
Gaussian the healthy indicator values are and on how well ``K`` healthy revolutions estimate the
spread. The extreme-value indicators (Max, Min, Peak, crest factor) have Gumbel-like tails: in
healthy synthetic runs ``|z| >= 4`` occurred in about 0.3 % of the windows, a hundred times the
Gaussian rate. Overlapping windows share revolutions, so one outlying revolution enters
``N / H`` consecutive windows: persistence only protects against it when
``raise_windows * hop_revolutions > window_revolutions``.

**Severity** is a heuristic crack grade 0-4 on the scale of Ren et al. (2022, section 4.3,
grade 0 = healthy, 1-4 = growing crack depth or angle): the number of ``severity_z_edges`` the
score reaches, at least 1 while an alarm is raised and 0 otherwise. The default edges are decades
from ``k_warn`` (5, 50, 500, 5000) because the score grows much faster than the crack: NA4, a
fourth moment over a fixed variance, grows with the square of the residual energy. On the
project's simulator (default noise, 2400 rpm, pinion y acceleration, crack angle 20 deg) the
median scores were about 1.5 (healthy and 0.5 mm), 45 (1.0 mm), 800 (1.5 mm) and 3300 (2.0 mm),
i.e. grades 0, 1, 3, 3 for the paper's grades 1-4 of crack depth; at 45 deg, 0.5 mm already
scored 5. A z-score is not a crack size: it depends on the noise level, the window length and the
transfer path, so the edges must be calibrated against simulated grades before the grade is read
as a crack depth.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.validation import require_int, require_range

from .baseline import OperatingPoint
from .indicators import INDICATOR_NAMES


class AlarmLevel(enum.Enum):
    """Monitor level of one window."""

    OK = "ok"
    WARN = "warn"
    ERROR = "error"
    #: The operating point is outside the baseline's: no judgement (not an alarm).
    NOT_APPLICABLE = "baseline_not_applicable"

    @property
    def is_alarm(self) -> bool:
        """True for WARN and ERROR."""
        return self in (AlarmLevel.WARN, AlarmLevel.ERROR)

    @property
    def diagnostic_level(self) -> int:
        """Level of ``diagnostic_msgs/DiagnosticStatus``: OK 0, WARN 1, ERROR 2, STALE 3."""
        return _DIAGNOSTIC_LEVELS[self]


_DIAGNOSTIC_LEVELS = {AlarmLevel.OK: 0, AlarmLevel.WARN: 1, AlarmLevel.ERROR: 2,
                      AlarmLevel.NOT_APPLICABLE: 3}


@dataclass(frozen=True)
class AlarmConfig:
    """Parameters of :class:`AlarmMonitor` (see the module docstring for their use).

    Parameters
    ----------
    k_warn : float
        WARN threshold in baseline standard deviations (> 0). Default 5: on synthetic signals
        (K = 400, N = 20, H = 10, M = 3), 24 healthy runs of 10 min, each with its own learned
        baseline, raised no false alarm at 5 (nor at 4.5), while 4 gave one false WARN every
        30 min (about one every 15 min with H = 5); on the simulator at the detector's defaults
        (H = 5), no false alarm in 10 minutes at 1, 5 or 20 % noise
        (``benchmarks/bench_detection.py``).
    k_error : float
        ERROR threshold (> ``k_warn``). Default 10, twice the WARN threshold.
    k_immediate : float
        Score at which one window raises ERROR without persistence (>= ``k_error``). Default 50:
        healthy windows of the simulator stay below 2, with tails reaching 5 about once per
        10 minutes of synthetic data.
    clear_ratio : float
        Clear thresholds as a fraction of the raise thresholds, in (0, 1). Default 0.75.
    raise_windows : int
        Consecutive windows over a threshold needed to raise its level (M >= 1). Default 3:
        with the detector's hop of 5 revolutions they span 30 revolutions, 1.5 windows.
    clear_windows : int
        Consecutive windows under a clear threshold needed to lower the level (N >= 1).
        Default 5, longer than M so that a flickering indicator keeps the alarm raised.
    severity_z_edges : tuple of 4 floats
        Scores at which the severity reaches grades 1, 2, 3 and 4 (strictly increasing, > 0).
    speed_tolerance_fraction : float
        Largest relative speed difference from the baseline's at which it applies, in [0, 1].
        Default 0.03: mesh dynamics change with speed (resonances), so the regular signal is
        only valid near the speed it was learned at.
    torque_tolerance_fraction : float
        Largest relative torque difference (of ``|baseline torque|``), in [0, 1]. Default 0.1.
    indicators : tuple of str
        Indicators whose z-scores are monitored (non-empty subset of ``INDICATOR_NAMES``).
    """

    k_warn: float = 5.0
    k_error: float = 10.0
    k_immediate: float = 50.0
    clear_ratio: float = 0.75
    raise_windows: int = 3
    clear_windows: int = 5
    severity_z_edges: tuple[float, float, float, float] = (5.0, 50.0, 500.0, 5000.0)
    speed_tolerance_fraction: float = 0.03
    torque_tolerance_fraction: float = 0.10
    indicators: tuple[str, ...] = INDICATOR_NAMES

    def __post_init__(self) -> None:
        require_range("k_warn", self.k_warn, 0.0, 1e6, low_open=True)
        require_range("k_error", self.k_error, self.k_warn, 1e6, low_open=True)
        require_range("k_immediate", self.k_immediate, self.k_error, math.inf)
        require_range("clear_ratio", self.clear_ratio, 0.0, 1.0, low_open=True, high_open=True)
        require_int("raise_windows", self.raise_windows, 1, 10000)
        require_int("clear_windows", self.clear_windows, 1, 10000)
        # Stored as tuples, so that a list from YAML or a ROS parameter keeps the config hashable.
        object.__setattr__(self, "indicators", tuple(self.indicators))
        edges = tuple(self.severity_z_edges)
        object.__setattr__(self, "severity_z_edges", edges)
        if (len(edges) != 4 or not all(isinstance(e, (int, float)) and math.isfinite(e)
                                       for e in edges)
                or edges[0] <= 0 or any(b <= a for a, b in zip(edges, edges[1:]))):
            raise ParameterError("severity_z_edges", self.severity_z_edges,
                                 "4 finite, strictly increasing scores > 0")
        require_range("speed_tolerance_fraction", self.speed_tolerance_fraction, 0.0, 1.0)
        require_range("torque_tolerance_fraction", self.torque_tolerance_fraction, 0.0, 1.0)
        unknown = [name for name in self.indicators if name not in INDICATOR_NAMES]
        if not self.indicators or unknown or len(set(self.indicators)) != len(self.indicators):
            raise ParameterError("indicators", self.indicators,
                                 "a non-empty tuple of distinct names among "
                                 + ", ".join(INDICATOR_NAMES))

    def inapplicability(self, baseline: OperatingPoint, current: OperatingPoint,
                        measured_speed_rpm: float | None = None) -> str | None:
        """Why a baseline learned at ``baseline`` does not apply at ``current``, or None.

        ``measured_speed_rpm`` (from the shaft angle) is checked like the declared speed.
        """
        speeds = [("speed", current.speed_rpm)]
        if measured_speed_rpm is not None:
            speeds.append(("measured speed", measured_speed_rpm))
        for label, speed in speeds:
            if not abs(speed - baseline.speed_rpm) <= (self.speed_tolerance_fraction
                                                       * baseline.speed_rpm):
                return (f"{label} {speed:.1f} rpm outside baseline {baseline.speed_rpm:.1f} rpm "
                        f"+- {100 * self.speed_tolerance_fraction:g} %")
        if not abs(current.torque_Nm - baseline.torque_Nm) <= (self.torque_tolerance_fraction
                                                              * abs(baseline.torque_Nm)):
            return (f"torque {current.torque_Nm:.3g} N m outside baseline "
                    f"{baseline.torque_Nm:.3g} N m +- {100 * self.torque_tolerance_fraction:g} %")
        return None

    def severity(self, score: float) -> int:
        """Grade 0-4: the number of ``severity_z_edges`` that ``score`` reaches."""
        return int(np.searchsorted(self.severity_z_edges, score, side="right"))


@dataclass(frozen=True)
class AlarmTransition:
    """A change of level, at the end time of the window that caused it."""

    time_s: float
    previous: AlarmLevel
    level: AlarmLevel
    severity: int
    fired: tuple[str, ...]
    reason: str

    @property
    def message(self) -> str:
        """One-line human-readable description."""
        return (f"t = {self.time_s:.3f} s: {self.previous.value} -> {self.level.value} "
                f"(severity {self.severity}): {self.reason}")


@dataclass(frozen=True)
class AlarmDecision:
    """Outcome of one window.

    Attributes
    ----------
    level : AlarmLevel
        Level after this window.
    severity : int
        Heuristic crack grade 0-4 (0 unless ``level`` is an alarm).
    fired : tuple of str
        Monitored indicators with ``|z| >= k_warn`` in this window.
    score : float
        Largest ``|z|`` over the monitored indicators (NaN when not applicable).
    transition : AlarmTransition or None
        The level change this window caused, if any.
    """

    level: AlarmLevel
    severity: int
    fired: tuple[str, ...]
    score: float
    transition: AlarmTransition | None


class AlarmMonitor:
    """Stateful alarm logic for one baseline.

    Parameters
    ----------
    config : AlarmConfig
        Thresholds, persistence, hysteresis and operating-point tolerances.
    baseline_operating_point : OperatingPoint
        Operating point the baseline was learned at.
    """

    def __init__(self, config: AlarmConfig, baseline_operating_point: OperatingPoint):
        self._config = config
        self._baseline_operating_point = baseline_operating_point
        self._columns = np.array([INDICATOR_NAMES.index(name) for name in config.indicators])
        self._names = np.array(config.indicators)
        self._level = AlarmLevel.OK
        self._reset_counters()

    def _reset_counters(self) -> None:
        self._above_warn = self._above_error = 0
        self._below_warn_clear = self._below_error_clear = 0

    @property
    def level(self) -> AlarmLevel:
        """Current level."""
        return self._level

    def update(self, time_s: float, z_scores: np.ndarray, operating_point: OperatingPoint,
               measured_speed_rpm: float | None = None) -> AlarmDecision:
        """Judge one window.

        Parameters
        ----------
        time_s : float
            End time of the window in s (the time of a transition).
        z_scores : ndarray, shape (9,)
            z-scores in the order of ``INDICATOR_NAMES``; NaN counts as no evidence.
        operating_point : OperatingPoint
            Declared operating point during the window.
        measured_speed_rpm : float, optional
            Speed measured over the window.
        """
        config = self._config
        reason = config.inapplicability(self._baseline_operating_point, operating_point,
                                        measured_speed_rpm)
        if reason is not None:
            self._reset_counters()
            return self._conclude(time_s, AlarmLevel.NOT_APPLICABLE, math.nan, (), reason)

        magnitudes = np.abs(np.asarray(z_scores, dtype=np.float64)[self._columns])
        magnitudes[np.isnan(magnitudes)] = 0.0
        score = float(magnitudes.max())
        fired = tuple(self._names[magnitudes >= config.k_warn].tolist())
        self._above_warn = self._above_warn + 1 if score >= config.k_warn else 0
        self._above_error = self._above_error + 1 if score >= config.k_error else 0
        below_warn_clear = score < config.clear_ratio * config.k_warn
        below_error_clear = score < config.clear_ratio * config.k_error
        self._below_warn_clear = self._below_warn_clear + 1 if below_warn_clear else 0
        self._below_error_clear = self._below_error_clear + 1 if below_error_clear else 0

        current = AlarmLevel.OK if self._level is AlarmLevel.NOT_APPLICABLE else self._level
        raised = f"for {config.raise_windows} consecutive windows"
        cleared = f"for {config.clear_windows} consecutive windows"
        level, why = current, "operating point back within the baseline's"
        if current is not AlarmLevel.ERROR and score >= config.k_immediate:
            level, why = AlarmLevel.ERROR, f"score {score:.3g} >= k_immediate = {config.k_immediate:g}"
        elif current is not AlarmLevel.ERROR and self._above_error >= config.raise_windows:
            level, why = AlarmLevel.ERROR, f"score >= k_error = {config.k_error:g} {raised}"
        elif current is AlarmLevel.OK and self._above_warn >= config.raise_windows:
            level, why = AlarmLevel.WARN, f"score >= k_warn = {config.k_warn:g} {raised}"
        elif current is AlarmLevel.ERROR and self._below_error_clear >= config.clear_windows:
            if self._below_warn_clear >= config.clear_windows:
                level = AlarmLevel.OK
                why = f"score < {config.clear_ratio * config.k_warn:g} {cleared}"
            else:
                level = AlarmLevel.WARN
                why = f"score < {config.clear_ratio * config.k_error:g} {cleared}"
        elif current is AlarmLevel.WARN and self._below_warn_clear >= config.clear_windows:
            level, why = AlarmLevel.OK, f"score < {config.clear_ratio * config.k_warn:g} {cleared}"
        return self._conclude(time_s, level, score, fired, why)

    def _conclude(self, time_s: float, level: AlarmLevel, score: float, fired: tuple[str, ...],
                  reason: str) -> AlarmDecision:
        severity = max(self._config.severity(score), 1) if level.is_alarm else 0
        transition = None
        if level is not self._level:
            transition = AlarmTransition(float(time_s), self._level, level, severity, fired,
                                         reason)
            self._level = level
        return AlarmDecision(level, severity, fired, score, transition)
