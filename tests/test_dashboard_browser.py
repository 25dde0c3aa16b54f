"""The dashboard in a real browser (Debian's chromium, driven by Playwright) on real ROS processes.

* ``test_page_shows_exactly_what_was_published``: a test publisher sends known blocks on the
  block stream only, as a simulator from before the sensor stream did (the dashboard reads it once
  no sensor stream has come): a 1 kHz sinusoid of amplitude 2.5 with a 7.25 spike per block,
  shaft at 40 Hz; and a known indicator window, alarm and simulator status. The page's numbers
  must be those values, and no WebSocket frame may carry the raw samples.
* ``TestCrack``: a simulator grows a crack (1.5 mm, then 2.0 mm) under a monitor that learns its
  baseline live; the page's tile goes WARN, then ERROR, each within 1 s of the alarm message's
  receipt by an independent subscriber; the canvases are drawn; the tile's numbers are published
  ones; a client that never reads and one that disconnects do not disturb the page or the node;
  the tile turns STALE when the simulator stops.

Skipped when chromium or Playwright is missing (README's test command also runs where apt is not
available); ``.ci/run`` installs both.
"""

from __future__ import annotations

import json
import re
import shutil
import signal
import socket
import sys
import time
import urllib.request

import pytest
from ros_harness import RosProcess, TopicRecorder

CHROMIUM = shutil.which("chromium")
if CHROMIUM is None:
    pytest.skip("Debian's chromium is not installed (apt-get install chromium)",
                allow_module_level=True)
sync_api = pytest.importorskip("playwright.sync_api",
                               reason="Playwright for Python is not installed (pip install playwright)")
pytest.importorskip("aiohttp")

from test_dashboard_server import handshake, text_frame  # noqa: E402

from gear_monitor.dashboard.reduction import unpacked  # noqa: E402

pytestmark = pytest.mark.ros

DASHBOARD = "gear_monitor.nodes.dashboard_node"
ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
#: The latency budget of issue #14: an alarm on the page within 1 s of its publication.
ALARM_LATENCY_S = 1.0

KNOWN_PUBLISHER = r"""
import math, sys, time
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.serialization import serialize_message
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from gear_vibration_sim.messages.block_msg import block_to_msg
from gear_vibration_sim.messages.diagnostics import diagnostics_message, key_values
from gear_vibration_sim.messages.stamps import time_msg

ns, gearbox = "/gbk", "gbk"
rclpy.init()
node = rclpy.create_node("known_publisher")
blocks = node.create_publisher(PointCloud2, ns + "/vibration/block", 20)
indicators = node.create_publisher(DiagnosticArray, ns + "/monitor/indicators", 10)
alarm = node.create_publisher(DiagnosticArray, ns + "/monitor/alarm",
                              QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
diagnostics = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
WINDOW = {"max_value": "0.654321", "rms": "0.123456", "kurtosis": "3.5", "rms_z": "7.25",
          "peak_z": "6.5", "max_value_z": "-1.25", "score": "7.25", "severity": "1",
          "fired": "rms,peak", "fired_count": "2"}
names = ("sample_index", "time_s", "pinion_angle_rad", "pinion_y_acc_m_s2")
def status_array(name, level, message, values):
    return DiagnosticArray(header=Header(stamp=node.get_clock().now().to_msg()), status=[
        DiagnosticStatus(level=level, name=name, message=message, hardware_id=gearbox,
                         values=key_values(values))])
alarm.publish(status_array("gear_monitor: " + gearbox, DiagnosticStatus.WARN, "warn: known",
                           {"state": "warn", "previous_state": "ok", "severity": 1,
                            "fired": "rms,peak", "transition_time_s": "12.5"}))
print("publishing", flush=True)
start = time.monotonic()
k = 0
while rclpy.ok():
    index = np.arange(k * 1000, (k + 1) * 1000)
    t = index / 20000.0
    values = 2.5 * np.sin(2 * math.pi * 1000.0 * t)
    values[500] = 7.25
    angle = np.mod(2 * math.pi * 40.0 * t, 2 * math.pi)
    blocks.publish(block_to_msg(np.column_stack([index, t, angle, values]),
                                k * 50_000_000, gearbox, channel_names=names))
    if k % 10 == 0:
        indicators.publish(status_array("gear_monitor: " + gearbox, DiagnosticStatus.WARN,
                                        "warn: score 7.25", WINDOW))
    if k % 20 == 0:
        diagnostics.publish(diagnostics_message(
            k * 50_000_000, gearbox, DiagnosticStatus.OK, "ok",
            {"speed_rpm": 2400.0, "torque_Nm": 0.68, "crack_depth_mm": 0.75,
             "samples_published": (k + 1) * 1000}))
    k += 1
    rclpy.spin_once(node, timeout_sec=max(0.0, start + k * 0.05 - time.monotonic()))
"""


def start_dashboard(*parameters: str) -> tuple[RosProcess, str]:
    process = RosProcess.python_module(DASHBOARD, ["--ros-args", "-p", "port:=0", *parameters])
    process.wait_for_output("dashboard at http://", timeout_s=60.0)
    url = re.search(r"dashboard at (http://\S+)", process.stderr).group(1)
    return process, url


def stats(url: str) -> dict:
    with urllib.request.urlopen(url + "api/stats", timeout=10) as response:
        return json.load(response)


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM,
                                             args=["--no-sandbox", "--disable-gpu"])
        yield browser
        browser.close()


def wait_for(page, expression: str, timeout_s: float):
    """Poll a JavaScript expression until it is truthy; returns its value. (Playwright's
    wait_for_function evaluates strings with eval, which the page's CSP forbids.)"""
    deadline = time.monotonic() + timeout_s
    while True:
        value = page.evaluate(f"() => ({expression})")
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"not true within {timeout_s} s: {expression}")
        time.sleep(0.1)


def tile_text(page, gearbox: str, field: str) -> str:
    return page.text_content(f'.tile[data-gearbox="{gearbox}"] [data-field="{field}"]')


def test_page_shows_exactly_what_was_published(browser):
    publisher = RosProcess([sys.executable, "-c", KNOWN_PUBLISHER])
    dashboard, url = start_dashboard()
    page = browser.new_page(viewport={"width": 1400, "height": 1600})
    frames = []
    page.on("websocket", lambda ws: ws.on("framereceived", lambda payload: frames.append(payload)))
    try:
        publisher.wait_for_output("publishing", timeout_s=60.0, stream="stdout")
        page.goto(url + "#gbk")
        wait_for(page, "dash.lastDetail && dash.lastDetail.waveform.samples >= 20000 && "
                       "dash.lastDetail.indicators", 60.0)
        time.sleep(0.5)                                    # one more update on the page
        assert page.get_attribute('.tile[data-gearbox="gbk"]', "data-state") == "warn"
        assert tile_text(page, "gbk", "state") == "WARN"
        assert tile_text(page, "gbk", "score") == "7.25"
        assert tile_text(page, "gbk", "severity") == "1"
        assert tile_text(page, "gbk", "fired") == "rms,peak"
        assert tile_text(page, "gbk", "speed_rpm") == "2400 rpm"
        assert tile_text(page, "gbk", "crack_depth_mm") == "0.75 mm"
        assert float(tile_text(page, "gbk", "data_rate_hz").split()[0]) == pytest.approx(
            20_000, rel=0.25)
        text = page.text_content
        assert text("#wave-highest") == "7.25"
        assert text("#wave-lowest") == "-2.5"
        assert text("#spec-peak-hz") == "1000"
        assert float(text("#spec-peak-amp")) == pytest.approx(2.5, rel=2e-3)
        assert text("#shaft-hz") == "40" and text("#mesh-hz") == "1000"
        for indicator, value, z in (("rms", "0.123456", "7.25"), ("max_value", "0.654321", "-1.25"),
                                    ("kurtosis", "3.5", "–")):
            row = f'#indicators tr[data-indicator="{indicator}"]'
            assert text(f"{row} .value") == value and text(f"{row} .z") == z
        assert text("#ind-score") == "7.25" and text("#ind-fired") == "rms,peak"
        assert "warn: known" in text("#alarm-log")
        # Reduced for display: no frame carries a second of 20 kHz samples.
        details = [json.loads(f) for f in frames if isinstance(f, str) and '"detail"' in f[:20]]
        assert details and all(len(unpacked(d["waveform"]["max"])) <= 1000 for d in details)
        assert max(len(f) for f in frames) < 200_000
    finally:
        page.close()
        dashboard.close()
        publisher.close()


@pytest.mark.slow
class TestCrack:
    NAMESPACE, GEARBOX = "/gbc", "gbc"
    WARN_AT_S, ERROR_AT_S = 9.0, 15.0
    # At the 25.6 kHz default, against a live 100-revolution baseline, 1.0 mm scores 110-290 and
    # 2.0 mm above 1e5, healthy windows below 3 (measured with the detector offline, seed 11):
    # k_warn 8 and k_error = k_immediate = 1e4 separate the three.
    WARN_DEPTH_MM, ERROR_DEPTH_MM = 1.0, 2.0
    MONITOR_PARAMETERS = ("-p", "baseline_revolutions:=100", "-p", "window_revolutions:=10",
                          "-p", "hop_revolutions:=5", "-p", "k_warn:=8.0", "-p", "k_error:=10000.0",
                          "-p", "k_immediate:=10000.0", "-p", "stale_timeout_s:=1.0")

    @pytest.fixture(scope="class")
    @classmethod
    def run(cls, browser):
        ns = cls.NAMESPACE
        recorder = TopicRecorder({f"{ns}/monitor/alarm": ARRAY, f"{ns}/monitor/indicators": ARRAY})
        dashboard, url = start_dashboard("-p", "baseline_revolutions:=100", "-p", "k_warn:=8.0",
                                         "-p", "k_error:=10000.0")
        monitor = RosProcess.python_module("gear_monitor.nodes.monitor_node", [
            "--ros-args", "-r", f"__ns:={ns}", *cls.MONITOR_PARAMETERS])
        sim = RosProcess.python_module("gear_vibration_sim.cli.run", [
            "--ros-args", "-r", f"__ns:={ns}", "-p", "seed:=11",
            "-p", f"crack_schedule_times_s:=[{cls.WARN_AT_S},{cls.ERROR_AT_S}]",
            "-p", f"crack_schedule_depths_mm:=[{cls.WARN_DEPTH_MM},{cls.ERROR_DEPTH_MM}]"])
        page = browser.new_page(viewport={"width": 1400, "height": 1600})
        slow = None
        try:
            page.goto(url + f"#{cls.GEARBOX}")
            wait_for(page, f'document.querySelector(\'.tile[data-gearbox="{cls.GEARBOX}"]\')', 90.0)
            port = int(url.rsplit(":", 1)[1].strip("/"))
            slow, head = handshake(port, f"http://127.0.0.1:{port}")
            assert head.startswith(b"HTTP/1.1 101")
            slow.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            slow.sendall(text_frame(json.dumps({"view": cls.GEARBOX})))
            # A page that disconnects abruptly.
            gone = browser.new_page()
            gone.goto(url + f"#{cls.GEARBOX}")
            wait_for(gone, "dash.messages > 3", 30.0)
            gone.close()
            wait_for(page, 'dash.tileStates.some(s => s.state === "error")', 120.0)
            time.sleep(1.0)
            result = dict(page=page, url=url, recorder=recorder, dashboard=dashboard,
                          slow_stats=stats(url),
                          tile_states=page.evaluate("dash.tileStates"),
                          updates_before=page.evaluate("dash.updates"), at=time.monotonic())
            time.sleep(3.0)
            result["updates_rate"] = ((page.evaluate("dash.updates") - result["updates_before"])
                                      / (time.monotonic() - result["at"]))
            result["canvases"] = page.evaluate("""
                ['chart-wave', 'chart-spectrum', 'chart-sync', 'chart-residual', 'chart-z'].map(id => {
                  const canvas = document.querySelector('#' + id + ' canvas');
                  const data = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height).data;
                  let drawn = 0;
                  for (let i = 3; i < data.length; i += 4) if (data[i] > 0) drawn++;
                  return drawn;
                })""")
            result["tile_score"] = tile_text(page, cls.GEARBOX, "score")
            result["tile_crack"] = tile_text(page, cls.GEARBOX, "crack_depth_mm")
            result["indicators"] = recorder.messages(f"{ns}/monitor/indicators")
            sim.stop(signal.SIGINT)
            result["stale"] = wait_for(
                page, f'dash.tileStates.some(s => s.state === "stale" && s.gearbox === "{cls.GEARBOX}")',
                30.0)
            result["dashboard_running"] = dashboard.running()
            yield result
        finally:
            if slow is not None:
                slow.close()
            page.close()
            sim.close()
            monitor.close()
            dashboard.close()
            recorder.close()

    def test_tile_turns_warn_then_error_within_the_latency_budget(self, run):
        states = [s["state"] for s in run["tile_states"] if s["gearbox"] == self.GEARBOX]
        assert "warn" in states and "error" in states
        assert states.index("warn") < states.index("error")
        alarms = run["recorder"].messages(f"{self.NAMESPACE}/monitor/alarm")
        for state in ("warn", "error"):
            received = next(m.receive_ns / 1e9 for m in alarms
                            if {kv.key: kv.value for kv in m.msg.status[0].values}["state"] == state)
            shown = next(s["shown_wall_s"] for s in run["tile_states"]
                         if s["gearbox"] == self.GEARBOX and s["state"] == state)
            assert shown - received <= ALARM_LATENCY_S, (state, shown - received)

    def test_waveform_spectrum_and_averages_are_drawn(self, run):
        assert all(drawn > 2000 for drawn in run["canvases"]), run["canvases"]

    def test_numbers_are_the_published_ones(self, run):
        published = {next(kv.value for kv in m.msg.status[0].values if kv.key == "score")
                     for m in run["indicators"]}
        assert run["tile_score"] in published
        assert run["tile_crack"] == "2 mm"      # the crack in force when the tile turned ERROR

    def test_slow_and_disconnected_clients_do_not_disturb_the_page_or_the_node(self, run):
        assert run["slow_stats"]["dropped"] >= 1
        assert run["updates_rate"] >= 5.0
        assert run["dashboard_running"]

    def test_tile_turns_stale_when_the_simulator_stops(self, run):
        assert run["stale"]
