"""Issue 12: every input bounded, no file lost, no silent blindness, one line per error.

Each test reproduces one finding of the probe and fails on the code before its fix. The command
lines run in-process (``main([...])`` returns the exit status) unless a test needs a process of
its own (a resource limit, a ROS node).
"""

from __future__ import annotations

import json
import math
import os
import resource
import signal
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
from ros_harness import ros_environment

from gear_monitor.cli.main import main as monitor_main
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.detector import (
    SAMPLE_MAGNITUDE_LIMIT,
    CrackDetector,
    DetectorConfig,
    DetectorEventKind,
)
from gear_monitor.detection.pipeline import monitor_state
from gear_vibration_sim.bag.writer import BagWriter
from gear_vibration_sim.cli.main import main as sim_main
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.channels import CHANNEL_INDEX
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import MIN_SPEED_RPM

#: A detector that learns in a few revolutions: window 2, hop 1, the least baseline (N + 9 H).
QUICK = DetectorConfig(window_revolutions=2, hop_revolutions=1, baseline_revolutions=11,
                       settle_revolutions=0)
QUICK_OPTIONS = ["--window-revolutions", "2", "--hop-revolutions", "1",
                 "--baseline-revolutions", "11", "--settle-revolutions", "0",
                 "--speed-rpm", "2400", "--torque-Nm", "0.62"]
POINT = OperatingPoint(2400.0, 0.62)
CHANNEL = QUICK.channel


def one_error_line(capsys, *needles: str) -> str:
    """The only stderr line; it names every needle and is no traceback."""
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def engine_blocks():
    """Two seconds of the default simulator output in 50 ms blocks (80 revolutions)."""
    engine = StreamingEngine(load_gear_pair(), seed=4)
    return [engine.advance(round(0.05 * engine.sample_rate)) for _ in range(40)]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A small real recording of the simulator (1.5 s) written by ``gear-sim simulate``."""
    path = tmp_path_factory.mktemp("hardening") / "small.mcap"
    assert sim_main(["simulate", "--duration-s", "1.5", "--out", str(path)]) == 0
    return path


# -- item 1: no file lost -----------------------------------------------------------------------

def test_tvms_csv_refuses_to_replace_a_file_without_overwrite(tmp_path, capsys):
    csv = tmp_path / "tvms.csv"
    csv.write_text("precious\n")
    assert sim_main(["tvms", "--csv", str(csv)]) == 2
    one_error_line(capsys, "--csv", str(csv), "--overwrite")
    assert csv.read_text() == "precious\n"
    assert sim_main(["tvms", "--csv", str(csv), "--overwrite"]) == 0
    assert csv.read_text().startswith("pinion_angle_rad")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tvms.csv"]  # no temporary left


@pytest.mark.parametrize("target", ["missing_folder", "folder"])
def test_tvms_csv_bad_path_is_one_line(tmp_path, capsys, target):
    path = tmp_path / "nowhere" / "x.csv" if target == "missing_folder" else tmp_path
    assert sim_main(["tvms", "--csv", str(path)]) == 2
    one_error_line(capsys, "--csv", str(path))


@pytest.mark.parametrize("target", ["missing_folder", "folder"])
def test_baseline_bad_out_is_one_line_before_any_work(tmp_path, capsys, recording, target):
    path = tmp_path / "nowhere" / "x.npz" if target == "missing_folder" else tmp_path
    assert monitor_main(["baseline", str(recording), "--out", str(path), *QUICK_OPTIONS]) == 2
    one_error_line(capsys, "--out", str(path))


def _limited_file_size(limit_bytes: int):
    def apply():
        # Writing past RLIMIT_FSIZE fails with EFBIG (SIGXFSZ ignored), as a full disk fails
        # with ENOSPC: through the same OSError path, without mounting a small file system.
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return apply


def _command(command: str, recording: Path, out: Path) -> list[str]:
    if command == "simulate":
        return [sys.executable, "-m", "gear_vibration_sim.cli.main", "simulate",
                "--duration-s", "0.5", "--out", str(out)]
    return [sys.executable, "-m", "gear_monitor.cli.main", "baseline", str(recording),
            "--out", str(out), *QUICK_OPTIONS]


@pytest.mark.parametrize("command", ["simulate", "baseline"])
def test_a_full_disk_gives_one_line_and_no_partial_file(tmp_path, recording, command):
    output = tmp_path / "output"
    output.mkdir()
    out = output / ("run.mcap" if command == "simulate" else "base.npz")
    # Once with room, so that numba's kernels are compiled and cached: the full disk then meets
    # the output itself.
    warm = subprocess.run(_command(command, recording, tmp_path / out.name), capture_output=True,
                          text=True, timeout=300, env=ros_environment())
    assert warm.returncode == 0, warm.stderr
    result = subprocess.run(_command(command, recording, out), capture_output=True, text=True,
                            timeout=300, preexec_fn=_limited_file_size(2_000), env=ros_environment())
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "--out" in lines[0] and "cannot write" in lines[0], lines[0]
    assert list(output.iterdir()) == []


@pytest.mark.parametrize("command", ["simulate", "baseline"])
def test_a_full_disk_before_the_kernels_are_cached_gives_one_line(tmp_path, recording, command):
    """A fresh install on a full disk: numba compiles a kernel and cannot save it (an empty
    ``NUMBA_CACHE_DIR`` here). One line, no traceback, no output."""
    cache = tmp_path / "numba_cache"
    cache.mkdir()
    output = tmp_path / "output"
    output.mkdir()
    out = output / ("run.mcap" if command == "simulate" else "base.npz")
    result = subprocess.run(_command(command, recording, out), capture_output=True, text=True,
                            timeout=600, preexec_fn=_limited_file_size(2_000),
                            env={**ros_environment(), "NUMBA_CACHE_DIR": str(cache)})
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "cannot write" in lines[0] and "disk is full" in lines[0], lines[0]
    assert list(output.iterdir()) == []


def test_simulate_out_is_replaced_only_when_complete(tmp_path, capsys):
    out = tmp_path / "run.mcap"
    out.write_bytes(b"old")
    assert sim_main(["simulate", "--duration-s", "0.05", "--out", str(out)]) == 2
    one_error_line(capsys, "--out", "--overwrite")
    assert out.read_bytes() == b"old"
    assert sim_main(["simulate", "--duration-s", "0.05", "--out", str(out), "--overwrite"]) == 0
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert oct(out.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mcap"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# -- item 2: bounded before allocation ----------------------------------------------------------

@pytest.mark.parametrize("args, needle", [
    (["--speed-rpm", "1"], "speed_rpm = 1.0"),
    (["--speed-rpm", "0.3"], "speed_rpm = 0.3"),
    (["--speed-rpm", "1e-9"], "speed_rpm = 1e-09"),
    (["--sample-rate-hz", "0.001"], "sample_rate_hz = 0.001"),
    (["--sample-rate-hz", "200000"], "sample_rate_hz = 200000.0"),
    (["--duration-s", "3601"], "duration_s = 3601.0"),
    (["--duration-s", "200", "--plot", "never_written.png"], "duration_s = 200.0"),
])
def test_simulate_refuses_sizes_that_exhaust_memory(capsys, tmp_path, monkeypatch, args, needle):
    """A plot keeps every sample, so its runs are bounded by the samples held (4e6: 156 s at
    the default rate); a run without keeps none and is bounded by its duration alone."""
    monkeypatch.chdir(tmp_path)
    assert sim_main(["simulate", *args]) == 2
    one_error_line(capsys, needle, "allowed")
    assert list(tmp_path.iterdir()) == []


def test_a_run_that_keeps_no_samples_holds_no_memory_per_sample():
    """Four simulated minutes without a plot (past the 156 s a run that keeps its samples may
    have) take about the memory of twenty seconds: keeping the samples of the other 220 s would
    add 1.1 GB (maximum resident set size, read by each process itself; compared with a short
    run, as the start-up's share varies with the machine's page handling)."""
    def peak_mb(duration_s: float) -> int:
        code = ("import resource; from gear_vibration_sim.cli.main import main;"
                f"assert main(['simulate', '--duration-s', '{duration_s}']) == 0;"
                "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)")
        result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                timeout=600)
        assert result.returncode == 0, result.stderr
        return int(result.stdout.split()[-1])

    assert peak_mb(240.0) - peak_mb(20.0) < 500


def test_the_slowest_allowed_speed_starts_within_bounded_memory():
    """MIN_SPEED_RPM itself runs, in far less than the 3.8 GB that 1 rpm took."""
    code = ("from gear_vibration_sim.numerics.engine import StreamingEngine;"
            "from gear_vibration_sim.model.params import load_gear_pair;"
            f"e = StreamingEngine(load_gear_pair(), speed_rpm={MIN_SPEED_RPM!r});"
            "print(len(e.advance(100)))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=300, preexec_fn=_limit_memory(3 << 30))
    assert result.returncode == 0 and result.stdout.strip() == "100", result.stderr


def _limit_memory(limit_bytes: int):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))
    return apply


def test_sim_node_refuses_a_tiny_speed_with_one_line():
    result = subprocess.run([sys.executable, "-m", "gear_vibration_sim.cli.main", "run",
                             "--ros-args", "-p", "speed_rpm:=1e-9"], capture_output=True,
                            text=True, timeout=120, env=ros_environment())
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "speed_rpm" in lines[0] and "Traceback" not in result.stderr


# -- item 3: bad data is never read as health ---------------------------------------------------

def _feed(detector, blocks, corrupt=None):
    events, results = [], []
    for i, block in enumerate(blocks):
        columns = block.columns.copy()
        if corrupt is not None:
            corrupt(i, columns)
        output = detector.feed(columns[:, CHANNEL_INDEX["time_s"]],
                               columns[:, CHANNEL_INDEX["pinion_angle_rad"]],
                               columns[:, CHANNEL_INDEX[CHANNEL]], operating_point=POINT,
                               sample_index=columns[:, CHANNEL_INDEX["sample_index"]])
        events += output.events
        results += output.results
    return events, results


@pytest.mark.parametrize("column, value", [(CHANNEL, math.nan), ("pinion_angle_rad", math.nan),
                                           (CHANNEL, math.inf), (CHANNEL, 1e300)])
def test_bad_data_is_reported_and_not_judged(engine_blocks, column, value):
    detector = CrackDetector(QUICK)

    def corrupt(i, columns):
        if i >= 20:                                    # the second half, every sample
            columns[:, CHANNEL_INDEX[column]] = value

    with warnings.catch_warnings():
        warnings.simplefilter("error")                 # no overflow warnings either
        events, results = _feed(detector, engine_blocks, corrupt)
    bad = [e for e in events if getattr(e, "kind", None) is DetectorEventKind.BAD_DATA]
    assert len(bad) == 1, events                       # once per run of bad data
    assert bad[0].time_s <= engine_blocks[20].columns[0, CHANNEL_INDEX["time_s"]]
    assert detector.bad_samples == 20 * len(engine_blocks[0]) == detector.bad_samples_total
    assert monitor_state(detector) == "bad_data"
    assert results and all(r.end_time_s < engine_blocks[20].columns[0, CHANNEL_INDEX["time_s"]]
                           for r in results)
    assert all(math.isfinite(r.score) for r in results)


def test_one_huge_sample_gives_finite_scores_and_data_good_again(engine_blocks):
    detector = CrackDetector(QUICK)

    def corrupt(i, columns):
        if i == 20:
            columns[7, CHANNEL_INDEX[CHANNEL]] = 1e300

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        events, results = _feed(detector, engine_blocks, corrupt)
    assert [e.kind for e in events if getattr(e, "kind", None) is DetectorEventKind.BAD_DATA] \
        == [DetectorEventKind.BAD_DATA]
    assert detector.bad_samples_total == 1
    assert detector.bad_samples == 0 and monitor_state(detector) == "ok"  # windows after it
    assert all(math.isfinite(r.score) for r in results)
    assert SAMPLE_MAGNITUDE_LIMIT < 1e300


def _nan_recording(path: Path, blocks, from_block: int) -> None:
    from sensor_msgs.msg import PointCloud2

    from gear_vibration_sim.messages.block_msg import block_to_msg
    with BagWriter(path) as bag:
        bag.add_topic("/vibration/block", PointCloud2)
        for i, block in enumerate(blocks):
            columns = block.columns.copy()
            if i >= from_block:
                columns[:, CHANNEL_INDEX[CHANNEL]] = math.nan
            stamp = round(columns[0, CHANNEL_INDEX["time_s"]] * 1e9)
            bag.write("/vibration/block", block_to_msg(columns, stamp, "gearbox"), stamp)


def test_analyze_reports_bad_data_as_an_event_and_final_state(tmp_path, capsys, engine_blocks):
    path = tmp_path / "nan.mcap"
    _nan_recording(path, engine_blocks, from_block=20)
    assert monitor_main(["analyze", str(path), *QUICK_OPTIONS, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [e["kind"] for e in report["events"]].count("bad_data") == 1
    assert report["summary"]["final_level"] == "bad_data"
    assert report["summary"]["bad_samples"] == 20 * len(engine_blocks[0])
    assert monitor_main(["analyze", str(path), *QUICK_OPTIONS]) == 0
    text = capsys.readouterr().out
    assert "bad data:" in text and "final level: bad_data" in text


# -- item 4: one line instead of a traceback ----------------------------------------------------

@pytest.mark.parametrize("payload", [b"\x00\x01\x00\x00" + b"\xff" * 40,      # big-endian: rclpy
                                     b"\x00\x01\x00\x00",
                                     b"\x00\x00\x00\x00\x01\x00\x00\x00" + b"\xff" * 40])
def test_analyze_on_garbage_cdr_is_one_line_naming_the_message(tmp_path, capsys, payload):
    from sensor_msgs.msg import PointCloud2
    path = tmp_path / "garbage.mcap"
    with BagWriter(path) as bag:
        bag.add_topic("/vibration/block", PointCloud2)
        bag.write("/vibration/block", payload, 1)
    assert monitor_main(["analyze", str(path), *QUICK_OPTIONS]) == 2
    one_error_line(capsys, str(path), "message 1 on /vibration/block")


@pytest.mark.parametrize("value", ["-inf", "-nan", "-1e-3", "-.5"])
def test_negative_number_like_values_reach_the_range_check(capsys, value):
    assert sim_main(["simulate", "--crack-depth-mm", value]) == 2
    line = one_error_line(capsys, "crack_depth_mm")
    assert "expected one argument" not in line


def test_a_wrong_type_is_one_line_with_the_help_hint(capsys):
    with pytest.raises(SystemExit) as exited:              # argparse exits itself
        sim_main(["simulate", "--speed-rpm", "fast"])
    assert exited.value.code == 2
    one_error_line(capsys, "--speed-rpm", "'fast'", "gear-sim simulate --help")


# -- item 5: FIFOs, wording ---------------------------------------------------------------------

@pytest.mark.parametrize("command", ["info", "analyze"])
def test_a_fifo_is_refused_at_once(tmp_path, capsys, command):
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    assert monitor_main([command, str(fifo)] + (QUICK_OPTIONS if command == "analyze" else [])) == 2
    one_error_line(capsys, str(fifo), "not a regular file")


def test_a_fifo_as_baseline_file_is_refused_at_once(tmp_path, capsys, recording):
    fifo = tmp_path / "pipe.npz"
    os.mkfifo(fifo)
    assert monitor_main(["analyze", str(recording), "--baseline", str(fifo), *QUICK_OPTIONS]) == 2
    one_error_line(capsys, str(fifo), "not a regular file")


def test_truncated_file_advice_speaks_the_command_line(tmp_path, capsys, recording):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[:recording.stat().st_size // 2])
    assert monitor_main(["info", str(cut)]) == 2
    line = one_error_line(capsys, "--recover")
    assert "recover=True" not in line
    header_only = tmp_path / "header.mcap"
    header_only.write_bytes(recording.read_bytes()[:12])
    assert monitor_main(["info", str(header_only)]) == 2
    line = one_error_line(capsys, "nothing to recover")
    assert "--recover" not in line


def test_the_library_advice_keeps_the_api_words(tmp_path, recording):
    from gear_vibration_sim.bag.errors import BagTruncatedError
    from gear_vibration_sim.bag.reader import BagReader
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recording.read_bytes()[:recording.stat().st_size // 2])
    with pytest.raises(BagTruncatedError, match="recover=True") as caught:
        BagReader(cut)
    assert caught.value.recoverable_messages > 0
    assert "--recover" in str(caught.value.on_command_line())


# -- items 1 and 6: recorder and player parameters and defaults ---------------------------------

_NODE_SCRIPT = r"""
import json, sys
import rclpy
from rclpy.parameter import Parameter
rclpy.init()
from gear_monitor.nodes.recorder import RecorderNode
from gear_monitor.nodes.player import PlayerNode
out, recording = sys.argv[1], sys.argv[2]
node = RecorderNode(parameter_overrides=[Parameter("output", value=out)])
results = {name: node.set_parameters([Parameter(name, value=value)])[0].successful
           for name, value in (("output", out + ".other"), ("overwrite", True),
                               ("max_bytes", 5), ("max_duration_s", 3.0), ("topics", ["/x"]))}
wants = {topic: node._wants(topic) for topic in ("/rosout", "/parameter_events", "/diagnostics",
                                                  "/gearbox/vibration/block")}
node.close()
node.destroy_node()
player = PlayerNode(parameter_overrides=[Parameter("files", value=[recording])])
selected = player._selected
player.close()
player.destroy_node()
explicit = PlayerNode(parameter_overrides=[Parameter("files", value=[recording]),
                                           Parameter("topics", value=["/rosout"])])
explicit_selected = explicit._selected
explicit.close()
rclpy.shutdown()
print(json.dumps({"set": results, "wants": wants, "played": selected,
                  "explicit": explicit_selected}))
"""


def test_recorder_parameters_are_read_only_and_control_topics_are_left_out(tmp_path):
    from rcl_interfaces.msg import Log
    from sensor_msgs.msg import PointCloud2
    recording = tmp_path / "with_rosout.mcap"
    with BagWriter(recording) as bag:
        bag.add_topic("/rosout", Log)
        bag.add_topic("/gearbox/vibration/block", PointCloud2)
        bag.write("/rosout", Log(msg="hello"), 1)
        bag.write("/gearbox/vibration/block", PointCloud2(), 2)
    result = subprocess.run([sys.executable, "-c", _NODE_SCRIPT, str(tmp_path / "rec.mcap"),
                             str(recording)], capture_output=True, text=True, timeout=120,
                            env=ros_environment())
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert report["set"] == dict.fromkeys(report["set"], False)
    assert report["wants"] == {"/rosout": False, "/parameter_events": False,
                               "/diagnostics": True, "/gearbox/vibration/block": True}
    assert report["played"] == ["/gearbox/vibration/block"]
    assert report["explicit"] == ["/rosout"]
    assert not (tmp_path / "rec.mcap.other").exists()


# -- item 3, live: the monitor node's /diagnostics ----------------------------------------------

def test_live_monitor_reports_bad_data_as_warn_on_diagnostics(tmp_path, engine_blocks):
    """A recording whose channel turns NaN after 1 s, replayed into a real monitor process."""
    from ros_harness import RosProcess, TopicRecorder
    from sensor_msgs.msg import PointCloud2

    from gear_vibration_sim.messages.block_msg import block_to_msg
    path = tmp_path / "nan_live.mcap"
    with BagWriter(path) as bag:
        bag.add_topic("/gb_bad/vibration/block", PointCloud2)
        for i, block in enumerate(engine_blocks):
            columns = block.columns.copy()
            if i >= 20:
                columns[:, CHANNEL_INDEX[CHANNEL]] = math.nan
            stamp = 10**9 + round(columns[0, CHANNEL_INDEX["time_s"]] * 1e9)
            bag.write("/gb_bad/vibration/block", block_to_msg(columns, stamp, "gb_bad"), stamp)
    parameters = [f"{name}:={value}" for name, value in (
        ("window_revolutions", 2), ("hop_revolutions", 1), ("baseline_revolutions", 11),
        ("settle_revolutions", 0), ("speed_rpm", 2400.0), ("torque_Nm", 0.62),
        ("stale_timeout_s", 30.0))]
    with TopicRecorder({"/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}) as diagnostics, \
            RosProcess.python_module("gear_monitor.nodes.monitor_node", [
                "--ros-args", "-r", "__ns:=/gb_bad",
                *[item for p in parameters for item in ("-p", p)]]):
        with RosProcess.python_module("gear_monitor.cli.main", [
                "replay", str(path), "--wait-for-subscribers", "1", "--delay", "0.5"]) as player:
            def bad(received):
                return [s for m in received for s in m.msg.status
                        if s.name == "gear_monitor: gb_bad"
                        and {kv.key: kv.value for kv in s.values}.get("state") == "bad_data"]
            statuses = bad(diagnostics.wait_until("/diagnostics", bad, 60.0))
            assert player.process.wait(60) == 0
    status = statuses[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == b"\x01" and status.message.startswith("bad_data:"), status
    assert int(values["bad_samples"]) > 0
