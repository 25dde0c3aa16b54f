"""Condition indicators of a synchronous-averaged revolution.

The **residual** of a window is self-referenced: the window's own synchronous average (TSA) minus
its own regular meshing components, divided by the RMS of those components
(:func:`normalised_residual`). The regular components are the shaft orders
``1 .. shaft_orders`` (and the mean) and every harmonic of the mesh order with ``mesh_sidebands``
sidebands on each side, removed in the order domain (:class:`RegularComponents`). This is the
residual signal of McFadden (1987, "Examination of a technique for the early detection of failure
in gears by signal processing of the time domain average of the meshing vibration", Mech. Syst.
Signal Process. 1(2)) and the "difference signal" of Stewart (1977) and Lebold et al. (2000,
"Review of vibration analysis methods for gearbox diagnostics and prognostics", 54th MFPT
meeting; ``mesh_sidebands = 1``); Zakrajsek, Townsend & Decker (1993) call the variant without
sidebands the "residual signal". Ren et al. (2022, Machines 10, 664, section 4.3) take their
residual against the regular signal of the healthy gear; removing the window's *own* regular
part instead means that a change common to all teeth (speed, load: the mesh harmonics change
together) leaves no residual, while a single cracked tooth's once-per-revolution event spreads
over all orders and mostly stays. Dividing by the regular RMS makes the amplitude indicators
ratios that do not scale with load.

Max, Min, Peak, RMS and Variance (the paper's five), kurtosis and crest factor are taken on the
normalised residual; FM4 is its kurtosis (so equal to ``kurtosis`` here) and NA4 its fourth
moment over the squared mean variance of the healthy windows. In a one-revolution TSA every order
is a shaft harmonic, so "shaft frequency and harmonics" is read as the low orders carrying
run-out and misalignment.

**Analysis band.** Only the alias-free band is analysed: orders above ``top_order`` (the
acquisition's usable band over the shaft frequency, :attr:`Baseline.top_order`) are left out of
both the residual and the regular part, with a raised-cosine taper over the top
``BAND_TAPER_FRACTION`` of the band (:func:`band_weights`). Above the usable band a sampled
signal holds folded transition-band content of the anti-aliasing filter, whose level changes
steeply with speed (a mesh harmonic slides along the filter's slope) and which lands on non-mesh
orders: it would read as a residual. The taper lets an order that crosses the edge as the speed
moves enter smoothly.

All functions reduce along the last axis, so a stack of windows of shape ``(W, P)`` is evaluated
in one vectorised call.
"""

from __future__ import annotations

import functools
from dataclasses import astuple, dataclass, fields

import numpy as np

from gear_monitor.errors import SignalShapeError
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.validation import require_int

#: Indicator names, in the column order of :func:`indicator_array`.
INDICATOR_NAMES: tuple[str, ...] = ("max_value", "min_value", "peak", "rms", "variance",
                                    "kurtosis", "crest_factor", "fm4", "na4")

#: Direction in which each indicator moves when a tooth cracks: +1 grows, -1 falls (the minimum
#: of the residual gets more negative). Only a move in this direction is evidence of a crack; a
#: quieter residual (e.g. under more load, where the regular part grows) is not.
INDICATOR_DIRECTIONS: tuple[int, ...] = (1, -1, 1, 1, 1, 1, 1, 1, 1)


@dataclass(frozen=True)
class Indicators:
    """One value per indicator (also used for their z-scores against a baseline).

    Attributes
    ----------
    max_value, min_value : float
        Largest and smallest sample of the residual (Ren et al. 2022, "Max value", "Min value").
    peak : float
        ``max |x|`` of the residual (Ren et al. 2022, "Peak value").
    rms : float
        ``sqrt(mean(x^2))`` of the residual, mean not removed (Ren et al. 2022, "RMS").
    variance : float
        ``mean((x - mean x)^2)`` of the residual, population variance (Ren et al. 2022).
    kurtosis : float
        ``m4 / m2^2`` of the residual, central moments, 3 for Gaussian samples (not the excess).
    crest_factor : float
        ``peak / rms`` of the residual.
    fm4 : float
        Kurtosis of the difference signal (Stewart 1977).
    na4 : float
        Fourth moment of the difference signal over the squared average variance of the
        reference ensemble (Zakrajsek, Townsend & Decker 1993).
    """

    max_value: float
    min_value: float
    peak: float
    rms: float
    variance: float
    kurtosis: float
    crest_factor: float
    fm4: float
    na4: float

    @classmethod
    def from_array(cls, row: np.ndarray) -> Indicators:
        """Build from one row of :func:`indicator_array` (order :data:`INDICATOR_NAMES`)."""
        return cls(*(float(value) for value in row))

    def as_array(self) -> np.ndarray:
        """Values in the order of :data:`INDICATOR_NAMES`."""
        return np.array(astuple(self), dtype=np.float64)

    def as_dict(self) -> dict[str, float]:
        """``{name: value}`` in the order of :data:`INDICATOR_NAMES`."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: Share of the analysis band over which the order weights fall from 1 to 0 (raised cosine).
BAND_TAPER_FRACTION = 0.1


def band_weights(points_per_revolution: int, top_order: float | None) -> np.ndarray:
    """Weight of each order ``0 .. P // 2`` of a ``P``-point revolution in the analysis band.

    1 up to ``(1 - BAND_TAPER_FRACTION) top_order``, falling as a raised cosine to 0 at
    ``top_order``, 0 above; all ones for ``top_order = None`` (no band limit).
    """
    orders = np.arange(points_per_revolution // 2 + 1, dtype=np.float64)
    if top_order is None:
        return np.ones(orders.size)
    inside = np.clip((top_order - orders) / (BAND_TAPER_FRACTION * top_order), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * inside)


def _split_orders(tsa: np.ndarray, components: RegularComponents, top_order: float | None
                  ) -> tuple[np.ndarray, np.ndarray, int]:
    """Real-FFT orders of TSA(s) in the analysis band, as (difference part, regular part, P)."""
    tsa = np.asarray(tsa, dtype=np.float64)
    points = tsa.shape[-1]
    kept, removed = _order_weights(points, None if top_order is None else float(top_order),
                                   components)
    spectrum = np.fft.rfft(tsa, axis=-1)
    return spectrum * kept, spectrum * removed, points


@functools.lru_cache(maxsize=64)
def _order_weights(points: int, top_order: float | None, components: RegularComponents
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Band weights of the difference orders and of the regular ones, read-only; a monitor asks
    for the same ones every block."""
    weights = band_weights(points, top_order)
    removed = components.removed_orders(points)
    kept, regular = np.where(removed, 0.0, weights), np.where(removed, weights, 0.0)
    kept.flags.writeable = regular.flags.writeable = False
    return kept, regular


def _rms_without_mean(spectrum: np.ndarray, points: int) -> np.ndarray:
    """RMS (mean removed) of the real ``points``-point signal(s) of real-FFT ``spectrum``.

    Parseval's theorem, without going back to angle: ``var = (2 sum |G_k|^2 - [P even]
    |G_{P/2}|^2) / P^2`` over the orders ``k >= 1`` (order 0 is the mean).
    """
    power = spectrum.real ** 2 + spectrum.imag ** 2
    # Every order k >= 1 stands for itself and its mirror -k, except the Nyquist order.
    total = 2.0 * power[..., 1:].sum(axis=-1)
    if points % 2 == 0:
        total -= power[..., -1]
    return np.sqrt(total) / points


@dataclass(frozen=True)
class RegularComponents:
    """The regular meshing components removed from a pinion TSA to get the difference signal.

    Parameters
    ----------
    mesh_order : int
        Mesh frequency in pinion orders, the pinion tooth count (25 here).
    shaft_orders : int
        Shaft orders ``1 .. shaft_orders`` removed (0 = none); the mean is always removed.
    mesh_sidebands : int
        Sidebands ``k * mesh_order +- 1 .. mesh_sidebands`` removed around every mesh harmonic
        (0 = harmonics only; 1 = the difference signal of Lebold et al. 2000).
    """

    mesh_order: int = 25
    shaft_orders: int = 2
    mesh_sidebands: int = 0

    def __post_init__(self) -> None:
        require_int("mesh_order", self.mesh_order, 1, 100000)
        require_int("shaft_orders", self.shaft_orders, 0, 100000)
        require_int("mesh_sidebands", self.mesh_sidebands, 0, max((self.mesh_order - 1) // 2, 0))

    def minimum_points(self) -> int:
        """Fewest points per revolution that resolve the first mesh harmonic and its sidebands."""
        return 2 * (max(self.mesh_order + self.mesh_sidebands, self.shaft_orders) + 1)

    def removed_orders(self, points_per_revolution: int) -> np.ndarray:
        """Boolean mask over the ``P // 2 + 1`` orders of a real FFT: True = removed.

        Raises
        ------
        ParameterError
            If ``points_per_revolution`` is below :meth:`minimum_points`.
        """
        if points_per_revolution < self.minimum_points():
            raise ParameterError("points_per_revolution", points_per_revolution,
                                 f">= {self.minimum_points()} to resolve mesh order "
                                 f"{self.mesh_order} with {self.mesh_sidebands} sidebands")
        orders = np.arange(points_per_revolution // 2 + 1)
        removed = orders <= self.shaft_orders
        offset = np.mod(orders, self.mesh_order)
        near_harmonic = np.minimum(offset, self.mesh_order - offset) <= self.mesh_sidebands
        return removed | (near_harmonic & (orders >= self.mesh_order - self.mesh_sidebands))


def difference_signal(tsa: np.ndarray, components: RegularComponents,
                      top_order: float | None = None) -> np.ndarray:
    """TSA with its regular meshing components removed (see the module docstring).

    Parameters
    ----------
    tsa : ndarray, shape (..., P)
        Synchronous average(s) of one revolution.
    components : RegularComponents
        What to remove.
    top_order : float or None
        Upper edge of the analysis band in shaft orders (:func:`band_weights`); ``None`` = all
        orders.

    Returns
    -------
    ndarray, shape (..., P)
    """
    difference, _, points = _split_orders(tsa, components, top_order)
    return np.fft.irfft(difference, n=points, axis=-1)


def normalised_residual(tsa: np.ndarray, components: RegularComponents,
                        top_order: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Self-referenced residual of window TSA(s) and the RMS of their regular part.

    ``r = d / rms(g)`` with ``d`` = :func:`difference_signal` and ``g`` the regular part, both in
    the analysis band (see the module docstring).

    Parameters
    ----------
    tsa : ndarray, shape (..., P)
        Synchronous average(s) of one revolution.
    components : RegularComponents
        What counts as regular.
    top_order : float or None
        Upper edge of the analysis band in shaft orders; ``None`` = all orders.

    Returns
    -------
    residual : ndarray, shape (..., P)
        Dimensionless residual (NaN where the regular part is zero).
    regular_rms : ndarray, shape (...)
        RMS of the regular part (mean removed), in the signal's unit.
    """
    difference, regular, points = _split_orders(tsa, components, top_order)
    rms = _rms_without_mean(regular, points)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.fft.irfft(difference, n=points, axis=-1) / rms[..., None], rms


def regular_rms(tsa: np.ndarray, components: RegularComponents,
                top_order: float | None = None) -> np.ndarray:
    """RMS of the regular part of TSA(s), mean removed: the second result of
    :func:`normalised_residual`, without the residual.

    Parameters
    ----------
    tsa : ndarray, shape (..., P)
        Synchronous average(s) of one revolution, or single revolutions.
    components, top_order
        As in :func:`normalised_residual`.

    Returns
    -------
    ndarray, shape (...)
    """
    _, regular, points = _split_orders(tsa, components, top_order)
    return _rms_without_mean(regular, points)


def _central_moments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Second and fourth central moments along the last axis."""
    centred = x - x.mean(axis=-1, keepdims=True)
    squared = centred * centred
    return squared.mean(axis=-1), (squared * squared).mean(axis=-1)


def kurtosis(x: np.ndarray) -> np.ndarray:
    """Normalised fourth central moment ``m4 / m2^2`` along the last axis (3 for a Gaussian).

    Returns NaN for a constant signal.
    """
    variance, fourth = _central_moments(np.asarray(x, dtype=np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        return fourth / (variance * variance)


def fm4(difference: np.ndarray) -> np.ndarray:
    """FM4 of Stewart (1977), the kurtosis of the difference signal ``d``.

    ``FM4 = N sum_i (d_i - dbar)^4 / (sum_i (d_i - dbar)^2)^2`` over the ``N`` points of one
    revolution (R. M. Stewart, "Some useful data analysis techniques for gearbox diagnostics",
    Report MHM/R/10/77, ISVR, University of Southampton, 1977). About 3 for a healthy gear whose
    difference signal is Gaussian; larger when a few teeth produce impacts.
    """
    return kurtosis(difference)


def na4(difference: np.ndarray, reference_variance: float | np.ndarray | None = None) -> np.ndarray:
    """NA4 of Zakrajsek, Townsend & Decker (1993).

    ``NA4 = N sum_i (r_i - rbar)^4 / ((1/M) sum_j sum_i (r_ij - rbar_j)^2)^2``: the fourth moment
    of the current record's residual ``r`` (here the difference signal, shaft and mesh harmonics
    removed) over the squared average variance of the ``M`` records of the reference ensemble
    (J. J. Zakrajsek, D. P. Townsend, H. J. Decker, "An analysis of gear fault detection methods
    as applied to pitting fatigue failure data", NASA TM-105950, 1993). The original averages over
    all records of the run up to the current one; the detector of this package uses the healthy
    baseline windows as the ensemble, so NA4 is ~3 when healthy and grows with any change of the
    difference signal's energy or shape instead of adapting to it.

    Parameters
    ----------
    difference : ndarray, shape (..., P)
        Difference signal(s).
    reference_variance : float or ndarray or None
        Average variance of the ensemble; ``None`` uses each record's own variance (an ensemble of
        one record, ``M = 1``), which makes NA4 equal FM4.
    """
    variance, fourth = _central_moments(np.asarray(difference, dtype=np.float64))
    reference = variance if reference_variance is None else np.asarray(reference_variance)
    with np.errstate(divide="ignore", invalid="ignore"):
        return fourth / (reference * reference)


def indicator_array(residual: np.ndarray, difference: np.ndarray | None = None,
                    na4_reference_variance: float | np.ndarray | None = None) -> np.ndarray:
    """All indicators of :data:`INDICATOR_NAMES`, vectorised over leading axes.

    Parameters
    ----------
    residual : array_like, shape (..., P)
        Residual signal(s), e.g. :func:`normalised_residual`.
    difference : array_like, shape (..., P), optional
        Difference signal(s) for FM4 and NA4; ``None`` takes ``residual`` (when it already is
        free of regular meshing components, as the self-referenced residual is).
    na4_reference_variance : float or ndarray or None
        See :func:`na4`.

    Returns
    -------
    ndarray, shape (..., 9)
        Columns in the order of :data:`INDICATOR_NAMES`; NaN where a ratio is 0/0 (a constant
        signal).
    """
    residual = np.asarray(residual, dtype=np.float64)
    difference = residual if difference is None else np.asarray(difference, dtype=np.float64)
    if residual.shape[-1] < 2 or difference.shape != residual.shape:
        raise SignalShapeError(f"residual {residual.shape} and difference {difference.shape} "
                               "must share one shape with at least 2 points on the last axis")
    variance, fourth = _central_moments(residual)
    maximum = residual.max(axis=-1)
    minimum = residual.min(axis=-1)
    peak = np.maximum(maximum, -minimum)
    rms = np.sqrt(np.mean(residual * residual, axis=-1))
    with np.errstate(divide="ignore", invalid="ignore"):
        columns = (maximum, minimum, peak, rms, variance, fourth / (variance * variance),
                   peak / rms, fm4(difference), na4(difference, na4_reference_variance))
    return np.stack(columns, axis=-1)


def compute_indicators(residual: np.ndarray, difference: np.ndarray | None = None,
                       na4_reference_variance: float | None = None) -> Indicators:
    """Indicators of one revolution-long signal; see :func:`indicator_array`."""
    residual = np.asarray(residual, dtype=np.float64)
    if residual.ndim != 1:
        raise SignalShapeError(f"residual must be one-dimensional, got shape {residual.shape}")
    return Indicators.from_array(indicator_array(residual, difference, na4_reference_variance))
