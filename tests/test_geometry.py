"""Tooth geometry: trochoid fillet and involute of eqs. (1)-(5), (18)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_vibration_sim.model.geometry import involute_function, tooth_profile


@pytest.mark.parametrize("teeth", [25, 30, 60])   # root circle below (25, 30) and above (60) base
def test_profile_is_a_closed_generated_tooth(paper_pair, teeth):
    wheel = paper_pair.replace(gear=paper_pair.gear.__class__(
        **{**paper_pair.gear.__dict__, "teeth": teeth})).gear
    prof = tooth_profile(paper_pair, wheel)
    m = paper_pair.module
    assert prof.root_radius == pytest.approx(m * (teeth / 2 - 1.25))
    assert prof.tip_radius == pytest.approx(m * (teeth / 2 + 1))
    # The fillet starts on the root circle and ends on the involute at the form circle.
    assert math.hypot(prof.h[0], prof.y[0]) == pytest.approx(prof.root_radius, rel=1e-12)
    form_pressure = math.acos(prof.base_radius / prof.form_radius)
    expected = prof.half_angle_base - involute_function(form_pressure)
    assert math.atan2(prof.h[prof.form_index], prof.y[prof.form_index]) == pytest.approx(expected, rel=1e-9)
    assert prof.form_radius > prof.base_radius          # no undercut
    assert (teeth >= 42) == (prof.root_radius > prof.base_radius)
    # Tooth thickness at the pitch circle is half the circular pitch.
    pitch_half = prof.half_thickness(prof.pitch_radius * math.cos(math.pi / (2 * teeth)))
    assert 2 * pitch_half == pytest.approx(2 * prof.pitch_radius * math.sin(math.pi / (2 * teeth)), rel=1e-4)
    assert np.all(np.diff(prof.y) > 0)
    assert np.all(np.diff(prof.h) < 0)                   # the tooth narrows from root to tip


def test_fillet_meets_involute_tangentially(paper_pair):
    prof = tooth_profile(paper_pair, paper_pair.pinion)
    i = prof.form_index

    def slope_at_junction(index):    # derivative of a parabola through three points, at point C
        coeffs = np.polyfit(prof.y[index] - prof.y[i], prof.h[index], 2)
        return coeffs[1]

    fillet = slope_at_junction(np.arange(i - 2, i + 1))
    involute = slope_at_junction(np.arange(i, i + 3))
    assert fillet == pytest.approx(involute, rel=2e-3)


def test_contact_point_lies_on_the_involute(paper_pair):
    prof = tooth_profile(paper_pair, paper_pair.pinion)
    radius = np.linspace(prof.form_radius, prof.tip_radius, 7)
    height, half = prof.contact_point(prof.alpha1_at_radius(radius))
    assert np.hypot(height, half) == pytest.approx(radius, rel=1e-12)
    assert half == pytest.approx(prof.half_thickness(height), rel=1e-6)


def test_paper_crack_mouth_half_width(paper_pair):
    """For z < 42 the half width at the fillet-involute junction is the paper's R_b sin(alpha_2)."""
    prof = tooth_profile(paper_pair, paper_pair.pinion)
    assert prof.form_half_thickness == pytest.approx(prof.base_radius * math.sin(prof.half_angle_base), rel=1e-3)
