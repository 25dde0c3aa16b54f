"""The healthy reference: regular signal and indicator spread, learned from healthy revolutions.

Following Ren et al. (2022, Machines 10, 664, section 4.3) the signal of the healthy gear is the
"regular signal" that is subtracted from later signals to leave the residual in which a crack
stands out. Here the regular signal is the synchronous average of ``K`` healthy revolutions, and
the spread of every indicator over sliding windows of those revolutions (the window length and hop
of the monitor) gives the scale of the alarm thresholds (:mod:`gear_monitor.alarms`).
"""

from __future__ import annotations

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

from .indicators import (
    AMPLITUDE_INDICATORS,
    INDICATOR_NAMES,
    RegularComponents,
    difference_signal,
    indicator_array,
)
from .resampling import RevolutionBatch
from .synchronous_average import window_ends, window_means

BASELINE_FORMAT = "gear_monitor.baseline"
BASELINE_FORMAT_VERSION = 1

#: Fields of a baseline file holding one value, and those holding arrays.
_SCALAR_FIELDS = ("format", "format_version", "na4_reference_variance", "speed_rpm", "torque_Nm",
                  "channel", "revolution_count", "window_revolutions", "hop_revolutions",
                  "mesh_order", "shaft_orders", "mesh_sidebands")
_ARRAY_FIELDS = ("indicator_names", "average", "indicator_mean", "indicator_std",
                 "indicator_spread")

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
        Average variance of the healthy windows' difference signals, the NA4 denominator.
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
        Regular meshing components removed for FM4 and NA4.
    """

    average: np.ndarray
    indicator_mean: np.ndarray
    indicator_std: np.ndarray
    indicator_spread: np.ndarray
    na4_reference_variance: float
    operating_point: OperatingPoint
    channel: str
    revolution_count: int
    window_revolutions: int
    hop_revolutions: int
    components: RegularComponents = field(default_factory=RegularComponents)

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
        if self.channel not in CHANNEL_NAMES:
            raise ParameterError("channel", self.channel, "one of " + ", ".join(CHANNEL_NAMES))
        require_int("window_revolutions", self.window_revolutions, 1)
        require_int("hop_revolutions", self.hop_revolutions, 1)
        require_int("revolution_count", self.revolution_count,
                    minimum_baseline_revolutions(self.window_revolutions, self.hop_revolutions))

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
            Indicators (:func:`~gear_monitor.indicators.indicator_array` of the residual
            ``window - average`` and of the window's difference signal) and
            ``(values - indicator_mean) / indicator_spread``.
        """
        window_averages = np.asarray(window_averages, dtype=np.float64)
        if window_averages.ndim != 2 or window_averages.shape[1] != self.points_per_revolution:
            raise SignalShapeError(f"window_averages must have shape (W, "
                                   f"{self.points_per_revolution}), got {window_averages.shape}")
        values = indicator_array(window_averages - self.average,
                                 difference_signal(window_averages, self.components),
                                 self.na4_reference_variance)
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
            "speed_rpm": np.array(self.operating_point.speed_rpm),
            "torque_Nm": np.array(self.operating_point.torque_Nm),
            "channel": np.array(self.channel),
            "revolution_count": np.array(self.revolution_count),
            "window_revolutions": np.array(self.window_revolutions),
            "hop_revolutions": np.array(self.hop_revolutions),
            "mesh_order": np.array(self.components.mesh_order),
            "shaft_orders": np.array(self.components.shaft_orders),
            "mesh_sidebands": np.array(self.components.mesh_sidebands),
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
        missing = [key for key in _SCALAR_FIELDS + _ARRAY_FIELDS if key not in content]
        if missing:
            raise BaselineFileError(name, "missing fields: " + ", ".join(missing))
        scalars = {}
        for key in _SCALAR_FIELDS:
            if content[key].ndim != 0:
                raise BaselineFileError(name, f"field {key} has shape {content[key].shape}, "
                                              "not a scalar")
            scalars[key] = content[key].item()
        if scalars["format"] != BASELINE_FORMAT:
            raise BaselineFileError(name, f"format {scalars['format']!r} is not "
                                          f"{BASELINE_FORMAT!r}")
        if scalars["format_version"] != BASELINE_FORMAT_VERSION:
            raise BaselineFileError(name, f"format version {scalars['format_version']!r} is "
                                          f"not the supported {BASELINE_FORMAT_VERSION}")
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
                operating_point=OperatingPoint(float(scalars["speed_rpm"]),
                                               float(scalars["torque_Nm"])),
                channel=str(scalars["channel"]),
                revolution_count=int(scalars["revolution_count"]),
                window_revolutions=int(scalars["window_revolutions"]),
                hop_revolutions=int(scalars["hop_revolutions"]),
                components=RegularComponents(int(scalars["mesh_order"]),
                                             int(scalars["shaft_orders"]),
                                             int(scalars["mesh_sidebands"])))
        except (GearSimError, TypeError, ValueError) as error:
            raise BaselineFileError(name, f"invalid content ({error})") from error


def build_baseline(revolutions: np.ndarray, operating_point: OperatingPoint, channel: str, *,
                   window_revolutions: int, hop_revolutions: int,
                   components: RegularComponents = RegularComponents(),
                   spread_floor_fraction: float = 1e-6) -> Baseline:
    """Learn a baseline from ``K`` healthy resampled revolutions.

    The regular signal is their mean. The indicators of every window of ``N`` revolutions (one
    every ``H``) are taken against the mean of the *other* ``K - N`` revolutions, so that their
    residual holds the noise of both averages, ``sigma^2 (1/N + 1/(K - N))``, like a monitored
    window against the full baseline (``sigma^2 (1/N + 1/K)``); against the full mean, which
    contains the window, it would be biased low by ``(1 - N/K)``.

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
        Regular meshing components removed for FM4 and NA4.
    spread_floor_fraction : float
        Lower bound ``f`` of each indicator's spread, relative to its natural scale: ``f S`` for
        the amplitude indicators, with ``S`` the RMS of the regular signal, ``(f S)^2`` for the
        variance and ``f`` for the dimensionless shape factors. It only matters for (nearly)
        noise-free signals, whose healthy windows are identical and would give infinite z-scores;
        the default 1e-6 lets a deterministic change of one millionth of the signal count as one
        standard deviation, far below the spread any measurement noise gives.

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

    average = samples.mean(axis=0)
    window_averages = window_means(samples, window_ends(0, count, window, hop), window)
    others = (count * average - window * window_averages) / (count - window)
    difference = difference_signal(window_averages, components)
    # Floored so that signals made only of regular components still give a usable baseline.
    reference_variance = max(float(np.mean(np.var(difference, axis=-1))), np.finfo(float).tiny)
    values = indicator_array(window_averages - others, difference, reference_variance)

    signal_rms = float(np.std(average))
    amplitude_floor = floor_fraction * signal_rms
    floor = np.array([amplitude_floor if name in AMPLITUDE_INDICATORS else
                      amplitude_floor ** 2 if name == "variance" else floor_fraction
                      for name in INDICATOR_NAMES])
    std = np.nan_to_num(values.std(axis=0, ddof=1))
    spread = np.maximum(std, floor)
    # A degenerate signal (zero scale and zero spread) still needs a positive divisor.
    spread = np.where(spread > 0.0, spread, np.finfo(float).tiny)
    return Baseline(average=average, indicator_mean=np.nan_to_num(values.mean(axis=0)),
                    indicator_std=std, indicator_spread=spread,
                    na4_reference_variance=reference_variance, operating_point=operating_point,
                    channel=channel, revolution_count=count, window_revolutions=window,
                    hop_revolutions=hop, components=components)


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
    window_revolutions, hop_revolutions, components, spread_floor_fraction
        As in :func:`build_baseline`.
    """

    def __init__(self, revolutions_needed: int, operating_point: OperatingPoint, channel: str, *,
                 window_revolutions: int, hop_revolutions: int,
                 components: RegularComponents = RegularComponents(),
                 spread_floor_fraction: float = 1e-6):
        self._needed = require_int(
            "baseline_revolutions", revolutions_needed,
            minimum_baseline_revolutions(window_revolutions, hop_revolutions))
        self.operating_point = operating_point
        self._settings = dict(channel=channel, window_revolutions=window_revolutions,
                              hop_revolutions=hop_revolutions, components=components,
                              spread_floor_fraction=spread_floor_fraction)
        self._samples: np.ndarray | None = None
        self._collected = 0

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
        return revolutions.select(slice(take, None))

    def build(self) -> Baseline:
        """The baseline of the collected revolutions.

        Raises
        ------
        ParameterError
            If fewer than ``K`` revolutions were collected.
        """
        if not self.is_complete or self._samples is None:
            raise ParameterError("baseline_revolutions", self._collected,
                                 f"{self._needed} collected revolutions before build()")
        return build_baseline(self._samples, self.operating_point, **self._settings)
