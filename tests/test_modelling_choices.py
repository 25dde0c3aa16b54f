"""Modelling choices that are configuration: the crack-affected zone of eqs. (19)-(22)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.dynamics import GearDynamics
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.model.stiffness import MeshStiffnessModel
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_INTERNAL_RATE_HZ
from gear_vibration_sim.numerics.mesh_tables import MeshTables
from gear_vibration_sim.resources import config_path


@pytest.fixture(scope="module")
def literal_model(paper_pair):
    return MeshStiffnessModel(paper_pair.replace(crack_zone="literal"))


def test_default_reading_is_the_tip_level_one_and_the_yaml_sets_it(paper_pair, tmp_path):
    assert paper_pair.crack_zone == "tip_level"
    table = yaml.safe_load(config_path("paper_table2.yaml").read_text())
    assert table["crack_zone"] == "tip_level"
    table["crack_zone"] = "literal"
    path = tmp_path / "literal.yaml"
    path.write_text(yaml.safe_dump(table))
    assert load_gear_pair(path).crack_zone == "literal"


@pytest.mark.parametrize("value", ["Literal", "root", 1, None])
def test_bad_crack_zone_names_parameter_value_and_choices(paper_pair, value):
    with pytest.raises(ParameterError, match="crack_zone") as info:
        paper_pair.replace(crack_zone=value)
    assert "'tip_level', 'literal'" in str(info.value)


def test_healthy_curve_does_not_depend_on_the_reading(healthy_model, literal_model):
    tip, literal = healthy_model.revolution(100), literal_model.revolution(100)
    np.testing.assert_array_equal(tip.stiffness, literal.stiffness)
    np.testing.assert_array_equal(tip.lsr, literal.lsr)
    # A zero-depth crack is the healthy tooth under either reading.
    zero = literal_model.with_crack(RootCrack.from_mm_deg(0.0, 50.0)).revolution(100)
    np.testing.assert_array_equal(zero.stiffness, tip.stiffness)


def test_literal_reading_thins_more_for_a_short_steep_crack(healthy_model, literal_model):
    """A short crack at a large angle: its tip lies well above the root, so the literal reading
    also thins the fillet below it and the tooth is weaker over the whole engagement."""
    crack = RootCrack.from_mm_deg(0.3, 70.0)
    profile = healthy_model.pinion_profile
    tip_level = crack.section_thickness(profile, "tip_level")
    literal = crack.section_thickness(profile, "literal")
    assert np.all(literal <= tip_level)
    assert np.count_nonzero(literal < tip_level) > 0.1 * profile.y.size
    tip_curve = healthy_model.with_crack(crack).revolution(200)
    literal_curve = literal_model.with_crack(crack).revolution(200)
    interval = tip_curve.cracked_interval()
    assert interval.any() and np.array_equal(interval, literal_curve.cracked_interval())
    assert np.all(literal_curve.stiffness[interval] < tip_curve.stiffness[interval])
    np.testing.assert_array_equal(literal_curve.stiffness[~interval], tip_curve.stiffness[~interval])
    tip_drop = tip_curve.as_dict()["cracked_interval_mean_reduction"]
    literal_drop = literal_curve.as_dict()["cracked_interval_mean_reduction"]
    assert literal_drop > 2.0 * tip_drop > 0.0


def test_section_thickness_rejects_an_unknown_reading(healthy_model):
    with pytest.raises(ParameterError, match="crack_zone = 'fillet'"):
        RootCrack.from_mm_deg(1.0, 50.0).section_thickness(healthy_model.pinion_profile, "fillet")


@pytest.mark.parametrize("crack", [None, RootCrack.from_mm_deg(2.0, 50.0)])
def test_dominant_pair_friction_acts_whole_at_the_stiffest_pair(paper_pair, crack):
    """``u = [f L, 1, r_bp + f L_p, ...]`` (dynamics.py): on each pair ``L`` is the LSR-weighted sum
    of the signs, which partly cancels where the pairs on either side of the pitch point share
    the load; on the dominant pair ``L`` is that pair's sign and ``L_p`` its position."""
    f = paper_pair.friction_coefficient
    angles = np.linspace(0.0, 2 * np.pi, 2000, endpoint=False)
    states = {}
    for choice in ("each", "dominant"):
        model = MeshStiffnessModel(paper_pair.replace(friction_pairs=choice), crack)
        dynamics = GearDynamics(model)
        tables = MeshTables.from_model(model)
        states[choice] = [tables.state(dynamics, a)[1] for a in angles]
    tooth, position = model.contact_positions(angles)
    pair_k = np.full(position.shape, -1.0)
    for slot in range(model.slots):
        engaged = tooth[slot] >= 0
        cracked = tooth[slot] == (crack.tooth if crack is not None else -2)
        pair_k[slot, engaged & ~cracked] = model.pair_stiffness(position[slot, engaged & ~cracked])
        if crack is not None:
            pair_k[slot, cracked] = model.pair_stiffness(position[slot, cracked], cracked=True)
    s = position[np.argmax(pair_k, axis=0), np.arange(angles.size)]
    sign = np.where(s >= model.pitch_point, 1.0, -1.0)
    dominant = np.array(states["dominant"])
    each = np.array(states["each"])
    assert np.allclose(dominant[:, 0], f * sign)
    assert np.allclose(dominant[:, 2], dynamics.r_bp + f * sign * s)
    assert np.all(np.abs(each[:, 0]) <= f * (1 + 1e-12))
    assert np.mean(np.abs(each[:, 0]) < 0.9 * f) > 0.2          # the double-contact zones
    np.testing.assert_array_equal(each[:, 1], dominant[:, 1])    # the mesh force itself is shared


def test_bad_friction_pairs(paper_pair):
    with pytest.raises(ParameterError, match="friction_pairs = 'all'"):
        paper_pair.replace(friction_pairs="all")


@pytest.mark.parametrize("law", ["constant", "proportional"])
def test_mesh_force_follows_the_chosen_damping_law(paper_pair, law):
    """The raw response (output at the internal rate) satisfies eq. (29), ``F = k_m delta + c_m
    delta'``, with the law's ``c_m`` at every sample away from a stiffness jump, and not with
    the other law's."""
    pair = paper_pair.replace(mesh_damping_law=law)
    engine = StreamingEngine(pair, crack=RootCrack.from_mm_deg(2.0, 50.0), noise_std=0.0,
                             sample_rate_hz=DEFAULT_INTERNAL_RATE_HZ)
    block = engine.advance(8000)        # 1.6 revolutions at 2400 rpm: the cracked tooth meshes
    dyn = engine.dynamics
    c = block.column
    rate = (c("pinion_y_vel_m_s") - c("gear_y_vel_m_s") + dyn.r_bp * c("pinion_theta_vel_rad_s")
            - dyn.r_bg * c("gear_theta_vel_rad_s"))
    k, force, delta = c("mesh_stiffness_N_m"), c("mesh_force_N"), c("mesh_deflection_m")
    # Samples next to a jump of k_m carry the band-limited step of the jump (kernel.py).
    smooth = np.ones(k.size, dtype=bool)
    jumps = np.flatnonzero(np.abs(np.diff(k)) > 1e-2 * dyn.mean_stiffness)
    smooth[jumps] = smooth[jumps + 1] = False
    assert jumps.size > 0 and smooth.mean() > 0.9
    at_mean = dyn.mesh_damping + dyn.mesh_damping_per_stiffness * dyn.mean_stiffness
    eq30 = 2 * pair.mesh_damping_ratio * np.sqrt(dyn.mean_stiffness * dyn.equivalent_mass)
    assert at_mean == pytest.approx(eq30)
    laws = {"constant": np.full(k.size, at_mean), "proportional": at_mean * k / dyn.mean_stiffness}
    damping_scale = np.abs(at_mean * rate).max()
    for name, c_m in laws.items():
        residual = np.abs(force - k * delta - c_m * rate)[smooth].max() / damping_scale
        if name == law:
            assert residual < 1e-6
        else:
            assert residual > 1e-2


def test_bad_mesh_damping_law(paper_pair):
    with pytest.raises(ParameterError, match="mesh_damping_law = 'eq30'"):
        paper_pair.replace(mesh_damping_law="eq30")
