"""Offline crack analysis of MCAP recordings (gear-monitor analyze / baseline).

Recordings are written here as the simulator node publishes (``McapRunWriter``): a healthy run
(seed 1) for the baseline, and a run (seed 2, gearbox ``gb_offline`` in ``/gb_offline``) healthy
for 4 s and then with a 1.5 mm crack. Window 10, hop 5 revolutions (0.25 s, 0.125 s).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2

from gear_monitor.cli.main import main
from gear_monitor.detection.alarms import AlarmLevel
from gear_monitor.detection.baseline import Baseline
from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.pipeline import StreamMonitor
from gear_monitor.messages.status import reported_operating_point
from gear_monitor.offline.analysis import RecordingError, analyze_recording, find_block_topic, learn_baseline
from gear_vibration_sim.bag.indexed import recorded_messages
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.bag.writer import BagWriter
from gear_vibration_sim.messages.block_cdr import decode_block
from gear_vibration_sim.messages.block_msg import block_to_msg, msg_to_block
from gear_vibration_sim.messages.diagnostics import diagnostics_message
from gear_vibration_sim.messages.run_writer import McapRunWriter, write_mcap
from gear_vibration_sim.messages.topics import SENSOR_TOPIC, MessageBuilder
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    samples_per_block,
)

CONFIG = DetectorConfig(window_revolutions=10, hop_revolutions=5)
WINDOW = ["--window-revolutions", "10", "--hop-revolutions", "5"]
REVOLUTION_S = 0.025
HOP_S = 5 * REVOLUTION_S
ONSET_S = 4.0
BLOCKS = "/gb_offline/vibration/block"
SENSORS = "/gb_offline/vibration/sensors"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Healthy and cracked recordings and the baseline file learned from the healthy one."""
    directory = tmp_path_factory.mktemp("analysis")
    pair = load_gear_pair()
    healthy = directory / "healthy.mcap"
    seconds = (CONFIG.settle_revolutions + CONFIG.baseline_revolutions + 2) * REVOLUTION_S
    write_mcap(StreamingEngine(pair, seed=1), round(seconds * DEFAULT_SAMPLE_RATE_HZ), healthy)
    cracked = directory / "cracked.mcap"
    engine = StreamingEngine(pair, seed=2)
    with McapRunWriter(cracked, engine, frame_id="gb_offline", namespace="/gb_offline") as writer:
        for i in range(120):                                  # 6 s of 50 ms blocks
            if i == round(ONSET_S / 0.05):
                engine.set_crack(RootCrack.from_mm_deg(1.5, 50.0))
            writer.write_block(engine.advance(round(0.05 * engine.sample_rate)))
    baseline = directory / "baseline.npz"
    assert main(["baseline", str(healthy), "--out", str(baseline), *WINDOW]) == 0
    return dict(directory=directory, healthy=healthy, cracked=cracked, baseline=baseline)


def test_the_sensor_stream_and_the_block_stream_give_the_same_verdicts(files):
    baseline = Baseline.load(files["baseline"])
    from_sensors = analyze_recording(files["cracked"], CONFIG, baseline=baseline)
    from_blocks = analyze_recording(files["cracked"], CONFIG, baseline=baseline, topic=BLOCKS)
    assert (from_sensors.topic, from_blocks.topic) == (SENSORS, BLOCKS)
    assert from_sensors.windows == from_blocks.windows and from_sensors.windows
    assert from_sensors.transitions == from_blocks.transitions


def test_analysis_of_a_cracked_recording_raises_error_right_after_the_onset(files):
    baseline = Baseline.load(files["baseline"])
    analysis = analyze_recording(files["cracked"], CONFIG, baseline=baseline)
    assert analysis.topic == SENSORS and analysis.gearbox == "gb_offline"
    assert analysis.blocks == 120 and analysis.samples == round(6 * DEFAULT_SAMPLE_RATE_HZ)
    transitions = analysis.transitions
    assert [(t.previous, t.level) for t in transitions] == [(AlarmLevel.OK, AlarmLevel.ERROR)]
    delay_s = analysis.relative_s(transitions[0].time_s) - ONSET_S
    # Window ends fall on samples: half a sample absorbs the round-off of their seconds.
    assert 0.0 < delay_s <= 2 * HOP_S + REVOLUTION_S + 0.5 / DEFAULT_SAMPLE_RATE_HZ
    healthy = [w for w in analysis.windows if analysis.relative_s(w.end_time_s) < ONSET_S]
    assert len(healthy) >= 25 and all(w.level is AlarmLevel.OK for w in healthy)


def test_cli_json_lists_every_window_and_transition_and_plot_is_written(files):
    plot = files["directory"] / "cracked.png"
    completed = subprocess.run(
        [sys.executable, "-m", "gear_monitor.cli.main", "analyze", str(files["cracked"]),
         "--baseline", str(files["baseline"]), "--json", "--plot", str(plot)],
        capture_output=True, text=True, timeout=120)
    assert completed.returncode == 0, completed.stderr
    report = json.loads(completed.stdout)
    assert report["topic"] == SENSORS and report["gearbox"] == "gb_offline"
    assert report["baseline"]["source"] == str(files["baseline"])
    assert report["config"]["window_revolutions"] == 10     # taken from the baseline file
    windows = report["windows"]
    assert len(windows) == report["summary"]["windows"] > 40
    first = windows[0]
    assert set(first) == {"start_time_s", "end_time_s", "speed_rpm", "level", "severity",
                          "score", "fired", "indicators", "z_scores"}
    assert set(first["indicators"]) == set(first["z_scores"]) == {
        "max_value", "min_value", "peak", "rms", "variance", "kurtosis", "crest_factor", "fm4",
        "na4"}
    ends = [w["end_time_s"] for w in windows]
    assert ends == sorted(ends) and np.allclose(np.diff(ends), HOP_S)
    [transition] = report["transitions"]
    assert transition["previous"] == "ok" and transition["level"] == "error"
    assert ONSET_S < transition["time_s"] <= ONSET_S + 2 * HOP_S + REVOLUTION_S
    assert report["summary"]["first_alarm_time_s"] == transition["time_s"]
    assert report["summary"]["highest_level"] == "error"
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plot.stat().st_size > 10_000


def test_baseline_from_a_healthy_mcap_equals_the_saved_one(files, capsys):
    learned = learn_baseline(files["healthy"], CONFIG)
    saved = Baseline.load(files["baseline"])
    assert np.array_equal(learned.average, saved.average)
    assert learned.revolution_count == CONFIG.baseline_revolutions
    assert main(["analyze", str(files["cracked"]), "--baseline", str(files["healthy"]), *WINDOW,
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["baseline"]["source"] == f"learned from {files['healthy']}"
    assert [t["level"] for t in report["transitions"]] == ["error"]


def test_offline_batches_give_the_verdicts_of_the_live_block_by_block_stream(files):
    """analyze feeds half-second batches; the node feeds each block as it arrives."""
    baseline = Baseline.load(files["baseline"])
    offline = analyze_recording(files["cracked"], CONFIG, baseline=baseline)
    live = StreamMonitor(CONFIG, baseline)
    results = []
    for topic, payload in recorded_messages(files["cracked"], [BLOCKS, "/diagnostics"]):
        if topic == BLOCKS:
            results += live.on_block(decode_block(payload)).results
            continue
        reported = reported_operating_point(deserialize_message(payload, DiagnosticArray),
                                            "gb_offline")
        if reported is not None:
            results += live.on_reported_operating_point(reported).results
    assert [r.end_time_s for r in results] == [w.end_time_s for w in offline.windows]
    assert np.allclose([r.score for r in results], [w.score for w in offline.windows],
                       rtol=1e-9)
    assert [r.level for r in results] == [w.level for w in offline.windows]


def test_indexed_reading_yields_what_the_plain_reader_yields(files):
    topics = [BLOCKS, "/diagnostics"]
    fast = list(recorded_messages(files["cracked"], topics))
    with BagReader(files["cracked"]) as reader:
        plain = [(m.topic, m.message) for m in reader.messages(topics, deserialize=False)]
    assert [topic for topic, _ in fast] == [topic for topic, _ in plain]
    assert all(a == b for (_, a), (_, b) in zip(fast, plain))
    assert sum(topic == "/diagnostics" for topic, _ in fast) == 6     # one per second


@pytest.mark.parametrize("frame_id", ["", "g", "gb", "gbx", "gearbox_12345"])
def test_fast_block_decoding_equals_rclpys(frame_id):
    """CDR alignment after strings of every length modulo 4."""
    columns = np.random.default_rng(0).standard_normal((7, 3))
    payload = serialize_message(block_to_msg(columns, 1_234_567_890_123, frame_id,
                                             channel_names=["a_m", "b_N", "c_s"]))
    fast = decode_block(payload)
    reference = msg_to_block(deserialize_message(payload, PointCloud2))
    assert fast.channel_names == reference.channel_names == ("a_m", "b_N", "c_s")
    assert fast.frame_id == reference.frame_id == frame_id
    assert fast.stamp_ns == reference.stamp_ns == 1_234_567_890_123
    assert np.array_equal(fast.samples, columns)


def test_truncated_recording_needs_recover_and_is_then_read_without_the_index(files, capsys):
    truncated = files["directory"] / "truncated.mcap"
    truncated.write_bytes(files["cracked"].read_bytes()[:8_000_000])
    assert main(["analyze", str(truncated), "--baseline", str(files["baseline"])]) == 2
    assert "recover" in capsys.readouterr().err
    assert main(["analyze", str(truncated), "--baseline", str(files["baseline"]), "--recover",
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert 0 < report["blocks"] < 120 and report["windows"]


def test_operating_point_from_the_command_line_when_none_was_recorded(files, capsys):
    bare = files["directory"] / "bare.mcap"
    engine = StreamingEngine(load_gear_pair(), seed=3)
    with BagWriter(bare) as bag:
        bag.add_topic("/vibration/block", PointCloud2)
        for i in range(40):
            block = engine.advance(samples_per_block(engine.sample_rate))
            stamp_ns = round(i * DEFAULT_BLOCK_DURATION_S * 10**9)
            bag.write("/vibration/block", block_to_msg(block.columns, stamp_ns, "gearbox"), stamp_ns)
    assert main(["analyze", str(bare), "--baseline", str(files["baseline"])]) == 2
    assert "speed" in capsys.readouterr().err
    assert main(["analyze", str(bare), "--baseline", str(files["baseline"]),
                 "--speed-rpm", f"{DEFAULT_SPEED_RPM:g}", "--torque-Nm", f"{DEFAULT_TORQUE_NM:g}", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["windows"] and report["summary"]["highest_level"] == "ok"


def _only_diagnostics(path):
    with BagWriter(path) as bag:
        bag.add_topic("/diagnostics", DiagnosticArray)
        bag.write("/diagnostics",
                  diagnostics_message(0, "gearbox", DiagnosticStatus.OK, "status", {}), 0)


def _only_sensors(path):
    """A recording of 0.2 s of one gearbox's sensor stream and nothing else."""
    engine = StreamingEngine(load_gear_pair(), seed=3)
    builder = MessageBuilder.for_engine(engine, "gb_offline", 0)
    with BagWriter(path) as bag:
        bag.add_topic(SENSORS, PointCloud2)
        for _ in range(4):
            for topic, data, stamp_ns in builder.build(engine.advance(1280), state=False, levels=False):
                if topic == SENSOR_TOPIC:
                    bag.write(SENSORS, data, stamp_ns)


@pytest.mark.parametrize("case, words", [
    ("missing", ["does not exist"]),
    ("not_mcap", ["not an MCAP file"]),
    ("no_block_topic", ["no vibration/sensors or vibration/block topic", "/diagnostics"]),
    ("mismatched_baseline", ["window_revolutions", "20", "10"]),
    ("corrupt_baseline", ["baseline file", "not a readable"]),
    ("short_for_baseline", ["too short for a baseline"]),
    ("existing_output", ["--out", "--overwrite"]),
])
def test_bad_inputs_exit_with_a_clear_message(files, tmp_path, capsys, case, words):
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording")
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"PK\x03\x04 truncated")
    short = tmp_path / "short.mcap"
    commands = {
        "missing": ["analyze", str(tmp_path / "absent.mcap")],
        "not_mcap": ["analyze", str(text)],
        "no_block_topic": ["analyze", str(tmp_path / "diagnostics_only.mcap")],
        "mismatched_baseline": ["analyze", str(files["cracked"]), "--baseline",
                                str(files["baseline"]), "--window-revolutions", "20"],
        "corrupt_baseline": ["analyze", str(files["cracked"]), "--baseline", str(corrupt)],
        "short_for_baseline": ["baseline", str(short), "--out", str(tmp_path / "b.npz")],
        "existing_output": ["baseline", str(files["healthy"]), "--out", str(files["baseline"])],
    }
    if case == "no_block_topic":
        _only_diagnostics(tmp_path / "diagnostics_only.mcap")
    if case == "short_for_baseline":
        write_mcap(StreamingEngine(load_gear_pair(), seed=4), round(DEFAULT_SAMPLE_RATE_HZ), short)
    assert main(commands[case]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"gear-monitor {commands[case][0]}: error: ")
    assert all(word in err for word in words), err
    assert "Traceback" not in err


def test_recording_without_blocks_or_operating_point_raises_typed_errors(files, tmp_path):
    _only_diagnostics(tmp_path / "diagnostics_only.mcap")
    with pytest.raises(RecordingError, match="no vibration/sensors or vibration/block topic"):
        analyze_recording(tmp_path / "diagnostics_only.mcap", CONFIG)
    sensors_only = tmp_path / "sensors_only.mcap"
    _only_sensors(sensors_only)
    with BagReader(sensors_only) as reader:
        assert find_block_topic(reader, channel="pinion_y_acc_m_s2") == SENSORS
        assert find_block_topic(reader) == SENSORS          # any channel: the block, else the sensors
        with pytest.raises(RecordingError, match="no vibration/block topic"):
            find_block_topic(reader, channel="mesh_force_N")    # not a sensor channel
    with pytest.raises(RecordingError, match="no topic /elsewhere/vibration/block"):
        analyze_recording(files["cracked"], CONFIG, topic="/elsewhere/vibration/block")
    with pytest.raises(RecordingError, match="no operating point for gearbox 'nobody'"):
        analyze_recording(files["cracked"], CONFIG, gearbox="nobody")


def test_fig13_command_prints_both_series_and_draws_them(tmp_path, capsys):
    plot = tmp_path / "fig13.png"
    assert main(["fig13", "--revolutions", "4", "--json", "--plot", str(plot)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["channel"] == "mesh_deflection_m" and report["grades"] == [0, 1, 2, 3, 4]
    rms = report["depth"]["rms"]
    assert rms[0] == 0.0 and all(b > a for a, b in zip(rms, rms[1:]))   # noise off: grade 0 = 0
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["fig13", "--revolutions", "0"]) == 2
    assert "--revolutions" in capsys.readouterr().err
