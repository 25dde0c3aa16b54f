"""The ROS path of the scorer: recordings replayed over DDS into an external detector node in
its own process, whose alarm topic is judged by the recordings' truth."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from recordings import write_suite
from ros_harness import RosProcess

NODE = Path(__file__).resolve().parent / "nodes" / "rms_alarm_node.py"
#: name: (seconds, seed, {block index: crack depth from that block on, mm})
SUITE = {"healthy.mcap": (3.0, 1, {}), "cracked.mcap": (4.0, 2, {50: 2.0})}


@pytest.fixture(scope="module")
def suite(paper_pair, tmp_path_factory):
    return write_suite(tmp_path_factory.mktemp("ros_suite"), paper_pair, SUITE, frame_id="gb7")


def test_an_external_node_is_scored_by_replaying_the_suite_into_it(suite):
    with RosProcess.python_module("gear_monitor.cli.main", [
            "score", str(suite), "--ros-detector", f"{sys.executable} {NODE}", "--rate", "2",
            "--json"]) as scorer:
        assert scorer.process.wait(timeout=300) == 0, scorer.stderr
        summary = json.loads(scorer.stdout)
    assert summary["detector"].endswith("rms_alarm_node.py") and summary["recordings"] == 2
    (grade,) = summary["grades"]
    assert grade["grade_mm"] == 2.0 and grade["pod_error"] == 1.0
    # The node judges every block after learning 20 and stamps its verdict with the block's
    # stamp: the first cracked block (2.5 s) is the onset itself.
    assert grade["delay_error_s"]["max"] == pytest.approx(0.0, abs=1e-6)
    assert summary["false_alarms"] == 0
    per_recording = {Path(r["recording"]).name: r for r in summary["per_recording"]}
    # Every block after the 20 learned gives one verdict; none is lost over DDS.
    assert per_recording["healthy.mcap"]["decisions"] == 60 - 20
    assert per_recording["cracked.mcap"]["decisions"] == 80 - 20


def test_a_detector_command_that_dies_is_reported_in_one_line(suite):
    with RosProcess.python_module("gear_monitor.cli.main", [
            "score", str(suite), "--ros-detector", f"{sys.executable} -c 'raise SystemExit(3)'"]) as scorer:
        assert scorer.process.wait(timeout=120) == 2
        assert "exited with 3" in scorer.stderr and scorer.stderr.count("\n") == 1
