"""Every command explains itself (issue 17): ``info`` for a person, ``analyze`` times rounded and
its ``--topic`` advice, ``--plot`` without matplotlib in one line, saved figures named, Ctrl-C
during a node's start-up exits 0."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_harness import ros_environment

from gear_monitor.cli.main import main
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.bag.writer import BagWriter
from gear_vibration_sim.messages.run_writer import McapRunWriter
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine

#: An epoch-sized start (2026-12-16T12:00:00Z): the ROS times of a live recording, whose float
#: differences carry rounding noise.
START_NS = 1_797_422_400_000_000_000
WINDOW = ["--window-revolutions", "10", "--hop-revolutions", "5", "--baseline-revolutions", "60",
          "--settle-revolutions", "0"]


def record(path, seconds, *, namespace="/gb1", frame_id="gb1", seed=1, start_ns=START_NS):
    engine = StreamingEngine(load_gear_pair(), seed=seed)
    with McapRunWriter(path, engine, frame_id=frame_id, namespace=namespace,
                       start_stamp_ns=start_ns) as writer:
        for _ in range(round(seconds / 0.05)):
            writer.write_block(engine.advance(round(0.05 * engine.sample_rate)))
    return path


def merged(path, *sources, lead_s=0.0):
    """One file with every topic of ``sources``; with ``lead_s``, a status that long before the
    first message (as a recorder started before the simulators)."""
    with BagWriter(path) as bag:
        declared = set()
        if lead_s:
            from diagnostic_msgs.msg import DiagnosticArray
            bag.add_topic("/lead/status", DiagnosticArray)
            bag.write("/lead/status", DiagnosticArray(), START_NS - round(lead_s * 1e9))
        for source in sources:
            with BagReader(source) as reader:
                for name, topic in reader.topics.items():
                    if name not in declared:
                        bag.add_topic(name, topic.type_name)
                        declared.add(name)
                for message in reader.messages(deserialize=False):
                    bag.write(message.topic, message.message, message.log_time_ns)
    return path


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    directory = tmp_path_factory.mktemp("story")
    one = record(directory / "gb1.mcap", 3.0)
    two = record(directory / "gb2.mcap", 1.2, namespace="/gb2", frame_id="gb2", seed=2)
    return dict(one=one, fleet=merged(directory / "fleet.mcap", one, two),
                late=merged(directory / "late.mcap", one, lead_s=5.0))


def test_info_is_readable_utc_size_rates_and_why_longer(recordings, capsys):
    assert main(["info", str(recordings["late"])]) == 0
    out = capsys.readouterr().out
    size = recordings["late"].stat().st_size
    assert f"({size / 1e6:.1f} MB)" in out or f"({size} bytes)" in out
    assert re.search(r"start:\s+2026-12-16T11:59:55\.000Z", out), out
    assert re.search(r"end:\s+2026-12-16T12:00:0\d\.\d{3}Z", out), out
    assert "5.0 s before the first block" in out
    # Messages per topic with a rate over the topic's own span: 20 blocks/s.
    assert re.search(r"/gb1/vibration/block\s+sensor_msgs/msg/PointCloud2\s+60\s+20\.0 Hz", out), out
    assert not re.search(r"\d{18}", out), "raw nanoseconds"


def test_analyze_json_times_are_rounded_to_the_microsecond(recordings, capsys):
    assert main(["analyze", str(recordings["one"]), *WINDOW, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    times = [w[key] for w in report["windows"] for key in ("start_time_s", "end_time_s")]
    times += [t["time_s"] for t in report["transitions"] + report["events"]]
    assert len(report["windows"]) > 5
    assert all(t == round(t, 6) for t in times), [t for t in times if t != round(t, 6)][:3]


def test_analyze_names_the_topic_choices_and_says_why_no_window(recordings, capsys):
    fleet = str(recordings["fleet"])
    assert main(["analyze", fleet, *WINDOW]) == 2
    err = capsys.readouterr().err
    assert "--topic" in err and "/gb1/vibration/sensors" in err and "/gb2/vibration/sensors" in err
    assert len(err.strip().splitlines()) == 1
    # 1.2 s of gb2 (48 revolutions): too short for its baseline; the output says so instead of "None" levels.
    assert main(["analyze", fleet, *WINDOW, "--topic", "/gb2/vibration/block"]) == 0
    out = capsys.readouterr().out
    assert "None" not in out
    assert re.search(r"no window judged: the baseline was not learned: \d+ of 60 revolutions of gb2", out), out
    assert main(["analyze", fleet, *WINDOW, "--topic", "/gb3/vibration/block"]) == 2
    assert ("block topics (--topic): /gb1/vibration/block, /gb1/vibration/sensors, /gb2/vibration/block, "
            "/gb2/vibration/sensors") in capsys.readouterr().err


NO_MATPLOTLIB = "import sys; sys.modules['matplotlib'] = None; from {module} import main; sys.exit(main({args!r}))"


@pytest.mark.parametrize("module, args", [
    ("gear_monitor.cli.main", ["analyze", "{one}", "--plot", "{tmp}/z.png"]),
    ("gear_monitor.cli.main", ["fig13", "--revolutions", "2", "--plot", "{tmp}/f.png"]),
    ("gear_vibration_sim.cli.main", ["tvms", "--plot", "{tmp}/t.png"]),
    ("gear_vibration_sim.cli.main", ["simulate", "--duration-s", "0.1", "--plot", "{tmp}/s.png"]),
])
def test_plot_without_matplotlib_fails_in_one_line_saying_how_to_get_it(recordings, tmp_path, module, args):
    args = [a.format(one=recordings["one"], tmp=tmp_path) for a in args]
    result = subprocess.run([sys.executable, "-c", NO_MATPLOTLIB.format(module=module, args=args)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'gear_vibration_sim[plot]'" in lines[0], result.stderr
    assert not list(tmp_path.iterdir())


def test_every_saved_figure_is_named(recordings, tmp_path, capsys):
    from gear_vibration_sim.cli.main import main as gear_sim
    figure = tmp_path / "tvms.png"
    assert gear_sim(["tvms", "--plot", str(figure)]) == 0
    assert f"figure written: {figure}" in capsys.readouterr().out and figure.stat().st_size > 0
    figure = tmp_path / "z.png"
    assert main(["analyze", str(recordings["one"]), *WINDOW, "--json", "--plot", str(figure)]) == 0
    captured = capsys.readouterr()
    json.loads(captured.out)                           # the JSON stays clean
    assert f"figure written: {figure}" in captured.err and figure.stat().st_size > 0


BIN = Path(sys.executable).parent
REPOSITORY = Path(__file__).resolve().parents[1]


@pytest.mark.ros
@pytest.mark.parametrize("command", [
    [sys.executable, "-m", "gear_vibration_sim.cli.run"],
    [sys.executable, "-m", "gear_monitor.cli.main", "monitor"],
    [str(BIN / "gear-sim"), "run"],                        # the console scripts
    [str(BIN / "gear-monitor"), "monitor"],
    [sys.executable, str(REPOSITORY / "ros2_executables/gear_monitor/monitor")],   # ros2 run's
], ids=["python -m sim", "python -m monitor", "gear-sim run", "gear-monitor monitor",
        "ros2 run gear_monitor monitor"])
def test_ctrl_c_during_start_up_exits_0_without_traceback(command):
    if not Path(command[0]).exists():
        pytest.skip("console scripts not installed next to this interpreter")
    # From the first imports to a spinning node: the start-up takes seconds (rclpy, numba).
    for delay_s in (0.3, 1.0, 2.0, 3.0):
        process = subprocess.Popen(command, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, env=ros_environment())
        try:
            time.sleep(delay_s)
            process.send_signal(signal.SIGINT)
            _, stderr = process.communicate(timeout=60)
        finally:
            if process.poll() is None:     # a hung node must not stay on the session's domain
                process.kill()
                process.communicate()
        assert process.returncode == 0, (delay_s, stderr)
        assert "Traceback" not in stderr and "Error" not in stderr, (delay_s, stderr)
