"""``gear-monitor demo`` tells its story (issue 17) and is private by default (issue 12, item 6).

The :class:`Story` unit tests feed it what the launcher's subscriptions decode (including the
latched alarm topic's repeats); the end-to-end test runs the real demo and checks its output
against the recording it wrote.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from ros_harness import ros_environment
from rosbags.highlevel import AnyReader

from gear_monitor.cli.demo import (
    DEFAULT_DOMAIN_ID,
    DEFAULT_FOLDER,
    CrackSchedule,
    Story,
    network_settings,
    scenario_schedule,
)
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.block_msg import msg_to_block

ORIGIN_S = 1_797_422_400.0          # ROS time of sample 0


def story_of(schedule=CrackSchedule((), (), ())):
    lines: list[str] = []
    return Story({"gearbox1": schedule}, write=lines.append), lines


def alarm(state, previous, severity=0, fired="", at_s=0.0, reason="why"):
    return ({"state": state, "previous_state": previous, "severity": str(severity), "fired": fired,
             "transition_time_s": f"{ORIGIN_S + at_s:.9f}"}, f"{state}: {reason}")


def test_alarm_lines_in_stream_time_once_each_without_doubled_labels():
    story, lines = story_of()
    story.on_block("gearbox1", round(ORIGIN_S * 1e9) + 10**9, 1.0, 1.05, 1279)
    events = [alarm("learning", "none"), alarm("ok", "learning", at_s=10.4),
              alarm("error", "ok", 1, "rms,na4", at_s=20.53, reason="score >= k_error"),
              alarm("error", "ok", 1, "rms,na4", at_s=20.53)]          # latched: delivered again
    for values, message in events:
        story.on_alarm("gearbox1", values, message, ORIGIN_S)
    assert lines == ["[  10.40 s] gearbox1: baseline learned, monitoring: OK",
                     "[  20.53 s] gearbox1: ERROR (was OK), severity 1, fired: rms, na4 "
                     "(score >= k_error)"]
    assert story.gearboxes["gearbox1"].alarms == 1


def test_learning_progress_crack_steps_and_severity_grades_are_told():
    schedule = scenario_schedule(1, 15.0, 5.0)
    story, lines = story_of(schedule)
    stamp = round(ORIGIN_S * 1e9)
    for revolutions in (40, 60, 120, 130, 310):
        story.on_learning("gearbox1", ORIGIN_S + revolutions / 40, revolutions, 400)
    for k in range(0, 700):                     # 35 s of 50 ms blocks
        story.on_block("gearbox1", stamp + k * 50_000_000, k * 0.05, k * 0.05 + 0.049, 1280 * k + 1279)
    story.on_alarm("gearbox1", *alarm("error", "ok", 1, "rms", at_s=20.5), ORIGIN_S)
    for at_s, severity in ((21.0, 1), (25.4, 2), (25.5, 2), (33.4, 3), (33.5, 1)):
        story.on_window("gearbox1", ORIGIN_S + at_s, severity, 10.0 ** severity)
    text = "\n".join(lines)
    assert [line.split(": ", 1)[1] for line in lines if "learning" in line] == [
        "learning the baseline: 40/400 revolutions", "learning the baseline: 120/400 revolutions",
        "learning the baseline: 310/400 revolutions"]
    for at_s, depth in ((15, 0.5), (20, 1), (25, 1.5), (30, 2)):
        assert text.count(f"[{at_s:7.2f} s] gearbox1: crack ") == 1 and f"{depth:g} mm at 50 deg" in text
    assert re.findall(r"severity (\d) reached", text) == ["2", "3"]
    assert "STALE" not in text and "WARN: warn" not in text and "ERROR: error" not in text
    assert story.gearboxes["gearbox1"].samples == 1280 * 700


def test_private_network_by_default_overridable():
    assert network_settings(None, {}) == {"ROS_DOMAIN_ID": str(DEFAULT_DOMAIN_ID),
                                          "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert network_settings(None, {"ROS_DOMAIN_ID": "7"})["ROS_DOMAIN_ID"] == "7"
    assert network_settings(3, {"ROS_DOMAIN_ID": "7"})["ROS_DOMAIN_ID"] == "3"
    assert network_settings(None, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
                            )["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    for domain, environ, name in ((300, {}, "--domain-id"), (None, {"ROS_DOMAIN_ID": "x"}, "ROS_DOMAIN_ID")):
        with pytest.raises(ParameterError, match=name):
            network_settings(domain, environ)


def test_an_output_folder_that_cannot_be_made_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = subprocess.run([sys.executable, "-m", "gear_monitor.cli.main", "demo", "-o",
                             str(blocker / "x.mcap")], capture_output=True, text=True,
                            env=ros_environment(), timeout=60)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "--out" in result.stderr, result.stderr


def recorded(path):
    """From the recording: samples and blocks of /gearbox1, its first block's ``sample_index``,
    and the alarm transitions' times in stream time (``transition_time_s`` minus the ROS time
    of sample 0, a block's stamp minus its ``time_s``)."""
    with AnyReader([path]) as reader:
        blocks = [c for c in reader.connections if c.topic == "/gearbox1/vibration/block"]
        samples = count = 0
        origin_s = first_index = None
        for connection, _, raw in reader.messages(connections=blocks):
            block = msg_to_block(reader.deserialize(raw, connection.msgtype))
            if origin_s is None:
                origin_s = block.stamp_ns / 1e9 - float(block.column("time_s")[0])
                first_index = int(block.column("sample_index")[0])
            samples += block.n_samples
            count += 1
        alarms = [c for c in reader.connections if c.topic == "/gearbox1/monitor/alarm"]
        times = []
        for connection, _, raw in reader.messages(connections=alarms):
            status = reader.deserialize(raw, connection.msgtype).status[0]
            values = {kv.key: kv.value for kv in status.values}
            if values["state"] in ("warn", "error"):
                times.append(float(values["transition_time_s"]) - origin_s)
        return samples, count, first_index, times, origin_s


def report_origin_s(json_text):
    return json.loads(json_text)["start_stamp_ns"] / 1e9


@pytest.mark.ros
def test_demo_story_end_to_end(tmp_path):
    # 6 s of learning (240 revolutions), so that the monitor's 1 Hz statuses tell its progress
    # even on a busy machine, and the crack 3.75 s after it.
    quick = ["--baseline-revolutions", "240", "--crack-onset-s", "10", "--crack-step-s", "2",
             "--dashboard-port", "0"]                      # a free port (see test_demo.QUICK)
    result = subprocess.run([sys.executable, "-m", "gear_monitor.cli.main", "demo", *quick,
                             "--duration-s", "18"], capture_output=True, text=True,
                            env=ros_environment(), cwd=tmp_path, timeout=240)
    out = result.stdout
    assert result.returncode == 0, result.stderr
    # The file lands where documented, with the nodes' log beside it.
    files = sorted((tmp_path / DEFAULT_FOLDER).iterdir())
    assert [f.suffix for f in files] == [".log", ".mcap"], files
    log, mcap = files
    assert re.fullmatch(r"demo_\d{8}T\d{6}Z", mcap.stem)
    assert f"file written: {DEFAULT_FOLDER / mcap.name} ({mcap.stat().st_size / 1e6:.1f} MB)" in out
    assert f"log of the nodes: {DEFAULT_FOLDER / log.name}" in out
    assert "subscribed to" in log.read_text()                # ROS log lines: in the log...
    terminal = out + result.stderr                           # ...not on the terminal
    assert not re.search(r"\[(INFO|WARN|ERROR)\]", terminal) and "subscribed to" not in terminal
    assert "WARN: warn" not in terminal and "ERROR: error" not in terminal and "STALE" not in terminal
    assert f"ROS_DOMAIN_ID={ros_environment()['ROS_DOMAIN_ID']}, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST" in out
    events = re.findall(r"^\[\s*([\d.]+) s\] (\S+): (.*)$", out, re.M)
    assert len(events) == len(set(events)), "an event told twice"
    assert "learning the baseline" in out          # 1 Hz statuses
    # Crack steps at their scheduled stream times; alarm lines in the recording's time base.
    for at_s, depth in ((10, 0.5), (12, 1), (14, 1.5), (16, 2)):
        assert f"[{at_s:7.2f} s] gearbox1: crack " in out and f"{depth:g} mm at 50 deg" in out
    alarms = [float(t) for t, _, text in events if text.startswith(("ERROR", "WARN"))]
    samples, blocks, first_index, recorded_alarms, origin_s = recorded(mcap)
    # The alarm lines are the recorded transitions in the stream's time (even when the recorder
    # missed the first blocks: first_index > 0), the time base analyze reports.
    assert alarms and alarms == pytest.approx(recorded_alarms, abs=0.01), (alarms, recorded_alarms)
    analysis = subprocess.run([sys.executable, "-m", "gear_monitor.cli.main", "analyze", str(mcap),
                               "--baseline-revolutions", "240", "--json"], capture_output=True,
                              text=True, timeout=120)
    assert report_origin_s(analysis.stdout) == pytest.approx(origin_s, abs=1e-6), first_index
    # The summary's counts are the recording's.
    published, in_file, in_blocks, lost = map(int, re.search(
        r"gearbox1: (\d+) samples published .*?, (\d+) recorded in (\d+) blocks, lost (\d+)", out).groups())
    assert (in_file, in_blocks) == (samples, blocks)
    assert lost == max(published - samples, 0) and published >= samples > 10 * 25600
