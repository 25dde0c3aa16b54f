"""Gear-pair parameters: the paper's Table 2 from YAML and every rejection of impossible input."""

from __future__ import annotations

import dataclasses
import math
import os

import pytest
import yaml

from gear_vibration_sim.errors import ConfigFileError, ParameterError
from gear_vibration_sim.model.config_file import MAX_CONFIG_BYTES
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.resources import config_path


def test_paper_table2_values(paper_pair):
    p = paper_pair
    assert (p.module, p.face_width, p.pressure_angle_deg) == (2e-3, 20e-3, 20.0)
    assert (p.youngs_modulus, p.poisson_ratio) == (2e11, 0.3)
    assert (p.pinion.teeth, p.gear.teeth) == (25, 30)
    assert (p.pinion.mass, p.gear.mass) == (0.31, 0.44)
    for wheel in (p.pinion, p.gear):
        assert wheel.support_stiffness_x == wheel.support_stiffness_y == 6.7e8
        assert wheel.support_damping_x == wheel.support_damping_y == 1.8e3
        assert isinstance(wheel.support_stiffness_x, float)
    assert p.shear_modulus == pytest.approx(2e11 / 2.6)
    assert p.inertia(p.pinion) == pytest.approx(0.5 * 0.31 * 0.025 ** 2)


def _write(tmp_path, data):
    path = tmp_path / "pair.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture()
def table2():
    return yaml.safe_load(config_path("paper_table2.yaml").read_text())


@pytest.mark.parametrize("key, value, fragment", [
    ("module", 0.0, "module = 0.0"),
    ("module", -2e-3, "(0, 0.1] m"),
    ("face_width", -1.0, "face_width"),
    ("youngs_modulus", 0.0, "youngs_modulus"),
    ("poisson_ratio", 0.5, "[0, 0.5)"),
    ("pressure_angle_deg", 60.0, "[10, 35] deg"),
    ("mesh_damping_ratio", 0.2, "[0.03, 0.1]"),
    ("friction_coefficient", -0.1, "friction_coefficient"),
    ("cutter_tip_radius_coefficient", 0.5, "cutter_tip_radius_coefficient"),
    ("module", "two", "a finite number"),
    ("module", float("nan"), "a finite number"),
])
def test_bad_pair_values_name_parameter_value_and_range(tmp_path, table2, key, value, fragment):
    table2[key] = value
    with pytest.raises(ParameterError, match=key) as info:
        load_gear_pair(_write(tmp_path, table2))
    assert fragment in str(info.value)
    assert "allowed" in str(info.value)


@pytest.mark.parametrize("role, key, value, fragment", [
    ("pinion", "teeth", 12, "pinion.teeth"),        # undercut below z = 17 for 20 deg
    ("gear", "teeth", 20.5, "gear.teeth"),
    ("pinion", "mass", 0.0, "pinion.mass"),
    ("gear", "bore_radius", 0.03, "gear.bore_radius"),  # bigger than the root circle
    ("pinion", "support_stiffness_y", -1.0, "pinion.support_stiffness_y"),
])
def test_bad_wheel_values(tmp_path, table2, role, key, value, fragment):
    table2[role][key] = value
    with pytest.raises(ParameterError, match=fragment.replace(".", r"\.")):
        load_gear_pair(_write(tmp_path, table2))


def test_unknown_and_missing_keys(tmp_path, table2):
    table2["modul"] = 2e-3
    with pytest.raises(ConfigFileError, match=r"unknown key\(s\) \['modul'\]"):
        load_gear_pair(_write(tmp_path, table2))
    del table2["modul"]
    table2["pinion"]["tooth_count"] = 3
    with pytest.raises(ConfigFileError, match="pinion: unknown key"):
        load_gear_pair(_write(tmp_path, table2))
    del table2["pinion"]["tooth_count"]
    del table2["gear"]["mass"]
    with pytest.raises(ConfigFileError, match=r"missing key\(s\) \['mass'\]"):
        load_gear_pair(_write(tmp_path, table2))


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigFileError, match="cannot read"):
        load_gear_pair(tmp_path / "absent.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("module: [1, 2\n")
    with pytest.raises(ConfigFileError, match="not valid YAML"):
        load_gear_pair(bad)


def test_files_that_are_not_small_utf8_yaml_with_unique_keys_are_refused(tmp_path, paper_pair):
    text = config_path("paper_table2.yaml").read_text()
    duplicate = tmp_path / "duplicate.yaml"
    duplicate.write_text(text + "module: 3.0e-3\n")
    with pytest.raises(ConfigFileError, match=r"key 'module' given twice \(first on line \d+\)"):
        load_gear_pair(duplicate)
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes(text.encode() + b"# Zahnr\xe4der\n")
    with pytest.raises(ConfigFileError, match="not UTF-8 text"):
        load_gear_pair(latin1)
    huge = tmp_path / "huge.yaml"
    huge.write_bytes(b"#" * (MAX_CONFIG_BYTES + 1))
    with pytest.raises(ConfigFileError, match=f"allowed at most {MAX_CONFIG_BYTES} bytes"):
        load_gear_pair(huge)
    with pytest.raises(ConfigFileError, match="not a regular file"):
        load_gear_pair("/dev/zero")
    with pytest.raises(ConfigFileError, match="Is a directory"):
        load_gear_pair(tmp_path)
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    with pytest.raises(ConfigFileError, match="not a regular file"):   # and does not hang
        load_gear_pair(fifo)


def test_frozen_and_replace_revalidates(paper_pair):
    with pytest.raises(dataclasses.FrozenInstanceError):
        paper_pair.module = 3e-3
    with pytest.raises(ParameterError, match="face_width"):
        paper_pair.replace(face_width=0.0)
    assert paper_pair.replace(module=3e-3).pitch_radius(paper_pair.pinion) == pytest.approx(0.0375)
    assert math.isclose(paper_pair.pressure_angle, math.radians(20))
