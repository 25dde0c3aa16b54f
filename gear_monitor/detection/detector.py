"""The crack monitor pipeline as one stateful object, fed with sample blocks.

``blocks -> RevolutionResampler -> (learning: BaselineBuilder) -> SlidingSynchronousAverage ->
operating-point and steadiness checks -> residual = window TSA minus its own regular components,
over their RMS -> indicators -> z-scores against the healthy spread -> AlarmMonitor``

A window is judged only if it is steady and at the baseline's operating point, as declared and
as seen in the data (speed and regular amplitude of each of its revolutions, regular amplitude
of the window, :meth:`gear_monitor.alarms.AlarmConfig.window_inapplicability`), and if it starts
after the last step of the declared operating point (a change beyond the steadiness tolerances,
:meth:`gear_monitor.alarms.AlarmConfig.is_step`); otherwise it is ``NOT_APPLICABLE``.

The first ``settle_revolutions`` complete revolutions after the start and after every stream
discontinuity are skipped (a restarted simulation starts with a transient); the next
``baseline_revolutions`` learn the baseline unless one is given; from then on every
``hop_revolutions`` revolutions give a :class:`WindowResult` for the last ``window_revolutions``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from gear_monitor.errors import BaselineMismatchError
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.numerics.limits import PASS_FRACTION
from gear_vibration_sim.validation import require_int, require_range

from .alarms import AlarmConfig, AlarmLevel, AlarmMonitor, AlarmTransition
from .baseline import Baseline, BaselineBuilder, OperatingPoint, minimum_baseline_revolutions
from .indicators import BAND_TAPER_FRACTION, Indicators, RegularComponents, normalised_residual, regular_rms
from .interpolation import SINC_STOP
from .resampling import DEFAULT_POINTS_PER_REVOLUTION, RevolutionBatch, RevolutionResampler
from .stream_events import StreamEvent
from .synchronous_average import SlidingSynchronousAverage


@dataclass(frozen=True)
class DetectorConfig:
    """Parameters of :class:`CrackDetector`.

    Parameters
    ----------
    channel : str
        Simulator channel monitored (recorded in the baseline). Default ``pinion_y_acc_m_s2``,
        the pinion acceleration along the line of action, where the mesh force acts.
    points_per_revolution : int
        Angle points ``P`` per revolution. Default ``DEFAULT_POINTS_PER_REVOLUTION`` (1024): at
        least the 640 samples per revolution of the default 25.6 kHz at 2400 rpm (no aliasing
        there), a fast FFT size, about 41 points per mesh period. With fewer points than
        samples per revolution ``S`` (slower speeds), orders above ``P - 0.55 S`` hold folded
        content and the analysis band ends there (``SINC_STOP``): the whole band needs
        ``P >= (band_fraction + 0.55) S``, so raise ``P`` for slow machines.
    baseline_revolutions : int
        Healthy revolutions ``K`` averaged into the baseline (at least ``N + 9 H``, ten windows
        for the spread). Default 400: 10 s at 2400 rpm, 39 windows (20 independent ones) for
        the indicator spread, and a regular signal whose own noise is ``sqrt(N / K) = 22 %`` of
        a window's.
    settle_revolutions : int
        Revolutions skipped after the start and after each discontinuity (>= 0). Default 10.
    window_revolutions : int
        Revolutions ``N`` per monitored window (>= 2). Default 20: 0.5 s at 2400 rpm; averaging
        divides the non-synchronous noise by ``sqrt(20) = 4.5``.
    hop_revolutions : int
        Revolutions ``H`` between window ends (>= 1). Default 5: a result every 0.125 s at
        2400 rpm. One outlying revolution enters ``N / H = 4`` consecutive windows, more than the
        three the alarm persistence needs, so persistence alone does not protect against a single
        wild revolution; measured on the simulator (``benchmarks/bench_detection.py``), healthy
        runs at the default noise raised no false alarm in 10 minutes, and a 0.5 mm crack is
        reported about twice as fast as with ``H = 10``.
    components : RegularComponents
        Regular meshing components removed to get the residual: mesh order 25 with one sideband
        on each side of every harmonic (the difference signal of Lebold et al. 2000), shaft
        orders 1-2.
    spread_floor_fraction : float
        See :func:`gear_monitor.baseline.build_baseline`. Default 1e-6.
    condition_spread_fraction : float
        See :func:`gear_monitor.baseline.build_baseline`. Default 0.03: a load 10 % below the
        baseline's (the torque tolerance) over a fixed noise floor raises the residual RMS ratio
        by about 10 %, i.e. 3.3 such spreads, under ``k_warn``.
    band_fraction : float
        Analysis band as a fraction of the sample rate, in (0, 0.5]: a learned baseline takes
        the orders up to ``band_fraction`` x the samples per revolution at its speed
        (:attr:`~gear_monitor.detection.baseline.Baseline.top_order`), and every window is
        analysed in those orders. Default ``PASS_FRACTION`` (fs / 2.56), the alias-free band of
        the simulator's output and the analysers' convention; 0.5 takes everything up to the
        Nyquist frequency (what the transition band folded in included).
    sample_rate_hz : float or None
        Nominal sample rate for the gap check and the analysis band; ``None`` estimates it from
        the stream.
    gap_tolerance : float
        Relative time-step excess taken as a gap. Default 0.5.
    alarm : AlarmConfig
        Alarm thresholds, persistence, hysteresis and operating-point tolerances.
    """

    channel: str = "pinion_y_acc_m_s2"
    points_per_revolution: int = DEFAULT_POINTS_PER_REVOLUTION
    baseline_revolutions: int = 400
    settle_revolutions: int = 10
    window_revolutions: int = 20
    hop_revolutions: int = 5
    components: RegularComponents = field(
        default_factory=lambda: RegularComponents(mesh_sidebands=1))
    spread_floor_fraction: float = 1e-6
    condition_spread_fraction: float = 0.03
    band_fraction: float = PASS_FRACTION
    sample_rate_hz: float | None = None
    gap_tolerance: float = 0.5
    alarm: AlarmConfig = field(default_factory=AlarmConfig)

    def __post_init__(self) -> None:
        if self.channel not in CHANNEL_NAMES:
            raise ParameterError("channel", self.channel, "one of " + ", ".join(CHANNEL_NAMES))
        if not isinstance(self.components, RegularComponents):
            raise ParameterError("components", self.components, "a RegularComponents")
        if not isinstance(self.alarm, AlarmConfig):
            raise ParameterError("alarm", self.alarm, "an AlarmConfig")
        require_int("points_per_revolution", self.points_per_revolution,
                    self.components.minimum_points(), 1 << 16)
        window = require_int("window_revolutions", self.window_revolutions, 2, 100000)
        hop = require_int("hop_revolutions", self.hop_revolutions, 1, 100000)
        require_int("baseline_revolutions", self.baseline_revolutions,
                    minimum_baseline_revolutions(window, hop), 10 ** 7)
        points = self.points_per_revolution
        most = MAX_BASELINE_VALUES // points
        least = minimum_baseline_revolutions(window, hop)
        if least > most:
            raise ParameterError("window_revolutions/hop_revolutions", (window, hop),
                                 f"N + 9 H <= {most} at points_per_revolution = {points} (the "
                                 f"baseline holds revolutions x points <= {MAX_BASELINE_VALUES} "
                                 f"samples)")
        if self.baseline_revolutions > most:
            raise ParameterError(
                "baseline_revolutions", self.baseline_revolutions,
                f"an integer in [{least}, {most}] at points_per_revolution = {points} (the "
                f"baseline holds revolutions x points <= {MAX_BASELINE_VALUES} samples)")
        require_int("settle_revolutions", self.settle_revolutions, 0, 10 ** 7)
        require_range("spread_floor_fraction", self.spread_floor_fraction, 0.0, 1.0)
        require_range("condition_spread_fraction", self.condition_spread_fraction, 0.0, 1.0)
        require_range("band_fraction", self.band_fraction, 0.0, 0.5, low_open=True)
        if self.sample_rate_hz is not None:
            require_range("sample_rate_hz", self.sample_rate_hz, 0.0, low_open=True, unit="Hz")
        require_range("gap_tolerance", self.gap_tolerance, 0.0, 1e3, low_open=True)


class DetectorEventKind(enum.Enum):
    """Events of the detector itself (stream and alarm events have their own types)."""

    BASELINE_LEARNED = "baseline_learned"
    #: The operating point changed while learning: the revolutions collected were dropped.
    BASELINE_RESTARTED = "baseline_restarted"
    #: Samples of the channel, the shaft angle or the time were non-finite or beyond
    #: :data:`SAMPLE_MAGNITUDE_LIMIT` (reported once per run of bad data).
    BAD_DATA = "bad_data"


#: Largest magnitude a sample may have; beyond it (or non-finite) it is bad data, dropped and
#: reported, never judged. No channel of a gearbox comes near it in SI units, and the fourth
#: powers of the indicators (kurtosis, FM4, NA4) of samples below it stay far inside float64
#: (1e120 x 1e5 points), where a sample of 1e300 made the scores infinite.
SAMPLE_MAGNITUDE_LIMIT = 1e30
#: Most samples (revolutions x points) a baseline learns from. The builder holds them and their
#: window sums (two to three float64 copies), so this caps learning near 0.8 GB; the default,
#: 400 x 1024, is 1/80 of it. 1e6 revolutions of 1024 points asked for 7.6 GiB at once.
MAX_BASELINE_VALUES = 1 << 25


@dataclass(frozen=True)
class DetectorEvent:
    """A detector event at ``time_s`` with a human-readable ``message``."""

    kind: DetectorEventKind
    time_s: float
    message: str


@dataclass(frozen=True)
class WindowResult:
    """Verdict on one window of ``window_revolutions`` revolutions.

    Attributes
    ----------
    start_time_s, end_time_s : float
        Start of the first and end of the last revolution of the window.
    last_revolution_index : int
        Index of the window's last revolution (see ``RevolutionBatch.index``).
    speed_rpm : float
        Mean pinion speed measured over the window.
    indicators : Indicators
        Indicator values.
    z_scores : Indicators
        ``(value - healthy mean) / healthy spread`` per indicator.
    score : float
        Largest one-sided z-score of the monitored indicators (NaN when not applicable).
    level : AlarmLevel
        Level after this window.
    severity : int
        Heuristic crack grade 0-4 (see :mod:`gear_monitor.detection.alarms`).
    fired : tuple of str
        Indicators with a one-sided z-score ``>= k_warn`` in this window.
    """

    start_time_s: float
    end_time_s: float
    last_revolution_index: int
    speed_rpm: float
    indicators: Indicators
    z_scores: Indicators
    score: float
    level: AlarmLevel
    severity: int
    fired: tuple[str, ...]


Event = StreamEvent | AlarmTransition | DetectorEvent


@dataclass(frozen=True)
class DetectorOutput:
    """What one :meth:`CrackDetector.feed` produced, in time order within each list."""

    results: list[WindowResult]
    events: list[Event]


def check_baseline(baseline: Baseline, config: DetectorConfig) -> None:
    """Raise :class:`BaselineMismatchError` if ``baseline`` was not learned like ``config``."""
    for name, baseline_value, expected in (
            ("channel", baseline.channel, config.channel),
            ("points_per_revolution", baseline.points_per_revolution,
             config.points_per_revolution),
            ("window_revolutions", baseline.window_revolutions, config.window_revolutions),
            ("components", baseline.components, config.components)):
        if baseline_value != expected:
            raise BaselineMismatchError(name, baseline_value, expected)


def bad_samples(time_s: np.ndarray, angle_rad: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Mask of the samples the detector cannot use: non-finite or beyond
    :data:`SAMPLE_MAGNITUDE_LIMIT` in the time, the shaft angle or the channel."""
    with np.errstate(invalid="ignore"):
        bad = ~(np.isfinite(values) & np.isfinite(angle_rad) & np.isfinite(time_s))
        bad |= np.abs(values) > SAMPLE_MAGNITUDE_LIMIT
        bad |= np.abs(angle_rad) > SAMPLE_MAGNITUDE_LIMIT
        bad |= np.abs(time_s) > SAMPLE_MAGNITUDE_LIMIT
    return bad


class CrackDetector:
    """Stream crack detector: learns or takes a baseline, then judges sliding windows.

    Parameters
    ----------
    config : DetectorConfig
        Parameters.
    baseline : Baseline, optional
        A baseline to monitor against from the start (no learning phase).

    Raises
    ------
    BaselineMismatchError
        If ``baseline`` does not match ``config`` (channel, points, window length, components).
    """

    def __init__(self, config: DetectorConfig | None = None, baseline: Baseline | None = None):
        self._config = DetectorConfig() if config is None else config
        self._resampler = RevolutionResampler(self._config.points_per_revolution,
                                              sample_rate_hz=self._config.sample_rate_hz,
                                              gap_tolerance=self._config.gap_tolerance)
        self._windows = SlidingSynchronousAverage(self._config.window_revolutions,
                                                  self._config.hop_revolutions)
        self._builder: BaselineBuilder | None = None
        self._baseline: Baseline | None = None
        self._alarm: AlarmMonitor | None = None
        # The declared operating point at its last step, and the time of that step.
        self._declared: OperatingPoint | None = None
        self._declared_since_s = -math.inf
        # Index, speed (rpm) and regular RMS of the revolutions of the windows to come.
        self._revolution_stats = np.empty((3, 0))
        # Bad samples since the last judged window, and in all; time of the last good sample.
        self._bad_samples = 0
        self._bad_samples_total = 0
        self._last_good_time_s = math.nan
        self._bad_until_s = -math.inf        # end of the last block that held bad samples
        if baseline is not None:
            check_baseline(baseline, self._config)
            self._use(baseline)

    def _use(self, baseline: Baseline) -> None:
        self._baseline = baseline
        self._alarm = AlarmMonitor(self._config.alarm, baseline.operating_point)

    @property
    def config(self) -> DetectorConfig:
        """The parameters."""
        return self._config

    @property
    def baseline(self) -> Baseline | None:
        """The baseline in use (``None`` while learning)."""
        return self._baseline

    @property
    def learning_progress(self) -> tuple[int, int]:
        """Baseline revolutions collected and needed (equal once a baseline is in use)."""
        needed = self._config.baseline_revolutions
        if self._baseline is not None:
            return self._baseline.revolution_count, self._baseline.revolution_count
        return (0 if self._builder is None else self._builder.collected), needed

    @property
    def bad_samples(self) -> int:
        """Bad samples (non-finite, or beyond :data:`SAMPLE_MAGNITUDE_LIMIT`, in the channel, the
        shaft angle or the time) since the last judged window: while > 0 the monitor is blind
        (state ``bad_data``), whatever :attr:`level` says."""
        return self._bad_samples

    @property
    def bad_samples_total(self) -> int:
        """Bad samples since the start."""
        return self._bad_samples_total

    @property
    def level(self) -> AlarmLevel | None:
        """Current alarm level (``None`` while learning)."""
        return None if self._alarm is None else self._alarm.level

    def revolutions_before_output(self) -> int:
        """Fewest revolutions still to be completed before :meth:`feed` can return a window's
        verdict or the learned baseline (while learning, at most a hop: its progress is news).

        Samples that complete fewer can be held and fed later with the ones that follow without
        delaying any verdict (the live monitor does so, :class:`~gear_monitor.detection.pipeline.
        StreamMonitor`); feeding earlier is always allowed.
        """
        settling = max(self._config.settle_revolutions - self._resampler.revolutions_in_segment,
                       0)
        if self._baseline is None:
            # Learning reports no verdict, but its progress is reported every hop.
            collected = 0 if self._builder is None else self._builder.collected
            return settling + min(max(self._config.baseline_revolutions - collected, 1),
                                  self._config.hop_revolutions)
        return settling + self._windows.revolutions_to_next_window(self._resampler.segment)

    def reset_stream(self) -> None:
        """Forget the partial revolution and window (e.g. after re-subscribing); keeps the
        baseline, the learning progress and the alarm level."""
        self._resampler.reset()
        self._windows.reset()

    def feed(self, time_s: np.ndarray, angle_rad: np.ndarray, values: np.ndarray, *,
             operating_point: OperatingPoint,
             sample_index: np.ndarray | None = None) -> DetectorOutput:
        """Process one block of samples.

        Parameters
        ----------
        time_s, angle_rad, values, sample_index : array_like, shape (n,)
            As in :meth:`gear_monitor.synchronous.RevolutionResampler.push`; ``values`` is the
            configured channel.
        operating_point : OperatingPoint
            Declared operating point during the block.

        Returns
        -------
        DetectorOutput
            Window results completed by the block and the events (stream discontinuities,
            baseline learned or restarted, alarm transitions).
        """
        if not isinstance(operating_point, OperatingPoint):
            raise ParameterError("operating_point", operating_point, "an OperatingPoint")
        if len(time_s) and (self._declared is None
                            or self._config.alarm.is_step(self._declared, operating_point)):
            if self._declared is not None:
                self._declared_since_s = float(np.asarray(time_s, dtype=np.float64)[0])
            self._declared = operating_point
        events: list[Event] = []
        time_s, values = self._screen(time_s, angle_rad, values, events)
        resampled = self._resampler.push(time_s, angle_rad, values, sample_index)
        events.extend(resampled.events)
        revolutions = resampled.revolutions
        settle = self._config.settle_revolutions
        if settle and len(revolutions):
            revolutions = revolutions.select(revolutions.index_in_segment >= settle)
        if self._baseline is None and len(revolutions):
            revolutions = self._learn(revolutions, operating_point, events)
        results: list[WindowResult] = []
        if self._baseline is None or not len(revolutions):
            return DetectorOutput(results, events)

        windows = self._windows.push(revolutions)
        self._remember(revolutions)
        if not len(windows):
            return DetectorOutput(results, events)
        # One spectrum per window gives both the residual judged and its regular RMS.
        residual, window_rms = normalised_residual(windows.averages, self._baseline.components,
                                                   self._baseline.top_order)
        indicator_values, z_scores = self._baseline.evaluate_residual(residual)
        speeds_rpm = windows.speed_rpm
        index, revolution_speed, revolution_rms = self._revolution_stats
        window = self._config.window_revolutions
        for i in range(len(windows)):
            last = windows.last_revolution_index[i]
            mine = (index > last - window) & (index <= last)
            reason = self._config.alarm.window_inapplicability(
                revolution_speed[mine], revolution_rms[mine], float(window_rms[i]),
                self._baseline.regular_rms, self._baseline.regular_rms_scatter)
            if reason is None and windows.start_time_s[i] <= self._declared_since_s:
                reason = (f"operating point changed at t = {self._declared_since_s:.3f} s, "
                          "within the window")
            decision = self._alarm.update(windows.end_time_s[i], z_scores[i], operating_point,
                                          float(speeds_rpm[i]), reason)
            results.append(WindowResult(
                float(windows.start_time_s[i]), float(windows.end_time_s[i]),
                int(windows.last_revolution_index[i]), float(speeds_rpm[i]),
                Indicators.from_array(indicator_values[i]), Indicators.from_array(z_scores[i]),
                decision.score, decision.level, decision.severity, decision.fired))
            if decision.transition is not None:
                events.append(decision.transition)
        if self._bad_samples and any(r.start_time_s > self._bad_until_s for r in results):
            self._bad_samples = 0  # a window after the bad data was judged: good again
        return DetectorOutput(results, events)

    def _screen(self, time_s, angle_rad, values, events: list[Event]
                ) -> tuple[np.ndarray, np.ndarray]:
        """Count the bad samples of a block and mark them non-finite, so that the resampler
        drops them (a discontinuity); report the first of a run of bad data as an event."""
        time_s = np.asarray(time_s, dtype=np.float64)
        values = np.asarray(values, dtype=np.float64)
        angle = np.asarray(angle_rad, dtype=np.float64)
        if time_s.shape != values.shape or angle.shape != values.shape:
            return time_s, values  # the resampler reports the shapes
        bad = bad_samples(time_s, angle, values)
        good_times = time_s[~bad]
        count = int(np.count_nonzero(bad))
        if count:
            if self._bad_samples == 0:
                # Dated by the last good sample before it (a bad sample's time may be bad too).
                first = int(np.argmax(bad))
                earlier = time_s[:first][~bad[:first]]
                at = float(earlier[-1]) if earlier.size else self._last_good_time_s
                events.append(DetectorEvent(
                    DetectorEventKind.BAD_DATA, at,
                    f"bad data: {count} of {values.size} samples of {self._config.channel}, the "
                    f"shaft angle or the time are non-finite or beyond "
                    f"{SAMPLE_MAGNITUDE_LIMIT:g}; the windows holding them are not judged"))
            self._bad_samples += count
            self._bad_samples_total += count
            values = np.where(bad, np.nan, values)
        if good_times.size:
            self._last_good_time_s = float(good_times[-1])
        if count:
            self._bad_until_s = max(self._bad_until_s, self._last_good_time_s)
        return time_s, values

    def _remember(self, revolutions: RevolutionBatch) -> None:
        """Keep speed and regular RMS of the last revolutions, for the steadiness check."""
        if not len(revolutions):
            return
        rms = regular_rms(revolutions.samples, self._baseline.components,
                          self._baseline.top_order)
        speed = 60.0 / (revolutions.end_time_s - revolutions.start_time_s)
        stats = np.concatenate((self._revolution_stats,
                                np.stack((revolutions.index.astype(np.float64), speed, rms))),
                               axis=1)
        # A window completed now reaches back at most N - 1 revolutions before this batch.
        self._revolution_stats = stats[:, -(self._config.window_revolutions - 1
                                            + len(revolutions)):]

    def _learn(self, revolutions: RevolutionBatch, operating_point: OperatingPoint,
               events: list[Event]) -> RevolutionBatch:
        """Feed the baseline builder; return the revolutions left once the baseline exists."""
        config = self._config
        if self._builder is not None:
            reason = config.alarm.inapplicability(self._builder.operating_point, operating_point)
            if reason is not None:
                events.append(DetectorEvent(
                    DetectorEventKind.BASELINE_RESTARTED, float(revolutions.start_time_s[0]),
                    f"baseline learning restarted after {self._builder.collected} revolutions: "
                    f"{reason}"))
                self._builder = None
        if self._builder is None:
            self._builder = BaselineBuilder(
                config.baseline_revolutions, operating_point, config.channel,
                window_revolutions=config.window_revolutions,
                hop_revolutions=config.hop_revolutions, components=config.components,
                spread_floor_fraction=config.spread_floor_fraction,
                condition_spread_fraction=config.condition_spread_fraction)
        used = len(revolutions)
        rest = self._builder.add(revolutions)
        if not self._builder.is_complete:
            return rest
        end_time = float(revolutions.end_time_s[used - len(rest) - 1])
        # The band in shaft orders at the learned speed: band_fraction x samples per revolution,
        # and no higher than what resampling onto fewer points than that leaves unfolded.
        samples_per_revolution = self._builder.mean_revolution_s / self._resampler.sample_period_s
        top_order = min(config.band_fraction * samples_per_revolution,
                        config.points_per_revolution - SINC_STOP * samples_per_revolution)
        # Never so low that the first mesh harmonic leaves the band (too few points per
        # revolution for the speed: see ``points_per_revolution``).
        top_order = max(top_order, config.components.minimum_points() / 2.0
                        / (1.0 - BAND_TAPER_FRACTION))
        self._use(self._builder.build(top_order))
        self._builder = None
        events.append(DetectorEvent(
            DetectorEventKind.BASELINE_LEARNED, end_time,
            f"baseline learned from {config.baseline_revolutions} revolutions at "
            f"{self._baseline.operating_point.speed_rpm:g} rpm, "
            f"{self._baseline.operating_point.torque_Nm:g} N m"))
        return rest
