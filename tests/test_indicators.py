"""Condition indicators (gear_monitor.detection.indicators)."""

import math

import numpy as np
import pytest

from gear_monitor.detection.indicators import (
    INDICATOR_NAMES,
    Indicators,
    RegularComponents,
    band_weights,
    compute_indicators,
    difference_signal,
    fm4,
    indicator_array,
    kurtosis,
    na4,
)
from gear_vibration_sim.errors import ParameterError

POINTS = 512
ANGLE = 2 * np.pi * np.arange(POINTS) / POINTS


def test_paper_indicators_follow_their_definitions():
    x = np.array([1.0, -3.0, 2.0, 0.0])
    values = compute_indicators(x)
    assert (values.max_value, values.min_value, values.peak) == (2.0, -3.0, 3.0)
    assert values.rms == pytest.approx(math.sqrt(14 / 4))
    assert values.variance == pytest.approx(np.mean((x - x.mean()) ** 2))
    assert values.crest_factor == pytest.approx(3.0 / math.sqrt(14 / 4))
    assert values.kurtosis == pytest.approx(np.mean((x - 0.0) ** 4) / np.var(x) ** 2)
    assert list(values.as_dict()) == list(INDICATOR_NAMES)


def test_gaussian_noise_has_kurtosis_and_fm4_of_three():
    noise = np.random.default_rng(11).standard_normal((400, POINTS))
    difference = difference_signal(noise, RegularComponents())
    values = indicator_array(noise, difference, np.mean(np.var(difference, axis=-1)))
    mean = dict(zip(INDICATOR_NAMES, values.mean(axis=0)))
    # E[kurtosis] of n Gaussian samples is 3 (n - 1) / (n + 1) = 2.988 for n = 512.
    for name in ("kurtosis", "fm4", "na4"):
        assert mean[name] == pytest.approx(3.0, abs=0.05), name
    assert 3.0 < mean["crest_factor"] < 4.0


def test_one_impulse_per_revolution_raises_kurtosis_fm4_and_crest_factor():
    rng = np.random.default_rng(5)
    noise = 0.1 * rng.standard_normal(POINTS)
    impulse = np.zeros(POINTS)
    impulse[200:203] = [1.0, 2.0, 1.0]  # a crack impact, 20 noise sigmas high
    components = RegularComponents()
    healthy = compute_indicators(noise, difference_signal(noise, components))
    cracked_signal = noise + impulse
    cracked = compute_indicators(cracked_signal, difference_signal(cracked_signal, components))
    assert healthy.kurtosis < 4 and healthy.fm4 < 4 and healthy.crest_factor < 4.5
    assert cracked.kurtosis > 10 * healthy.kurtosis
    assert cracked.fm4 > 10 * healthy.fm4
    assert cracked.crest_factor > 2 * healthy.crest_factor


def test_difference_signal_removes_shaft_orders_and_mesh_harmonics_only():
    regular = (3.0 + np.cos(ANGLE) + 0.5 * np.sin(2 * ANGLE) + np.cos(25 * ANGLE)
               + 0.3 * np.sin(50 * ANGLE + 1.0) + 0.2 * np.cos(75 * ANGLE))
    fault = 0.1 * np.cos(7 * ANGLE) + 0.05 * np.sin(24 * ANGLE)
    np.testing.assert_allclose(difference_signal(regular + fault, RegularComponents()), fault,
                               atol=1e-12)
    with_sidebands = difference_signal(regular + fault, RegularComponents(mesh_sidebands=1))
    np.testing.assert_allclose(with_sidebands, 0.1 * np.cos(7 * ANGLE), atol=1e-12)


def test_vectorised_indicators_equal_the_one_window_version():
    windows = np.random.default_rng(2).standard_normal((5, POINTS))
    stacked = indicator_array(windows, None, 0.8)
    for row, window in zip(stacked, windows):
        np.testing.assert_allclose(row, compute_indicators(window, None, 0.8).as_array())
    assert Indicators.from_array(stacked[0]).as_array().tolist() == stacked[0].tolist()


def test_na4_is_normalised_by_the_reference_variance():
    x = np.random.default_rng(8).standard_normal(POINTS)
    assert na4(x) == pytest.approx(fm4(x))
    assert na4(x, 2.0 * np.var(x)) == pytest.approx(fm4(x) / 4.0)


def test_constant_signal_gives_nan_shape_factors_without_warnings():
    with np.errstate(all="raise"):
        assert math.isnan(kurtosis(np.ones(8)))
        assert math.isnan(compute_indicators(np.zeros(8)).crest_factor)


def test_too_few_points_for_the_mesh_order_is_a_parameter_error():
    with pytest.raises(ParameterError, match="points_per_revolution"):
        difference_signal(np.zeros(40), RegularComponents(mesh_order=25))
    with pytest.raises(ParameterError, match="mesh_sidebands"):
        RegularComponents(mesh_order=25, mesh_sidebands=13)


def test_band_weights_pass_the_band_taper_its_top_and_stop_above():
    weights = band_weights(1024, 250.0)
    orders = np.arange(weights.size)
    assert np.all(weights[orders <= 225] == 1.0) and np.all(weights[orders >= 250] == 0.0)
    taper = weights[(orders > 225) & (orders < 250)]
    assert np.all(np.diff(taper) < 0) and np.all((taper > 0) & (taper < 1))
    assert np.all(band_weights(1024, None) == 1.0)
