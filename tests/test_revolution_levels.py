"""Levels per revolution carried across blocks as sums (numerics/revolution_levels.py): bit for
bit those of all a revolution's samples together, however the run is cut."""

from __future__ import annotations

import numpy as np
import pytest

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX, CHANNEL_NAMES
from gear_vibration_sim.numerics.revolution_levels import (
    LEVEL_CHANNELS,
    RevolutionLevels,
    overall_levels,
)


def test_carried_sums_give_the_levels_of_the_whole_revolution_bit_for_bit():
    rng = np.random.default_rng(5)
    lengths = [5000, 3, 12000, 641, 1, 70000]        # long ones, where a pairwise sum would differ
    total = sum(lengths) + 100                        # and a revolution left in progress
    columns = rng.standard_normal((total, len(CHANNEL_NAMES))) * rng.uniform(0.1, 1e3, len(CHANNEL_NAMES))
    starts = np.cumsum([0, *lengths])
    picked = [CHANNEL_INDEX[name] for name in LEVEL_CHANNELS]
    expected = np.stack([overall_levels(np.ascontiguousarray(columns[a:b][:, picked]))
                         for a, b in zip(starts[:-1], starts[1:])])
    for _ in range(10):
        cuts = np.sort(rng.choice(np.arange(1, total), size=rng.integers(1, 60), replace=False))
        bounds = [0, *cuts, total]
        levels = RevolutionLevels()
        # Strided blocks, as the engine's views are.
        got = np.concatenate([levels.add(np.asfortranarray(columns[a:b]),
                                         [s - a for s in starts if a <= s < b])
                              for a, b in zip(bounds[:-1], bounds[1:])])
        assert np.array_equal(got, expected)


def test_reset_forgets_the_revolution_in_progress():
    columns = np.random.default_rng(2).standard_normal((300, len(CHANNEL_NAMES)))
    levels = RevolutionLevels()
    assert levels.add(columns[:100], [10]).shape == (0, len(LEVEL_CHANNELS), 3)
    levels.reset()
    assert levels.add(columns[100:200], [50]).shape[0] == 0     # the first pulse after the reset
    (only,) = levels.add(columns[200:300], [20])
    picked = [CHANNEL_INDEX[name] for name in LEVEL_CHANNELS]
    assert np.array_equal(only, overall_levels(np.ascontiguousarray(columns[150:220][:, picked])))


def test_pulse_positions_outside_the_block_or_out_of_order_are_refused():
    """The compiled sums read the rows unchecked: positions beyond the block, negative or not
    increasing, and a table without every channel, are refused with the parameter's name, and
    nothing is carried from them."""
    columns = np.random.default_rng(3).standard_normal((100, len(CHANNEL_NAMES)))
    levels = RevolutionLevels()
    for positions in ([100], [-1], [40, 40], [60, 20], [10, 250]):
        with pytest.raises(ParameterError, match="pulse_positions"):
            levels.add(columns, positions)
    with pytest.raises(ParameterError, match="columns"):
        levels.add(columns[:, :5], [10])
    assert levels.add(columns, [0, 99]).shape == (1, len(LEVEL_CHANNELS), 3)


def test_a_silent_channel_has_no_crest_factor_and_a_nan_spoils_only_its_revolution():
    """A channel at zero throughout has RMS and peak 0 and an undefined (NaN) crest factor; a
    NaN sample makes its revolution's levels of that channel NaN, and the next revolution is
    clean again: the carried sums start afresh at every pulse."""
    columns = np.random.default_rng(4).standard_normal((400, len(CHANNEL_NAMES)))
    silent, spoilt = (CHANNEL_INDEX[name] for name in ("gear_theta_acc_rad_s2", "pinion_x_acc_m_s2"))
    columns[:, silent] = 0.0
    columns[150, spoilt] = np.nan
    levels = RevolutionLevels()
    first = levels.add(columns[:200], [0, 100])
    second = levels.add(columns[200:], [0, 100])
    got = np.concatenate([first, second])
    s, p = LEVEL_CHANNELS.index("gear_theta_acc_rad_s2"), LEVEL_CHANNELS.index("pinion_x_acc_m_s2")
    assert got.shape == (3, len(LEVEL_CHANNELS), 3)
    assert np.all(got[:, s, :2] == 0.0) and np.isnan(got[:, s, 2]).all()
    assert np.isnan(got[1, p]).all()                          # the revolution of rows 100-199
    assert np.isfinite(got[[0, 2], p]).all()
