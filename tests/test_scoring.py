"""The scorer on detectors of known behaviour, the two built-in detectors, and ``gear-monitor score``
(small recordings written as ``gear-sim simulate --out`` writes them; no ROS processes)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from recordings import BLOCK, BLOCKS_PER_S, write_suite

from gear_monitor.cli.main import main
from gear_monitor.detection.indicators import INDICATOR_NAMES
from gear_monitor.scoring.detectors import (
    Decision,
    Detector,
    DetectorLoadError,
    MonitorDetector,
    RmsDetector,
    StreamInfo,
    block_times_s,
    load_detector,
)
from gear_monitor.scoring.roc import auc
from gear_monitor.scoring.scorer import score_recording, score_suite
from gear_monitor.scoring.truth import TruthError, grade_mm, read_truth
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ

RATE = DEFAULT_SAMPLE_RATE_HZ
#: name: (seconds, seed, {block index: crack depth from that block on, mm})
SUITE = {
    "healthy.mcap": (5.0, 1, {}),
    "cracked.mcap": (6.0, 2, {70: 2.0}),                 # 2.0 mm from 3.5 s
    "growing.mcap": (4.0, 3, {40: 1.0, 60: 2.0}),        # 1.0 mm from 2 s, 2.0 mm from 3 s
}
HEALTHY_BLOCKS = 100 + 70 + 40
#: Short recordings: the monitor learns from 80 revolutions (2 s at 2400 rpm).
MONITOR_OPTIONS = {"baseline_revolutions": 80}


@pytest.fixture(scope="module")
def suite(paper_pair, tmp_path_factory):
    return write_suite(tmp_path_factory.mktemp("suite"), paper_pair, SUITE)


class AlwaysAlarms:
    """ERROR at the end of every block."""

    def reset(self, info: StreamInfo) -> None:
        pass

    def update(self, block) -> Decision:
        return Decision(float(block_times_s(block)[-1]), "error", 1.0)


class NeverAlarms:
    """OK at the end of every block."""

    def reset(self, info: StreamInfo) -> None:
        pass

    def update(self, block) -> Decision:
        return Decision(float(block_times_s(block)[-1]), "ok", 0.0)


class Oracle:
    """ERROR from the first sample of a cracked block on, OK before: it reads the truth, and
    estimates the grade right (1-4 for 0.5-2.0 mm). Its indicator "depth" ranks every cracked
    decision above every healthy one, "inverted" every healthy one above, "flat" ties all."""

    def reset(self, info: StreamInfo) -> None:
        self.truth = read_truth(info.recording)[1]

    def update(self, block) -> Decision:
        start_s = float(block_times_s(block)[0])
        depth = [change.depth_mm for change in self.truth if change.time_s <= start_s][-1]
        return Decision(start_s, "error" if depth > 0 else "ok", depth, depth / 0.5,
                        {"depth": depth, "inverted": -depth, "flat": 1.0})


def _grades(summary):
    return {row["grade_mm"]: row for row in summary["grades"]}


def test_the_test_detectors_are_detectors():
    for detector in (AlwaysAlarms(), NeverAlarms(), Oracle(), MonitorDetector(), RmsDetector()):
        assert isinstance(detector, Detector)


def test_always_alarms_detects_every_grade_one_block_late_and_false_alarms_at_its_rate(suite):
    summary = score_suite(suite, AlwaysAlarms()).as_dict()
    grades = _grades(summary)
    assert sorted(grades) == [1.0, 2.0]
    assert grades[2.0]["episodes"] == 2 and grades[1.0]["episodes"] == 1
    for row in grades.values():
        assert row["pod_warn"] == row["pod_error"] == 1.0
        # The first decision in an episode ends the block that starts at its onset.
        assert row["delay_warn_s"]["max"] == pytest.approx((BLOCK - 1) / RATE, abs=1e-6)
        assert row["delay_error_s"]["median"] == pytest.approx((BLOCK - 1) / RATE, abs=1e-6)
    assert summary["false_alarms"] == HEALTHY_BLOCKS
    assert summary["false_alarm_onsets"] == len(SUITE)        # one rise per recording
    # Healthy time runs from each recording's first sample to its onset (or last sample).
    healthy_s = HEALTHY_BLOCKS / BLOCKS_PER_S - 1 / RATE
    assert summary["healthy_hours"] * 3600 == pytest.approx(healthy_s, abs=1e-6)
    assert summary["false_alarms_per_hour"] == pytest.approx(BLOCKS_PER_S * 3600, rel=1e-3)


def test_never_alarms_detects_nothing_and_never_false_alarms(suite):
    summary = score_suite(suite, NeverAlarms()).as_dict()
    for row in summary["grades"]:
        assert row["pod_warn"] == row["pod_error"] == 0.0
        assert row["delay_warn_s"]["median"] is None
        assert row["auc"] == 0.5                            # every score ties: no better than chance
        assert row["severity_error"] is None                # no estimate made
    assert summary["false_alarms"] == summary["false_alarm_onsets"] == 0
    assert summary["false_alarms_per_hour"] == 0.0


def test_an_alarm_exactly_at_onset_has_no_delay_and_no_false_alarm(suite):
    summary = score_suite(suite, Oracle()).as_dict()
    for row in summary["grades"]:
        assert row["pod_warn"] == row["pod_error"] == 1.0
        assert row["delay_error_s"]["max"] == pytest.approx(0.0, abs=1e-9)
        assert row["score_at_error"] == row["grade_mm"]            # the oracle's score is the depth
        assert row["auc"] == 1.0
        assert row["severity_error"] == row["severity_abs_error"] == 0.0
        assert row["auc_by_indicator"] == {"depth": 1.0, "inverted": 0.0, "flat": 0.5}
    assert summary["false_alarms"] == 0


def test_roc_curves_run_from_corner_to_corner_and_their_area_is_the_auc(suite):
    result = score_suite(suite, Oracle())
    assert result.grades_mm == [1.0, 2.0] and result.indicator_names == ["depth", "inverted", "flat"]
    fpr, tpr = result.roc(2.0, "depth")
    assert (fpr[0], tpr[0], fpr[-1], tpr[-1]) == (0.0, 0.0, 1.0, 1.0)
    assert tpr[1] == 1.0 and fpr[1] == 0.0                 # perfect: all positives before any negative
    for indicator in (None, "inverted", "flat"):
        fpr, tpr = result.roc(2.0, indicator)
        assert np.all(np.diff(fpr) >= 0) and np.all(np.diff(tpr) >= 0)
        area = float(np.sum(np.diff(fpr) * tpr[1:]))       # steps: the value after each rise
        expected = {None: 1.0, "inverted": 0.0}.get(indicator)
        if expected is not None:
            assert area == pytest.approx(expected)
    with pytest.raises(TruthError, match="grade 1.5"):
        result.roc(1.5)
    monitor = score_suite(suite, MonitorDetector(**MONITOR_OPTIONS))
    assert set(monitor.indicator_names) == set(INDICATOR_NAMES)
    assert monitor.as_dict()["grades"][-1]["auc_by_indicator"]["rms"] > 0.9


def test_score_plot_draws_the_roc_figure(suite, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "roc.png"
    assert main(["score", str(suite), "--detector", f"{__name__}:Oracle", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "figure written" in capsys.readouterr().out


def test_the_monitor_raises_error_on_the_crack_and_nothing_on_the_healthy_run(suite):
    detector = MonitorDetector(**MONITOR_OPTIONS)
    cracked = score_recording(suite / "cracked.mcap", detector)
    episode, = cracked.episodes
    assert (episode.grade_mm, episode.onset_s) == (2.0, pytest.approx(3.5))
    assert episode.first_error_s is not None and episode.first_error_s > episode.onset_s
    assert episode.severity_at_error >= 1
    assert cracked.false_alarms == 0
    healthy = score_recording(suite / "healthy.mcap", detector)       # reset between recordings
    assert healthy.decisions > 0 and healthy.false_alarms == 0 and healthy.episodes == []


def test_the_rms_detector_warns_on_the_crack_and_nothing_on_the_healthy_run(suite):
    detector = RmsDetector()
    cracked = score_recording(suite / "cracked.mcap", detector)
    episode, = cracked.episodes
    assert episode.first_warn_s is not None and episode.score_at_warn >= detector.k_warn
    assert cracked.false_alarms == 0
    healthy = score_recording(suite / "healthy.mcap", detector)
    # One decision per block once learned (2.25 s of the 5 s): revolutions of 640 samples.
    assert healthy.decisions == 5 * BLOCKS_PER_S - 45 and healthy.false_alarms == 0


def test_score_command_prints_a_table_and_json(suite, capsys):
    assert main(["score", str(suite), "--detector", "gear_monitor.scoring.detectors:RmsDetector",
                 "--option", "k_warn=3"]) == 0
    table = capsys.readouterr().out
    assert table.startswith("RmsDetector: 3 recordings") and "false alarms:" in table
    assert main(["score", str(suite), "--detector", f"{__name__}:NeverAlarms", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["recordings"] == 3 and summary["false_alarms"] == 0
    assert {row["grade_mm"] for row in summary["grades"]} == {1.0, 2.0}


def test_worker_processes_give_the_figures_of_one_process(suite, capsys):
    spec = "gear_monitor.scoring.detectors:RmsDetector"
    summaries = []
    for jobs in ("1", "2"):
        assert main(["score", str(suite), "--detector", spec, "--jobs", jobs, "--json"]) == 0
        summaries.append(json.loads(capsys.readouterr().out))
    assert summaries[0] == summaries[1]
    assert summaries[0]["grades"][0]["episodes"] == 1


def test_bad_detectors_and_suites_are_refused(tmp_path, capsys):
    with pytest.raises(DetectorLoadError, match="module:Class"):
        load_detector("RmsDetector")
    with pytest.raises(DetectorLoadError, match="No module named"):
        load_detector("no_such_module:X")
    with pytest.raises(DetectorLoadError, match="reset"):
        load_detector("builtins:dict")
    with pytest.raises(ParameterError, match="k_error"):
        RmsDetector(k_warn=5.0, k_error=2.0)
    with pytest.raises(ParameterError, match="level"):
        Decision(0.0, "alarm")
    with pytest.raises(TruthError, match="no .mcap"):
        score_suite(tmp_path, NeverAlarms())
    assert main(["score", str(tmp_path / "missing")]) == 2
    assert "DIR" in capsys.readouterr().err


def test_auc_counts_pairs_ranked_right_and_ties_half():
    assert auc([2.0, 3.0], [1.0, 2.0]) == 0.875
    assert auc([0.0], [1.0, 2.0]) == 0.0 and auc([], [1.0]) is None


def test_depths_count_as_the_nearest_grade():
    assert [grade_mm(d) for d in (0.0, 0.2, 0.74, 0.76, 1.3, 1.9, 2.38)] == [0.0, 0.5, 0.5, 1.0, 1.5, 2.0, 2.0]
