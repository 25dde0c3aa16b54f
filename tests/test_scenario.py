"""Scenario files: round trip to labelled recordings (their truth states the steps), and the
errors of a bad file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.scoring.detectors import MonitorDetector
from gear_monitor.scoring.scorer import score_recording
from gear_monitor.scoring.truth import read_truth
from gear_vibration_sim.cli.main import main
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ, DEFAULT_TORQUE_NM
from gear_vibration_sim.numerics.scenario import load_scenario, parse_scenario

RATE = DEFAULT_SAMPLE_RATE_HZ
SCENARIOS = Path(__file__).resolve().parents[1] / "config" / "scenarios"
SCENARIO = {"runs": [
    {"name": "healthy", "duration_s": 0.5, "seeds": [1, 2]},
    {"name": "steps", "duration_s": 1.0, "seeds": [7], "crack_angle_deg": 45, "cracked_tooth": 2,
     "crack": [{"time_s": 0.3, "depth_mm": 1.5}, {"time_s": 0.81, "depth_mm": 0.0}],
     "speed_steps": [{"time_s": 0.5, "speed_rpm": 3000, "ramp_s": 0.1}],
     "torque_steps": [{"time_s": 0.6, "torque_Nm": 40}]},
]}


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    directory = tmp_path_factory.mktemp("scenario")
    (directory / "s.yaml").write_text(yaml.safe_dump(SCENARIO), encoding="utf-8")
    assert main(["scenario", str(directory / "s.yaml"), "--out", str(directory / "out"), "--jobs", "2"]) == 0
    return directory / "out"


def test_every_run_and_seed_is_a_recording_listed_in_the_index(suite):
    index = json.loads((suite / "index.json").read_text())
    assert [r["file"] for r in index["recordings"]] == ["healthy_s1.mcap", "healthy_s2.mcap", "steps_s7.mcap"]
    assert sorted(p.name for p in suite.glob("*.mcap")) == ["healthy_s1.mcap", "healthy_s2.mcap", "steps_s7.mcap"]
    steps = index["recordings"][2]
    assert steps["crack"][0] == {"time_s": 0.3, "depth_mm": 1.5, "angle_deg": 45.0, "tooth": 2}
    assert steps["speed_steps"] == [{"time_s": 0.5, "speed_rpm": 3000.0, "ramp_s": 0.1}]


def test_the_truth_states_each_step_at_the_block_it_took_effect(suite):
    _, truth = read_truth(suite / "steps_s7.mcap")
    got = [(round(c.time_s, 6), c.values["crack_depth_mm"], c.values["speed_rpm"], c.values["torque_Nm"])
           for c in truth]
    torque = truth[0].values["torque_Nm"]
    # 0.81 s falls inside the block from 0.80 s: the change waits for the block at 0.85 s.
    assert got == [(0.0, "0", "2400", torque), (0.3, "1.5", "2400", torque), (0.5, "1.5", "3000", torque),
                   (0.6, "1.5", "3000", "40"), (0.85, "0", "3000", "40")]
    assert truth[1].values["sample_index"] == str(round(0.3 * RATE))
    assert (truth[1].values["crack_angle_deg"], truth[1].values["cracked_tooth"]) == ("45", "2")
    assert {c.values["seed"] for c in truth} == {"7"}
    _, other = read_truth(suite / "healthy_s2.mcap")
    assert [c.values["seed"] for c in other] == ["2"]


def test_the_shipped_scenarios_load():
    for path in sorted(SCENARIOS.glob("*.yaml")):
        assert load_scenario(path), path


@pytest.mark.parametrize("change, words", [
    ({"speed": 3}, ["runs[0].speed", "a key of runs[0]"]),
    ({"duration_s": 0}, ["runs[0].duration_s", "0", "(0, 3600] s"]),
    ({"seeds": []}, ["runs[0].seeds", "non-empty"]),
    ({"seeds": [1.5]}, ["runs[0].seeds[0]", "1.5"]),
    ({"speed_rpm": 30000}, ["runs[0].speed_rpm", "30000", "20000"]),
    ({"crack": [{"time_s": 2, "depth_mm": 1}]}, ["runs[0].crack[0].time_s", "within duration_s"]),
    ({"crack": [{"time_s": 0.5, "depth_mm": 1}, {"time_s": 0.2, "depth_mm": 2}]},
     ["runs[0].crack[1].time_s", "0.2", "in time order"]),
    ({"crack": [{"time_s": 0.5, "depth_mm": 3.0}]}, ["runs[0].crack[0].depth_mm", "3.0", "mm"]),
    ({"crack": [{"time_s": 0.5}]}, ["runs[0].crack[0]", "time_s and depth_mm"]),
    ({"profile": {"torque_band_fraction": 2}}, ["runs[0].profile.torque_band_fraction", "2"]),
    ({"name": "a/b"}, ["runs[0].name", "a/b", "file stem"]),
    ({"crack_growth": {"start_s": 0.2, "end_s": 2, "depth_from_mm": 0.2, "depth_to_mm": 1}},
     ["runs[0].crack_growth.end_s", "2", "within duration_s"]),
    ({"crack_growth": {"start_s": 0.2, "end_s": 0.8, "depth_from_mm": 1, "depth_to_mm": 0.5}},
     ["runs[0].crack_growth.depth_to_mm", "0.5", "deeper than depth_from_mm"]),
    ({"crack_growth": {"start_s": 0.2, "end_s": 0.8, "depth_from_mm": 0.2, "depth_to_mm": 1, "law": "cubic"}},
     ["runs[0].crack_growth.law", "cubic", "linear, paris"]),
    ({"crack_growth": {"start_s": 0.2, "end_s": 0.8, "depth_from_mm": 0.2}},
     ["runs[0].crack_growth", "depth_to_mm"]),
    ({"crack_growth": {"start_s": 0.2, "end_s": 0.8, "depth_from_mm": 0.2, "depth_to_mm": 3.0}},
     ["runs[0].crack[", "depth_mm", "mm"]),
    ({"crack": [{"time_s": 0.5, "depth_mm": 1}],
      "crack_growth": {"start_s": 0.2, "end_s": 0.8, "depth_from_mm": 0.2, "depth_to_mm": 1}},
     ["runs[0].crack_growth", "one of crack, crack_growth"]),
])
def test_a_bad_scenario_names_the_key_the_value_and_the_range(change, words):
    run = {"name": "r", "duration_s": 1.0, "seeds": [1]} | change
    with pytest.raises(ParameterError) as raised:
        parse_scenario({"runs": [run]})
    for word in words:
        assert word in str(raised.value), str(raised.value)


def test_bad_files_are_refused_with_one_line(tmp_path, capsys):
    (tmp_path / "bad.yaml").write_text("runs: [", encoding="utf-8")
    assert main(["scenario", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "out")]) == 2
    assert "FILE" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="runs"):
        parse_scenario({"runs": []})
    with pytest.raises(ParameterError, match="a name no other run has"):
        parse_scenario({"runs": [{"name": "a", "duration_s": 1, "seeds": [1]}] * 2})


def test_a_crack_growth_becomes_steps_that_follow_its_law():
    run = {"name": "g", "duration_s": 30.0, "seeds": [1],
           "crack_growth": {"start_s": 10, "end_s": 28, "depth_from_mm": 0.25, "depth_to_mm": 2.0,
                            "step_s": 2}}
    (spec,) = parse_scenario({"runs": [run]})
    times = [t for t, _ in spec.crack]
    depths = [c.depth_mm for _, c in spec.crack]
    assert times == [10.0 + 2 * k for k in range(10)]
    assert depths[0] == 0.25 and depths[-1] == 2.0
    assert all(b > a for a, b in zip(depths, depths[1:]))
    # Paris-law-like with m = 3: 1/sqrt(a) falls linearly in time.
    inverse_root = [d ** -0.5 for d in depths]
    steps = [b - a for a, b in zip(inverse_root, inverse_root[1:])]
    assert max(steps) == pytest.approx(min(steps), rel=1e-6)
    linear = parse_scenario({"runs": [run | {"crack_growth": run["crack_growth"] | {"law": "linear"}}]})[0]
    linear_depths = [c.depth_mm for _, c in linear.crack]
    assert linear_depths[5] == pytest.approx(0.25 + 1.75 * 5 / 9)
    assert depths[5] < linear_depths[5]      # slow first, then fast


def test_the_monitor_detector_follows_the_operating_point_the_recording_reports(suite):
    """The simulator's status in the recording steps the speed to 3000 rpm at 0.5 s and the torque
    to 40 N m at 0.6 s; the scored monitor ends up judging against that, as the live node would."""
    detector = MonitorDetector(baseline_revolutions=20, window_revolutions=2, hop_revolutions=1)
    score_recording(suite / "steps_s7.mcap", detector)
    assert detector.operating_point == OperatingPoint(3000.0, 40.0)
    score_recording(suite / "healthy_s1.mcap", detector)            # reset for the next recording
    assert detector.operating_point == OperatingPoint(2400.0, DEFAULT_TORQUE_NM)
