"""The healthy reference: indicator statistics of healthy windows, learned from revolutions.

The residual is self-referenced (:func:`gear_monitor.indicators.normalised_residual`): every
window's own regular meshing components are removed, so the baseline is not subtracted from the
signal. What the baseline supplies is the healthy distribution of each indicator over sliding
windows of ``K`` healthy revolutions (the window length and hop of the monitor), which scales the
alarm thresholds (:mod:`gear_monitor.detection.alarms`), the RMS of the healthy regular signal (a load
check from the data) and the operating point it was learned at. The synchronous average of the
healthy revolutions is kept as the paper's "regular signal" (Ren et al. 2022, section 4.3) for
plots and comparison.

Format version 3 (this one) stores the statistics of the self-referenced residual and the
regular RMS, and the analysis band they were taken in (``top_order``). Version 2 files hold the
same statistics over all orders and are read with ``top_order = None`` (no band limit), so a
monitor using one behaves as before; version 1 files held those of the baseline-subtracted
residual and are refused.
"""

from __future__ import annotations

import math
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gear_monitor.errors import BaselineFileError, SignalShapeError
from gear_vibration_sim.errors import GearSimError, ParameterError
from gear_vibration_sim.numerics.channels import CHANNEL_NAMES
from gear_vibration_sim.validation import require_finite, require_int, require_range

from .indicators import INDICATOR_NAMES, RegularComponents, indicator_array, normalised_residual, regular_rms
from .resampling import RevolutionBatch
from .synchronous_average import window_ends, window_means

BASELINE_FORMAT = "gear_monitor.baseline"
BASELINE_FORMAT_VERSION = 3
#: Versions :meth:`Baseline.load` reads (2: without an analysis band).
READABLE_FORMAT_VERSIONS = (2, 3)

#: Fields of a baseline file holding one value, and those holding arrays.
_SCALAR_FIELDS = ("format", "format_version", "na4_reference_variance", "regular_rms",
                  "regular_rms_scatter",
                  "speed_rpm", "torque_Nm",
                  "channel", "revolution_count", "window_revolutions", "hop_revolutions",
                  "mesh_order", "shaft_orders", "mesh_sidebands")
#: Added in version 3; NaN stands for ``None`` (no band limit).
_BAND_FIELD = "top_order"
_ARRAY_FIELDS = ("indicator_names", "average", "indicator_mean", "indicator_std",
                 "indicator_spread")

_VERSION_HINT = ("; version 1 held statistics of the baseline-subtracted residual, learn the "
                 "baseline again from a healthy recording (gear-monitor baseline)")

#: Fewest healthy windows from which an indicator's standard deviation is estimated.
MIN_BASELINE_WINDOWS = 10


def minimum_baseline_revolutions(window_revolutions: int, hop_revolutions: int) -> int:
    """Fewest healthy revolutions that give :data:`MIN_BASELINE_WINDOWS` windows."""
    return window_revolutions + (MIN_BASELINE_WINDOWS - 1) * hop_revolutions


@dataclass(frozen=True)
class OperatingPoint:
    """Operating condition of the gear pair.

    Parameters
    ----------
    speed_rpm : float
        Pinion speed in rev/min (> 0).
    torque_Nm : float
        Load torque in N m (the simulator's input torque).
    """

    speed_rpm: float
    torque_Nm: float

    def __post_init__(self) -> None:
        require_range("speed_rpm", self.speed_rpm, 0.0, low_open=True, unit="rpm")
        require_finite("torque_Nm", self.torque_Nm)


@dataclass(frozen=True, eq=False)
class Baseline:
    """Healthy reference of the monitor (arrays are stored read-only).

    Attributes
    ----------
    average : ndarray, shape (P,)
        Regular signal: synchronous average of the healthy revolutions.
    indicator_mean, indicator_std : ndarray, shape (9,)
        Mean and sample standard deviation (ddof = 1) of each indicator of
        :data:`~gear_monitor.indicators.INDICATOR_NAMES` over the healthy windows.
    indicator_spread : ndarray, shape (9,)
        Standard deviation used for z-scores: ``indicator_std`` floored (:func:`build_baseline`).
    na4_reference_variance : float
        Average variance of the healthy windows' normalised residuals, the NA4 denominator.
    regular_rms : float
        Mean RMS of the healthy windows' regular part, in the channel's unit.
    regular_rms_scatter : float
        Relative standard deviation of the regular RMS of single healthy revolutions (what
        noise alone does to the steadiness measure of :mod:`gear_monitor.detection.alarms`).
    operating_point : OperatingPoint
        Condition the baseline was learned at.
    channel : str
        Simulator channel the baseline was learned on.
    revolution_count : int
        Number ``K`` of healthy revolutions averaged.
    window_revolutions, hop_revolutions : int
        Window length ``N`` and hop ``H`` of the healthy windows; the indicator spread is valid
        only for windows of the same length.
    components : RegularComponents
        Regular meshing components removed to get the residual.
    top_order : float or None
        Upper edge, in shaft orders, of the analysis band the statistics were taken in (the
        acquisition's usable band at the baseline's speed); monitored windows are analysed in the
        same orders. ``None``: all orders (no band limit).
    """

    average: np.ndarray
    indicator_mean: np.ndarray
    indicator_std: np.ndarray
    indicator_spread: np.ndarray
    na4_reference_variance: float
    regular_rms: float
    regular_rms_scatter: float
    operating_point: OperatingPoint
    channel: str
    revolution_count: int
    window_revolutions: int
    hop_revolutions: int
    components: RegularComponents = field(default_factory=RegularComponents)
    top_order: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.operating_point, OperatingPoint):
            raise ParameterError("operating_point", self.operating_point, "an OperatingPoint")
        if not isinstance(self.components, RegularComponents):
            raise ParameterError("components", self.components, "a RegularComponents")
        average = np.array(self.average, dtype=np.float64)
        if average.ndim != 1 or not np.all(np.isfinite(average)):
            raise SignalShapeError("average must be a finite one-dimensional array")
        self.components.removed_orders(average.size)  # raises if P is too small
        object.__setattr__(self, "average", average)
        for name in ("indicator_mean", "indicator_std", "indicator_spread"):
            values = np.array(getattr(self, name), dtype=np.float64)
            if values.shape != (len(INDICATOR_NAMES),) or not np.all(np.isfinite(values)):
                raise SignalShapeError(f"{name} must hold {len(INDICATOR_NAMES)} finite values")
            values.setflags(write=False)
            object.__setattr__(self, name, values)
        average.setflags(write=False)
        if np.any(self.indicator_std < 0.0) or np.any(self.indicator_spread <= 0.0):
            raise ParameterError("indicator_spread", self.indicator_spread.tolist(),
                                 "> 0 (and indicator_std >= 0)")
        require_range("na4_reference_variance", self.na4_reference_variance, 0.0, low_open=True)
        require_range("regular_rms", self.regular_rms, 0.0, low_open=True)
        require_range("regular_rms_scatter", self.regular_rms_scatter, 0.0)
        if self.channel not in CHANNEL_NAMES:
            raise ParameterError("channel", self.channel, "one of " + ", ".join(CHANNEL_NAMES))
        require_int("window_revolutions", self.window_revolutions, 1)
        require_int("hop_revolutions", self.hop_revolutions, 1)
        require_int("revolution_count", self.revolution_count,
                    minimum_baseline_revolutions(self.window_revolutions, self.hop_revolutions))
        if self.top_order is not None:
            object.__setattr__(self, "top_order", require_range(
                "top_order", self.top_order, 0.0, low_open=True, unit="orders"))

    @property
    def points_per_revolution(self) -> int:
        """Number ``P`` of angle points per revolution."""
        return self.average.size

    def evaluate(self, window_averages: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indicators of window TSAs against this baseline, and their z-scores.

        Parameters
        ----------
        window_averages : ndarray, shape (W, P)
            Synchronous averages of monitored windows of ``window_revolutions`` revolutions.

        Returns
        -------
        values, z_scores : ndarray, shape (W, 9)
            Indicators (:func:`~gear_monitor.indicators.indicator_array` of each window's
            :func:`~gear_monitor.indicators.normalised_residual`) and
            ``(values - indicator_mean) / indicator_spread``.
        """
        window_averages = np.asarray(window_averages, dtype=np.float64)
        if window_averages.ndim != 2 or window_averages.shape[1] != self.points_per_revolution:
            raise SignalShapeError(f"window_averages must have shape (W, "
                                   f"{self.points_per_revolution}), got {window_averages.shape}")
        residual, _ = normalised_residual(window_averages, self.components, self.top_order)
        return self.evaluate_residual(residual)

    def evaluate_residual(self, residual: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` of window residuals already computed with this baseline's
        components and band (:func:`~gear_monitor.indicators.normalised_residual`)."""
        values = indicator_array(residual, residual, self.na4_reference_variance)
        return values, (values - self.indicator_mean) / self.indicator_spread

    def save(self, path: str | os.PathLike) -> Path:
        """Write the baseline to an ``.npz`` file, atomically (a reader never sees half a file).

        Returns
        -------
        Path
            The file written (``path`` as given; no suffix is added).
        """
        path = Path(path)
        content = {
            "format": np.array(BASELINE_FORMAT),
            "format_version": np.array(BASELINE_FORMAT_VERSION),
            "indicator_names": np.array(INDICATOR_NAMES),
            "average": self.average,
            "indicator_mean": self.indicator_mean,
            "indicator_std": self.indicator_std,
            "indicator_spread": self.indicator_spread,
            "na4_reference_variance": np.array(self.na4_reference_variance),
            "regular_rms": np.array(self.regular_rms),
            "regular_rms_scatter": np.array(self.regular_rms_scatter),
            "speed_rpm": np.array(self.operating_point.speed_rpm),
            "torque_Nm": np.array(self.operating_point.torque_Nm),
            "channel": np.array(self.channel),
            "revolution_count": np.array(self.revolution_count),
            "window_revolutions": np.array(self.window_revolutions),
            "hop_revolutions": np.array(self.hop_revolutions),
            "mesh_order": np.array(self.components.mesh_order),
            "shaft_orders": np.array(self.components.shaft_orders),
            "mesh_sidebands": np.array(self.components.mesh_sidebands),
            _BAND_FIELD: np.array(math.nan if self.top_order is None else self.top_order),
        }
        descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name,
                                                 suffix=".tmp")
        try:
            with os.fdopen(descriptor, "wb") as stream:
                np.savez(stream, **content)
            os.replace(temporary, path)
        except BaseException:
            os.unlink(temporary)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Baseline:
        """Read a baseline written by :meth:`save`.

        Raises
        ------
        BaselineFileError
            If the file is missing, not a readable ``.npz`` (truncated, bad CRC), of another
            format or version, misses a field, or holds inconsistent values.
        """
        name = os.fspath(path)
        if os.path.exists(name) and not os.path.isfile(name):
            # A folder raises, but a FIFO would block the open until a writer appears.
            raise BaselineFileError(name, "not a regular file (a folder, FIFO or device)")
        try:
            if zipfile.is_zipfile(name):
                # np.load does not verify the members' CRC-32; a flipped bit would go unnoticed.
                with zipfile.ZipFile(name) as container:
                    damaged = container.testzip()
                if damaged is not None:
                    raise BaselineFileError(name, f"corrupted member {damaged} (bad CRC-32)")
            archive = np.load(name, allow_pickle=False)
            if not isinstance(archive, np.lib.npyio.NpzFile):
                raise BaselineFileError(name, "a single .npy array, not an .npz archive")
            with archive:
                content = {key: archive[key] for key in archive.files}
        except FileNotFoundError:
            raise BaselineFileError(name, "no such file") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise BaselineFileError(name, f"not a readable .npz file ({error})") from error
        version = content.get("format_version")
        if (version is not None and version.ndim == 0 and "format" in content
                and content["format"].ndim == 0 and content["format"].item() == BASELINE_FORMAT
                and version.item() not in READABLE_FORMAT_VERSIONS):
            raise BaselineFileError(name, f"format version {version.item()!r} is not one of the "
                                          f"supported {READABLE_FORMAT_VERSIONS}" + _VERSION_HINT)
        banded = version is not None and version.ndim == 0 and version.item() == BASELINE_FORMAT_VERSION
        scalar_fields = _SCALAR_FIELDS + ((_BAND_FIELD,) if banded else ())
        missing = [key for key in scalar_fields + _ARRAY_FIELDS if key not in content]
        if missing:
            raise BaselineFileError(name, "missing fields: " + ", ".join(missing))
        scalars = {}
        for key in scalar_fields:
            if content[key].ndim != 0:
                raise BaselineFileError(name, f"field {key} has shape {content[key].shape}, "
                                              "not a scalar")
            scalars[key] = content[key].item()
        if scalars["format"] != BASELINE_FORMAT:
            raise BaselineFileError(name, f"format {scalars['format']!r} is not "
                                          f"{BASELINE_FORMAT!r}")
        if scalars["format_version"] not in READABLE_FORMAT_VERSIONS:
            raise BaselineFileError(name, f"format version {scalars['format_version']!r} is "
                                          f"not one of the supported {READABLE_FORMAT_VERSIONS}"
                                          + _VERSION_HINT)
        top_order = scalars.get(_BAND_FIELD, math.nan)
        if content["indicator_names"].tolist() != list(INDICATOR_NAMES):
            raise BaselineFileError(name, "indicator names "
                                          f"{content['indicator_names'].tolist()} differ from "
                                          f"{list(INDICATOR_NAMES)}")
        try:
            return cls(
                average=content["average"],
                indicator_mean=content["indicator_mean"],
                indicator_std=content["indicator_std"],
                indicator_spread=content["indicator_spread"],
                na4_reference_variance=float(scalars["na4_reference_variance"]),
                regular_rms=float(scalars["regular_rms"]),
                regular_rms_scatter=float(scalars["regular_rms_scatter"]),
                operating_point=OperatingPoint(float(scalars["speed_rpm"]),
                                               float(scalars["torque_Nm"])),
                channel=str(scalars["channel"]),
                revolution_count=int(scalars["revolution_count"]),
                window_revolutions=int(scalars["window_revolutions"]),
                hop_revolutions=int(scalars["hop_revolutions"]),
                components=RegularComponents(int(scalars["mesh_order"]),
                                             int(scalars["shaft_orders"]),
                                             int(scalars["mesh_sidebands"])),
                top_order=None if math.isnan(float(top_order)) else float(top_order))
        except (GearSimError, TypeError, ValueError) as error:
            raise BaselineFileError(name, f"invalid content ({error})") from error


def build_baseline(revolutions: np.ndarray, operating_point: OperatingPoint, channel: str, *,
                   window_revolutions: int, hop_revolutions: int,
                   components: RegularComponents = RegularComponents(),
                   spread_floor_fraction: float = 1e-6,
                   condition_spread_fraction: float = 0.0,
                   top_order: float | None = None) -> Baseline:
    """Learn a baseline from ``K`` healthy resampled revolutions.

    The indicators of every window of ``N`` revolutions (one every ``H``) are those a monitored
    window gets (:meth:`Baseline.evaluate`); their mean and sample standard deviation are the
    healthy distribution. Each residual is the window's own, so no window is compared with an
    average that contains it.

    Parameters
    ----------
    revolutions : ndarray, shape (K, P)
        Healthy revolutions, e.g. :attr:`RevolutionBatch.samples`.
    operating_point : OperatingPoint
        Condition during those revolutions.
    channel : str
        Simulator channel they were taken from.
    window_revolutions, hop_revolutions : int
        Window length ``N`` and hop ``H`` of the monitor.
    components : RegularComponents
        Regular meshing components removed to get the residual.
    spread_floor_fraction : float
        Absolute lower bound ``f`` of each indicator's spread (``f^2`` for the variance); the
        indicators are dimensionless ratios to the regular RMS, so ``f`` is a fraction of it. It
        only matters for (nearly) noise-free signals, whose healthy windows are identical and
        would give infinite z-scores.
    condition_spread_fraction : float
        Lower bound ``c`` of each indicator's spread relative to its healthy mean, ``c |mean|``
        (``2 c |mean|`` for the variance, a square): the healthy variation that ``K``
        revolutions at one operating point do not show but neighbouring operating points within
        the tolerances do (e.g. a fixed sensor noise floor over a regular part that grows with
        load). 0 = the measured spread alone.
    top_order : float or None
        Upper edge of the analysis band in shaft orders (:attr:`Baseline.top_order`).

    Returns
    -------
    Baseline
    """
    samples = np.asarray(revolutions, dtype=np.float64)
    if samples.ndim != 2:
        raise SignalShapeError(f"revolutions must have shape (K, P), got {samples.shape}")
    window = require_int("window_revolutions", window_revolutions, 1)
    hop = require_int("hop_revolutions", hop_revolutions, 1)
    count = samples.shape[0]
    require_int("baseline_revolutions", count, minimum_baseline_revolutions(window, hop))
    floor_fraction = require_range("spread_floor_fraction", spread_floor_fraction, 0.0, 1.0)
    condition_fraction = require_range("condition_spread_fraction", condition_spread_fraction,
                                       0.0, 1.0)

    window_averages = window_means(samples, window_ends(0, count, window, hop), window)
    residual, window_rms = normalised_residual(window_averages, components, top_order)
    residual = np.nan_to_num(residual)
    # Floored so that signals made only of regular components still give a usable baseline.
    reference_variance = max(float(np.mean(np.var(residual, axis=-1))), np.finfo(float).tiny)
    values = indicator_array(residual, residual, reference_variance)

    revolution_rms = regular_rms(samples, components, top_order)
    scatter = float(np.std(revolution_rms) / max(np.mean(revolution_rms), np.finfo(float).tiny))
    mean = np.nan_to_num(values.mean(axis=0))
    floor = np.array([floor_fraction ** 2 if name == "variance" else floor_fraction
                      for name in INDICATOR_NAMES])
    relative = np.array([2.0 * condition_fraction if name == "variance" else condition_fraction
                         for name in INDICATOR_NAMES]) * np.abs(mean)
    std = np.nan_to_num(values.std(axis=0, ddof=1))
    spread = np.maximum(np.maximum(std, floor), relative)
    # A degenerate signal (zero scale and zero spread) still needs a positive divisor.
    spread = np.where(spread > 0.0, spread, np.finfo(float).tiny)
    return Baseline(average=samples.mean(axis=0), indicator_mean=mean, indicator_std=std,
                    indicator_spread=spread, na4_reference_variance=reference_variance,
                    regular_rms=max(float(np.mean(window_rms)), np.finfo(float).tiny),
                    regular_rms_scatter=scatter,
                    operating_point=operating_point, channel=channel, revolution_count=count,
                    window_revolutions=window, hop_revolutions=hop, components=components,
                    top_order=top_order)


class BaselineBuilder:
    """Collect healthy revolutions from a stream until a baseline can be built.

    Parameters
    ----------
    revolutions_needed : int
        Number ``K`` of revolutions to average (>= :func:`minimum_baseline_revolutions`).
    operating_point : OperatingPoint
        Condition of the revolutions being collected.
    channel : str
        Simulator channel they come from.
    window_revolutions, hop_revolutions, components, spread_floor_fraction, condition_spread_fraction
        As in :func:`build_baseline`.
    """

    def __init__(self, revolutions_needed: int, operating_point: OperatingPoint, channel: str, *,
                 window_revolutions: int, hop_revolutions: int,
                 components: RegularComponents = RegularComponents(),
                 spread_floor_fraction: float = 1e-6, condition_spread_fraction: float = 0.0):
        self._needed = require_int(
            "baseline_revolutions", revolutions_needed,
            minimum_baseline_revolutions(window_revolutions, hop_revolutions))
        self.operating_point = operating_point
        self._settings = dict(channel=channel, window_revolutions=window_revolutions,
                              hop_revolutions=hop_revolutions, components=components,
                              spread_floor_fraction=spread_floor_fraction,
                              condition_spread_fraction=condition_spread_fraction)
        self._samples: np.ndarray | None = None
        self._collected = 0
        self._duration_s = 0.0

    @property
    def collected(self) -> int:
        """Revolutions collected so far."""
        return self._collected

    @property
    def is_complete(self) -> bool:
        """Whether ``K`` revolutions have been collected."""
        return self._collected >= self._needed

    def add(self, revolutions: RevolutionBatch) -> RevolutionBatch:
        """Take the revolutions still needed; return the rest (empty until complete)."""
        take = min(self._needed - self._collected, len(revolutions))
        if take > 0:
            if self._samples is None:
                self._samples = np.empty((self._needed, revolutions.points_per_revolution))
            self._samples[self._collected:self._collected + take] = revolutions.samples[:take]
            self._collected += take
            self._duration_s += float(np.sum(revolutions.end_time_s[:take]
                                             - revolutions.start_time_s[:take]))
        return revolutions.select(slice(take, None))

    @property
    def mean_revolution_s(self) -> float:
        """Mean duration of the revolutions collected so far (NaN before the first)."""
        return self._duration_s / self._collected if self._collected else math.nan

    def build(self, top_order: float | None = None) -> Baseline:
        """The baseline of the collected revolutions, analysed up to ``top_order``
        (:attr:`Baseline.top_order`).

        Raises
        ------
        ParameterError
            If fewer than ``K`` revolutions were collected.
        """
        if not self.is_complete or self._samples is None:
            raise ParameterError("baseline_revolutions", self._collected,
                                 f"{self._needed} collected revolutions before build()")
        return build_baseline(self._samples, self.operating_point, top_order=top_order,
                              **self._settings)
