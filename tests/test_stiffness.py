"""TVMS by the potential-energy method: paper section 2, eqs. (6)-(25)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.stiffness import MeshStiffnessModel

PPM = 200


@pytest.fixture(scope="module")
def healthy(healthy_model):
    return healthy_model.revolution(PPM)


def _reduction(model, depth_mm, angle_deg):
    return model.with_crack(RootCrack.from_mm_deg(depth_mm, angle_deg)).revolution(PPM).as_dict()[
        "cracked_interval_mean_reduction"]


def test_healthy_mean_matches_paper(healthy):
    # Paper section 2.4: 3.65e8 N/m by the potential-energy method (KISSsoft 3.77e8).
    assert healthy.as_dict()["mean_stiffness_N_per_m"] == pytest.approx(3.65e8, rel=0.05)


def test_hertz_and_contact_ratio(healthy_model):
    assert healthy_model.hertz_stiffness == pytest.approx(math.pi * 2e11 * 0.02 / (4 * 0.91))
    # Standard 25/30 teeth, 20 deg, h_a* = 1: textbook contact ratio 1.633.
    assert healthy_model.contact_ratio == pytest.approx(1.6326, abs=1e-4)


def test_healthy_curve_is_periodic_with_the_mesh_period(healthy):
    k = healthy.stiffness
    assert np.allclose(k, np.roll(k, PPM), rtol=1e-9, atol=0)
    assert not np.allclose(k, np.roll(k, PPM // 2), rtol=1e-3)


def test_double_contact_share_equals_contact_ratio_minus_one(healthy):
    share = np.mean(healthy.pairs_in_contact == 2)
    assert share == pytest.approx(healthy.contact_ratio - 1, abs=1.5 / PPM)
    assert set(np.unique(healthy.pairs_in_contact)) == {1, 2}


def test_load_sharing(healthy):
    single = healthy.pairs_in_contact == 1
    assert np.allclose(healthy.lsr.sum(axis=0), 1.0, rtol=0, atol=1e-12)
    assert np.all(healthy.lsr.max(axis=0)[single] == 1.0)
    double = ~single
    assert np.all((healthy.lsr[:, double] > 0.3) & (healthy.lsr[:, double] < 0.7))
    # The pair that has just entered carries less than the one about to leave only near entry.
    assert healthy.stiffness[single].max() < healthy.stiffness[double].min()


def test_crack_lowers_stiffness_only_while_cracked_tooth_in_mesh(healthy_model, healthy):
    crack = RootCrack.from_mm_deg(1.5, 50, tooth=7)
    cracked = healthy_model.with_crack(crack).revolution(PPM)
    engaged = cracked.cracked_interval()
    period = cracked.mesh_period_angle
    expected = (cracked.angle >= 7 * period - 1e-12) & (cracked.angle <= (7 + cracked.contact_ratio) * period)
    assert np.array_equal(engaged, expected)
    assert np.array_equal(cracked.stiffness[~engaged], healthy.stiffness[~engaged])
    assert np.all(cracked.stiffness[engaged] < healthy.stiffness[engaged])
    # The LSR of the cracked tooth drops; its partner takes the difference.
    assert np.all(cracked.tooth_lsr(7)[engaged & (cracked.pairs_in_contact == 2)]
                  < healthy.tooth_lsr(7)[engaged & (healthy.pairs_in_contact == 2)])


def test_zero_crack_is_exactly_healthy(healthy_model, healthy):
    zero = healthy_model.with_crack(RootCrack(0.0, math.radians(50))).revolution(PPM)
    assert np.array_equal(zero.stiffness, healthy.stiffness)
    assert zero.as_dict()["cracked_interval_mean_reduction"] == 0.0


def test_reduction_grows_with_depth_and_angle_depth_dominates(healthy_model):
    depth = [_reduction(healthy_model, q, 50) for q in (0.5, 1.0, 1.5, 2.0)]
    angle = [_reduction(healthy_model, 1.0, a) for a in (20, 30, 40, 50)]
    assert np.all(np.diff(depth) > 0) and depth[0] > 0
    assert np.all(np.diff(angle) > 0) and angle[0] > 0
    assert depth[-1] - depth[0] > 3 * (angle[-1] - angle[0])


def test_fast_section_integrals_match_quadrature(healthy_model):
    """The running-integral expansion of eq. (7) equals direct quadrature of eqs. (7)-(9)."""
    tooth = healthy_model.pinion_healthy
    prof = tooth.profile
    pair = healthy_model.pair
    E, G, L = pair.youngs_modulus, pair.shear_modulus, pair.face_width
    for alpha1 in prof.alpha1_at_radius(np.array([prof.form_radius * 1.001, prof.pitch_radius,
                                                  prof.tip_radius])):
        height, half = prof.contact_point(alpha1)
        d = height - prof.root_height
        h = lambda x: float(prof.half_thickness(prof.root_height + x))  # noqa: E731
        inertia = lambda x: (2 * h(x)) ** 3 * L / 12  # noqa: E731
        bending = quad(lambda x: ((d - x) * math.cos(alpha1) - half * math.sin(alpha1)) ** 2
                       / (E * inertia(x)), 0, d, limit=400, points=[prof.form_height - prof.root_height])[0]
        inv_area = quad(lambda x: 1 / (2 * h(x) * L), 0, d, limit=400,
                        points=[prof.form_height - prof.root_height])[0]
        parts = tooth.components(alpha1)
        assert parts["bending"] == pytest.approx(bending, rel=2e-5)
        assert parts["shear"] == pytest.approx(1.2 * math.cos(alpha1) ** 2 * inv_area / G, rel=2e-5)
        assert parts["axial"] == pytest.approx(math.sin(alpha1) ** 2 * inv_area / E, rel=2e-5)


def test_cracked_section_follows_eqs_19_to_22(healthy_model):
    prof = healthy_model.pinion_profile
    crack = RootCrack.from_mm_deg(1.0, 50)
    thickness = crack.section_thickness(prof)
    tip_half = prof.form_half_thickness - 1e-3 * math.sin(math.radians(50))
    tip_height = prof.form_height - 1e-3 * math.cos(math.radians(50))
    weakened = thickness < 2 * prof.h
    assert np.allclose(thickness[weakened], prof.h[weakened] + tip_half)
    assert np.all(prof.h[weakened] > tip_half)                            # x <= d_v
    assert np.all(prof.y[weakened] >= tip_height)
    assert np.all((prof.h[~weakened] <= tip_half) | (prof.y[~weakened] < tip_height))


@pytest.mark.parametrize("make, name", [
    (lambda: RootCrack.from_mm_deg(-0.1, 50), "crack_depth_mm"),
    (lambda: RootCrack.from_mm_deg(1.0, 0.0), "crack_angle_deg"),
    (lambda: RootCrack.from_mm_deg(1.0, 95.0), "crack_angle_deg"),
    (lambda: RootCrack.from_mm_deg(float("nan"), 50), "crack_depth_mm"),
    (lambda: RootCrack(1e-3, 0.5, tooth=-1), "cracked_tooth"),
])
def test_bad_crack_values(make, name):
    with pytest.raises(ParameterError, match=name):
        make()


def test_crack_must_fit_the_tooth(healthy_model):
    # Tip beyond the tooth centre line: q sin(50 deg) > 1.82 mm.
    with pytest.raises(ParameterError, match=r"crack_depth_mm = 2\.5 .*\[0, 2\.38\d*\] mm"):
        healthy_model.with_crack(RootCrack.from_mm_deg(2.5, 50))
    with pytest.raises(ParameterError, match=r"cracked_tooth = 25 .*\[0, 24\]"):
        healthy_model.with_crack(RootCrack.from_mm_deg(1.0, 50, tooth=25))
    # A shallow crack far longer than the tooth is high (4.65 mm, root to tip) is no root crack.
    for depth_mm, angle_deg in ((100.0, 1.0), (1000.0, 0.001), (4.7, 1.0)):
        with pytest.raises(ParameterError, match=r"crack_depth_mm .*\[0, 4\.65\d*\] mm"):
            healthy_model.with_crack(RootCrack.from_mm_deg(depth_mm, angle_deg))
    healthy_model.with_crack(RootCrack.from_mm_deg(4.6, 1.0))


def test_contact_ratio_below_one_is_rejected(paper_pair):
    with pytest.raises(ParameterError, match=r"contact_ratio = 0\.\d+ .*>= 1"):
        MeshStiffnessModel(paper_pair.replace(addendum_coefficient=0.5))


@pytest.mark.parametrize("points", [0, 3, 2.5, True])
def test_bad_points_per_mesh(healthy_model, points):
    with pytest.raises(ParameterError, match="points_per_mesh"):
        healthy_model.revolution(points)


def test_engagement_stages_split_the_cracked_tooth_mesh_in_three(healthy_model, healthy):
    crack = RootCrack.from_mm_deg(2.0, 50.0, tooth=3)
    curve = healthy_model.with_crack(crack).revolution(200)
    stages = curve.engagement_stages()
    period, ratio = curve.mesh_period_angle, curve.contact_ratio
    assert [s.name for s in stages] == ["entry", "single", "exit"]
    assert stages[0].start == pytest.approx(3 * period)
    assert stages[-1].end == pytest.approx((3 + ratio) * period)
    assert all(a.end == b.start for a, b in zip(stages, stages[1:]))
    # Entry and exit are double contact, the middle stage a single pair (eq. 24).
    for stage, pairs in zip(stages, (2, 1, 2)):
        inside = (curve.angle >= stage.start + 1e-9) & (curve.angle < stage.end - 1e-9)
        assert np.all(curve.pairs_in_contact[inside] == pairs)
    # The stages cover the cracked interval: their drops add up to its mean drop.
    interval = curve.cracked_interval()
    counts = [np.count_nonzero((curve.angle >= s.start - 1e-9) & (curve.angle < s.end - 1e-9))
              for s in stages]
    assert sum(counts) == np.count_nonzero(interval)
    total = sum(s.drop * n for s, n in zip(stages, counts)) / sum(counts)
    assert total / curve.healthy_stiffness[interval].mean() == pytest.approx(
        curve.as_dict()["cracked_interval_mean_reduction"], rel=1e-9)
    # Section 3.1: the drop grows over the engagement, least at entry, most at exit.
    assert 0 < stages[0].drop < stages[1].drop < stages[2].drop
    assert all(s.drop == 0.0 == s.relative_drop for s in healthy.engagement_stages())
