"""``gear-sim tvms`` run as a user runs it, in a subprocess."""

from __future__ import annotations

import functools
import json

import cli_harness
import numpy as np
import pytest

gear_sim = functools.partial(cli_harness.gear_sim, timeout_s=120.0)


def test_json_has_the_documented_figures():
    report = json.loads(gear_sim("tvms", "--json").stdout)
    for key in ("mean_stiffness_N_per_m", "min_stiffness_N_per_m", "max_stiffness_N_per_m",
                "single_pair_mean_N_per_m", "double_pair_mean_N_per_m", "contact_ratio",
                "hertz_stiffness_N_per_m", "cracked_interval_mean_reduction"):
        assert isinstance(report[key], float), key
    assert report["min_stiffness_N_per_m"] < report["mean_stiffness_N_per_m"] < report["max_stiffness_N_per_m"]
    assert report["cracked_interval_mean_reduction"] == 0.0
    assert report["parameters"]["gear_pair"]["pinion"]["teeth"] == 25
    assert report["parameters"]["points_per_mesh"] == 200


def test_crack_series_csv_and_plot(tmp_path):
    csv, png = tmp_path / "tvms.csv", tmp_path / "tvms.png"
    out = gear_sim("tvms", "--crack-depth-mm", "0.5", "2.0", "--points-per-mesh", "50",
                   "--csv", str(csv), "--plot", str(png), "--json").stdout
    report = json.loads(out)
    reductions = [case["cracked_interval_mean_reduction"] for case in report["cases"]]
    assert 0 < reductions[0] < reductions[1]
    table = np.genfromtxt(csv, delimiter=",", names=True)
    assert table.shape == (25 * 50,)
    assert "tvms_N_per_m_q2mm_a50deg" in table.dtype.names
    lsr = table["lsr_pair1_q2mm_a50deg"] + table["lsr_pair2_q2mm_a50deg"]
    assert np.allclose(lsr, 1.0)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_single_case_csv_columns(tmp_path):
    csv = tmp_path / "one.csv"
    gear_sim("tvms", "--crack-depth-mm", "1", "--csv", str(csv))
    header = csv.read_text().splitlines()[0]
    assert header == "pinion_angle_rad,tvms_N_per_m,lsr_pair1,lsr_pair2"


@pytest.mark.parametrize("args, message", [
    (["--crack-depth-mm", "3"], "crack_depth_mm = 3.0 is out of range: allowed [0, 2.382] mm"),
    (["--crack-angle-deg", "120"], "crack_angle_deg = 120.0 is out of range: allowed (0, 90] deg"),
    (["--points-per-mesh", "1"], "points_per_mesh = 1"),
    (["--config", "/nonexistent.yaml"], "cannot read gear config"),
    (["--crack-depth-mm", "1", "2", "--crack-angle-deg", "20", "30"], "several values for one"),
])
def test_bad_input_is_a_clear_error(args, message):
    result = gear_sim("tvms", *args, check=False)
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr


def test_paper_figures_draw_figs_7_and_8_side_by_side(tmp_path):
    png = tmp_path / "figs.png"
    report = json.loads(gear_sim("tvms", "--paper-figures", "--points-per-mesh", "40",
                                 "--plot", str(png), "--json").stdout)
    cases = [(c["crack_depth_mm"], c["crack_angle_deg"]) for c in report["cases"]]
    np.testing.assert_allclose(cases, [(0.5, 50), (1.0, 50), (1.5, 50), (2.0, 50),
                                       (1.0, 20), (1.0, 30), (1.0, 40)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    result = gear_sim("tvms", "--paper-figures", "--crack-depth-mm", "1", check=False)
    assert result.returncode == 2
    assert "together with --paper-figures" in result.stderr
