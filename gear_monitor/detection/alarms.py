"""Alarm logic on indicator z-scores: thresholds, persistence, hysteresis, severity.

Each window's evidence is its **score**, the largest one-sided z-score over the monitored
indicators, ``max(0, s z)`` with ``z = (value - healthy mean) / healthy spread``
(:meth:`gear_monitor.baseline.Baseline.evaluate`) and ``s`` the direction in which the indicator
moves for a crack (:data:`gear_monitor.indicators.INDICATOR_DIRECTIONS`: the Min value falls, the
others grow, Ren et al. 2022, Fig. 13). A residual quieter than the healthy one (more load over
the same noise floor) is a change of condition, not evidence of a crack.

Before any threshold, the window must be judgeable (:meth:`AlarmConfig.inapplicability`, and the
detector's checks from the data, :meth:`AlarmConfig.window_inapplicability`): declared and
measured speed and torque within the baseline's tolerances, the regular amplitude (a load
measure from the data) within its tolerance of the baseline's, and the window steady (its
revolutions agree in speed and regular amplitude). Otherwise it is ``NOT_APPLICABLE``.

Levels (:class:`AlarmLevel`):

* ``WARN`` is raised after ``raise_windows`` (M) consecutive windows with score >= ``k_warn``,
  ``ERROR`` after M consecutive windows with score >= ``k_error`` (from OK or WARN directly),
  or at once by a single window with score >= ``k_immediate``: evidence that strong is not
  noise (healthy windows stay within a few spreads), and waiting M windows would only delay the
  alarm for a large crack.
* Hysteresis: a level does not fall while the evidence still reaches the level below it.
  ``ERROR`` steps down after ``clear_windows`` (N) consecutive windows with score below both
  ``clear_ratio * k_error`` and ``k_warn`` (to OK if, over the same windows, the score was also
  below ``clear_ratio * k_warn``); ``WARN`` clears after N consecutive windows with score
  < ``clear_ratio * k_warn``. A crack whose score hovers between ``k_warn`` and ``k_error`` (a
  noisy indicator near the ERROR threshold) so keeps its ERROR instead of flapping
  ERROR -> WARN -> ERROR every few windows; stepping down to WARN only for evidence below
  ``k_warn`` delays no alarm (raising is unchanged) and only holds a raised ERROR longer.
* ``NOT_APPLICABLE`` (not an alarm): the window is not judgeable (see above): a transient, or an
  operating point outside the baseline's. The thresholds mean nothing there; the persistence
  counters are reset and monitoring restarts from ``OK`` once the windows are judgeable again, so
  an excursion never leaves an alarm latched.

The thresholds are in units of the baseline's own spread, so their false-alarm rate depends on how
Gaussian the healthy indicator values are and on how well ``K`` healthy revolutions estimate the
spread. The extreme-value indicators (Max, Min, Peak, crest factor) have Gumbel-like tails, far
heavier than a Gaussian's (``benchmarks/healthy_tail.py`` measures them; README, "Detection
quality"). Overlapping windows share revolutions, so one outlying revolution enters ``N / H``
consecutive windows: persistence only protects against it when
``raise_windows * hop_revolutions > window_revolutions``.

**Severity** is a heuristic crack grade 0-4 on the scale of Ren et al. (2022, section 4.3,
grade 0 = healthy, 1-4 = growing crack depth or angle): the number of ``severity_z_edges`` the
score reaches, at least 1 while an alarm is raised and 0 otherwise. The score grows much faster
than the crack (NA4, a fourth moment over the healthy variance, grows with the square of the
residual energy), so the default edges (5, 1e3, 5e4, 2e6) are spaced geometrically; they were
set from the simulator's crack grades at 50 deg, default noise, measured in
``benchmarks/bench_detection_conditions.py`` (see ``docs/monitor.md``). A z-score is not a crack
size: it depends on the noise level, the window length and the transfer path, so the edges must
be calibrated against simulated grades of the channel in use before the grade is read as a crack
depth.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.validation import require_int, require_range

from .baseline import OperatingPoint
from .indicators import INDICATOR_DIRECTIONS, INDICATOR_NAMES

#: Indicators monitored by default (see :class:`AlarmConfig`).
MONITORED_INDICATORS: tuple[str, ...] = ("rms", "variance", "kurtosis", "fm4", "na4")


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
        WARN threshold in baseline standard deviations (> 0). Default 5. The healthy tails of
        the fourth-moment indicators (kurtosis, FM4, NA4) are far heavier than a Gaussian's, so
        single healthy windows pass 5 now and then; persistence (``raise_windows``) is what keeps
        them from raising WARN (docs/monitor.md, "False alarms";
        ``benchmarks/healthy_tail.py``, ``benchmarks/bench_detection_conditions.py``).
    k_error : float
        ERROR threshold (> ``k_warn``). Default 10, twice the WARN threshold.
    k_immediate : float
        Score at which one window raises ERROR without persistence (>= ``k_error``). Default 50:
        judged healthy windows of the simulator stay below 5, ten times lower.
    clear_ratio : float
        Clear thresholds as a fraction of the raise thresholds, in (0, 1). Default 0.75 (ERROR
        steps down only below ``k_warn`` as well, see the module docstring).
    raise_windows : int
        Consecutive windows over a threshold needed to raise its level (M >= 1). Default 5:
        with the detector's windows of 20 revolutions and hop of 5, the first and the last of
        them share no revolution (``raise_windows * hop_revolutions > window_revolutions``), so
        one outlying stretch of revolutions, which enters 4 consecutive windows, cannot raise a
        level on its own.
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
    amplitude_tolerance_fraction : float
        Largest relative difference of a window's regular RMS from the baseline's, in [0, 1]:
        the load seen in the data (the mesh harmonics grow with the transmitted force), checked
        whatever the declared torque says. Default 0.15, above the torque tolerance because the
        regular amplitude also varies with speed.
    steady_speed_fraction : float
        Largest relative speed difference between the revolutions of a window, in [0, 1];
        above it the window spans a speed change (transient). Default 0.01, a third of the
        speed tolerance: a slow wander of the speed (the TSA is taken in the angle domain, so it
        only smears the regular part slightly) is judged, a step or a run-up is not.
    steady_amplitude_fraction : float
        Largest relative difference of the regular RMS between the revolutions of a window,
        in [0, 1] (a load step, or a resonance crossed), or ``steady_scatter_factor`` times the
        baseline's scatter of that RMS between healthy revolutions if larger (heavy noise).
        Default 0.03.
    steady_scatter_factor : float
        See ``steady_amplitude_fraction`` (>= 0). Default 6: the range of 20 Gaussian values
        exceeds 6 standard deviations in about 1 % of the windows.
    indicators : tuple of str
        Indicators whose z-scores are monitored (non-empty subset of ``INDICATOR_NAMES``).
        Default :data:`MONITORED_INDICATORS`: the energy and shape indicators. The extreme
        values (Max, Min, Peak, crest factor) are still computed and reported; their healthy
        tails are Gumbel-like (the largest of ``P`` samples), so on the simulator they reached
        one-sided z-scores of 5-6 in healthy windows within minutes, while a crack moves RMS,
        kurtosis and NA4 as early.
    """

    k_warn: float = 5.0
    k_error: float = 10.0
    k_immediate: float = 50.0
    clear_ratio: float = 0.75
    raise_windows: int = 5
    clear_windows: int = 5
    severity_z_edges: tuple[float, float, float, float] = (5.0, 1e3, 5e4, 2e6)
    speed_tolerance_fraction: float = 0.03
    torque_tolerance_fraction: float = 0.10
    amplitude_tolerance_fraction: float = 0.15
    steady_speed_fraction: float = 0.01
    steady_amplitude_fraction: float = 0.03
    steady_scatter_factor: float = 6.0
    indicators: tuple[str, ...] = MONITORED_INDICATORS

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
        for name in ("amplitude_tolerance_fraction", "steady_speed_fraction",
                     "steady_amplitude_fraction"):
            require_range(name, getattr(self, name), 0.0, 1.0)
        require_range("steady_scatter_factor", self.steady_scatter_factor, 0.0, 1e3)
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

    def is_step(self, before: OperatingPoint, after: OperatingPoint) -> bool:
        """Whether a declared change is a step: speed by more than ``steady_speed_fraction``,
        or torque by more than ``steady_amplitude_fraction`` (relative to the larger)."""
        return not (abs(after.speed_rpm - before.speed_rpm)
                    <= self.steady_speed_fraction * max(before.speed_rpm, after.speed_rpm)
                    and abs(after.torque_Nm - before.torque_Nm)
                    <= self.steady_amplitude_fraction * max(abs(before.torque_Nm),
                                                            abs(after.torque_Nm)))

    def window_inapplicability(self, revolution_speeds_rpm: np.ndarray,
                               revolution_regular_rms: np.ndarray, regular_rms: float,
                               baseline_regular_rms: float,
                               baseline_rms_scatter: float = 0.0) -> str | None:
        """Why a window cannot be judged from its own data, or None.

        Parameters
        ----------
        revolution_speeds_rpm : array_like, shape (N,)
            Mean speed over each revolution of the window.
        revolution_regular_rms : array_like, shape (N,)
            RMS of the regular part of each revolution (one revolution, not averaged).
        regular_rms : float
            RMS of the regular part of the window's synchronous average.
        baseline_regular_rms : float
            The baseline's (:attr:`gear_monitor.baseline.Baseline.regular_rms`).
        baseline_rms_scatter : float
            The baseline's :attr:`gear_monitor.baseline.Baseline.regular_rms_scatter`.
        """
        amplitude_tolerance = max(self.steady_amplitude_fraction,
                                  self.steady_scatter_factor * baseline_rms_scatter)
        for values, tolerance, what, unit in (
                (revolution_speeds_rpm, self.steady_speed_fraction, "speed", " rpm"),
                (revolution_regular_rms, amplitude_tolerance, "regular amplitude", "")):
            low, high = float(np.min(values)), float(np.max(values))
            if not high - low <= tolerance * abs(high):
                shown = f"{low:.1f} .. {high:.1f}{unit}" if unit else f"{low:.3g} .. {high:.3g}"
                return (f"transient: {what} {shown} within the window (steady within "
                        f"{100 * tolerance:g} %)")
        ratio = regular_rms / baseline_regular_rms
        if not abs(ratio - 1.0) <= self.amplitude_tolerance_fraction:
            return (f"regular amplitude {100 * ratio:.0f} % of the baseline's (load outside it, "
                    f"+- {100 * self.amplitude_tolerance_fraction:g} %)")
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
        Monitored indicators with a one-sided z-score ``>= k_warn`` in this window.
    score : float
        Largest one-sided z-score over the monitored indicators (NaN when not applicable).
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
        self._directions = np.array([INDICATOR_DIRECTIONS[i] for i in self._columns], dtype=float)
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
               measured_speed_rpm: float | None = None,
               not_applicable_reason: str | None = None) -> AlarmDecision:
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
        not_applicable_reason : str, optional
            Why the caller found the window not judgeable (e.g.
            :meth:`AlarmConfig.window_inapplicability`); checked after the operating point.
        """
        config = self._config
        reason = config.inapplicability(self._baseline_operating_point, operating_point,
                                        measured_speed_rpm) or not_applicable_reason
        if reason is not None:
            self._reset_counters()
            return self._conclude(time_s, AlarmLevel.NOT_APPLICABLE, math.nan, (), reason)

        magnitudes = np.asarray(z_scores, dtype=np.float64)[self._columns] * self._directions
        magnitudes[~(magnitudes > 0.0)] = 0.0  # NaN and the healthy direction: no evidence
        score = float(magnitudes.max())
        fired = tuple(self._names[magnitudes >= config.k_warn].tolist())
        self._above_warn = self._above_warn + 1 if score >= config.k_warn else 0
        self._above_error = self._above_error + 1 if score >= config.k_error else 0
        below_warn_clear = score < config.clear_ratio * config.k_warn
        # Below the WARN threshold too: ERROR does not fall while the evidence is still a WARN.
        below_error_clear = score < min(config.clear_ratio * config.k_error, config.k_warn)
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
                why = (f"score < {min(config.clear_ratio * config.k_error, config.k_warn):g} "
                       f"{cleared}")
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
