"""Crack growth laws: end points, monotone growth, Paris-law-like closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.model.crack_growth import CrackGrowth, GrowthLaw


@pytest.mark.parametrize("law, exponent", [(GrowthLaw.LINEAR, 3.0), (GrowthLaw.PARIS, 3.0),
                                           (GrowthLaw.PARIS, 2.0), (GrowthLaw.PARIS, 1.0),
                                           (GrowthLaw.PARIS, 4.5)])
def test_growth_runs_from_its_first_to_its_last_depth_and_never_shrinks(law, exponent):
    growth = CrackGrowth(5.0, 25.0, 0.3, 1.8, law, exponent)
    t = np.linspace(0.0, 30.0, 301)
    depth = growth.depth_mm(t)
    assert np.all(depth[t < 5.0] == 0.0)
    assert depth[t == 5.0][0] == pytest.approx(0.3) and np.all(depth[t >= 25.0] == pytest.approx(1.8))
    assert np.all(np.diff(depth[t >= 5.0]) >= 0.0)


def test_paris_growth_obeys_da_dt_proportional_to_a_to_the_m_over_2():
    growth = CrackGrowth(0.0, 10.0, 0.2, 2.0, GrowthLaw.PARIS, 3.0)
    t = np.linspace(0.5, 9.5, 10)
    rate = (growth.depth_mm(t + 1e-5) - growth.depth_mm(t - 1e-5)) / 2e-5
    ratio = rate / growth.depth_mm(t) ** 1.5
    assert np.ptp(ratio) < 1e-4 * ratio.mean()
    # m = 2: exponential, the depth doubles in equal times.
    exponential = CrackGrowth(0.0, 2.0, 0.5, 2.0, GrowthLaw.PARIS, 2.0)
    assert exponential.depth_mm(1.0) == pytest.approx(1.0)


@pytest.mark.parametrize("changes, name", [
    (dict(end_s=5.0), "end_s"), (dict(depth_from_mm=0.0), "depth_from_mm"),
    (dict(depth_to_mm=0.1), "depth_to_mm"), (dict(paris_exponent=12.0), "paris_exponent"),
    (dict(law="cubic"), "law"),
])
def test_bad_growth_names_the_parameter(changes, name):
    settings = dict(start_s=5.0, end_s=10.0, depth_from_mm=0.2, depth_to_mm=1.0) | changes
    with pytest.raises(ParameterError) as raised:
        CrackGrowth(**settings)
    assert raised.value.name == name
