"""Cost of the dashboard with a 4-gearbox fleet: the node's CPU and the page's frame rate.

Four ``sim`` processes (``/gb1`` .. ``/gb4``, three of them growing a crack) and four ``monitor``
processes (baseline learned live from 100 revolutions) run with one ``dashboard`` node. After a
warm-up, two phases of ``--seconds`` each:

* **fleet only**: no page open. The node receives the statuses, windows and alarms of all four
  gearboxes (no blocks: it subscribes to a gearbox's blocks only while a page shows it).
* **page open**: headless Chromium (Debian's ``chromium``, driven by Playwright) shows the fleet
  and the gearbox view of ``/gb1``, so the node also receives gb1's 20 kHz blocks and reduces
  them 10 times a second. The page's frame rate is its ``requestAnimationFrame`` count over the
  phase; its update rate the WebSocket messages applied.

CPU is user + system time from ``/proc/<pid>/stat`` over the phase, as a share of one core; the
dashboard's is also split into its main thread (the rclpy executor: callbacks, decoding, the
view's block intake) and the others (the web server's thread, which reduces and pushes the view,
and the DDS threads). The baseline measured in the same run is a bare rclpy subscriber of the
same topics (the statuses, windows and alarms of the four gearboxes, plus gb1's blocks in the
second phase): what receiving them costs any Python node, without the reduction and the web
server.

    python benchmarks/bench_dashboard.py                          # 10 s per phase
    python benchmarks/bench_dashboard.py --seconds 20 --screenshot docs/dashboard.png

``ROS_DOMAIN_ID`` is taken from the environment (default 46); discovery stays on this machine.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

GEARBOXES = 4
#: Crack schedules (times s, depths mm) of the fleet: growing, healthy, small, growing late.
SCHEDULES = {1: ([12.0, 18.0], [0.75, 1.5]), 2: ([], []), 3: ([12.0], [0.5]),
             4: ([20.0], [1.0])}
WARM_UP_S = 14.0
_CLOCK_TICKS = os.sysconf("SC_CLK_TCK")

BARE_SUBSCRIBER = r"""
import sys
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import PointCloud2
rclpy.init()
node = rclpy.create_node("bare_dashboard_subscriber")
count = [0]
def on_message(msg):
    count[0] += 1
node.create_subscription(DiagnosticArray, "/diagnostics", on_message, QoSProfile(depth=50))
for k in range(1, int(sys.argv[1]) + 1):
    node.create_subscription(DiagnosticArray, f"/gb{k}/monitor/indicators", on_message,
                             QoSProfile(depth=50))
    node.create_subscription(DiagnosticArray, f"/gb{k}/monitor/alarm", on_message,
                             QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
if sys.argv[2] == "blocks":
    node.create_subscription(PointCloud2, "/gb1/vibration/block", on_message,
                             QoSProfile(depth=20), raw=True)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def cpu_seconds(pid: int, thread: int | None = None) -> float:
    """User + system CPU seconds of a process, or of one of its threads (``/proc/<pid>/stat``
    or ``/proc/<pid>/task/<tid>/stat``, fields 14 and 15)."""
    stat = Path(f"/proc/{pid}" + ("" if thread is None else f"/task/{thread}") + "/stat")
    fields = stat.read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _CLOCK_TICKS


def start(command: list[str], env: dict, log_dir: Path, name: str) -> subprocess.Popen:
    log = open(log_dir / f"{name}.log", "wb")
    return subprocess.Popen(command, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log)


def server_ticks(url: str) -> int:
    with urllib.request.urlopen(url + "api/stats", timeout=10) as response:
        return json.load(response)["ticks"]


def as_list(values: list[float]) -> str:
    return "[" + ",".join(repr(float(v)) for v in values) + "]"


def measure(processes: dict[str, subprocess.Popen], seconds: float) -> dict[str, float]:
    """CPU share of one core of each process over ``seconds``, and of the main thread of each
    (``<name> main``)."""
    def sample() -> dict[str, float]:
        return {key: value for name, p in processes.items() for key, value in
                ((name, cpu_seconds(p.pid)), (f"{name} main", cpu_seconds(p.pid, p.pid)))}
    before = sample()
    start_s = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - start_s
    return {key: 100.0 * (value - before[key]) / wall for key, value in sample().items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each phase")
    parser.add_argument("--screenshot", type=Path, help="write a PNG of the page (README's)")
    args = parser.parse_args()
    chromium = shutil.which("chromium")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        sync_playwright = None
    if chromium is None or sync_playwright is None:
        print("needs Debian's chromium and Playwright for Python (pip install playwright)",
              file=sys.stderr)
        return 2

    env = dict(os.environ, ROS_DOMAIN_ID=os.environ.get("ROS_DOMAIN_ID", "46"),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    log_dir = Path(tempfile.mkdtemp(prefix="bench_dashboard_"))
    python = sys.executable
    fleet: list[subprocess.Popen] = []
    for k in range(1, GEARBOXES + 1):
        times, depths = SCHEDULES[k]
        schedule = (["-p", f"crack_schedule_times_s:={as_list(times)}",
                     "-p", f"crack_schedule_depths_mm:={as_list(depths)}"] if times else [])
        fleet.append(start([python, "-m", "gear_vibration_sim.cli.run", "--ros-args",
                            "-r", f"__ns:=/gb{k}", "-p", f"seed:={k}", *schedule],
                           env, log_dir, f"sim{k}"))
        fleet.append(start([python, "-m", "gear_monitor.nodes.monitor_node", "--ros-args",
                            "-r", f"__ns:=/gb{k}", "-p", "baseline_revolutions:=100"],
                           env, log_dir, f"monitor{k}"))
    dashboard = start([python, "-m", "gear_monitor.nodes.dashboard_node", "--ros-args",
                       "-p", "port:=0", "-p", "baseline_revolutions:=100"], env, log_dir,
                      "dashboard")
    bare_status = start([python, "-c", BARE_SUBSCRIBER, str(GEARBOXES), "statuses"], env,
                        log_dir, "bare_statuses")
    bare_blocks = start([python, "-c", BARE_SUBSCRIBER, str(GEARBOXES), "blocks"], env,
                        log_dir, "bare_blocks")
    everything = [*fleet, dashboard, bare_status, bare_blocks]
    try:
        deadline = time.monotonic() + 60.0
        url = None
        while url is None and time.monotonic() < deadline:
            found = re.search(r"dashboard at (http://\S+)", (log_dir / "dashboard.log").read_text())
            url = found.group(1) if found else None
            time.sleep(0.2)
        if url is None:
            print("the dashboard did not start; log:\n" + (log_dir / "dashboard.log").read_text(),
                  file=sys.stderr)
            return 1
        time.sleep(WARM_UP_S)
        fleet_only = measure({"dashboard": dashboard, "bare": bare_status}, args.seconds)

        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=chromium,
                                                 args=["--no-sandbox", "--disable-gpu"])
            page = browser.new_page(viewport={"width": 1400, "height": 1500})
            page.goto(url + "#gb1")
            page.wait_for_timeout(3000)                    # gb1's blocks subscribed, charts made
            counters = "() => [dash.frames, dash.updates, dash.details, dash.messages]"
            before, ticks0 = page.evaluate(counters), server_ticks(url)
            t0 = time.monotonic()
            page_open = measure({"dashboard": dashboard, "bare": bare_blocks}, args.seconds)
            after, ticks1 = page.evaluate(counters), server_ticks(url)
            wall = time.monotonic() - t0
            frames, updates, details, messages = ((b - a) / wall for a, b in zip(before, after))
            if args.screenshot:
                args.screenshot.parent.mkdir(parents=True, exist_ok=True)
                page.screenshot(path=str(args.screenshot), full_page=True)
            browser.close()
    finally:
        for process in everything:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in everything:
            try:
                process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()

    print(f"dashboard, {GEARBOXES} gearboxes ({GEARBOXES} sims + {GEARBOXES} monitors), "
          f"{args.seconds:g} s per phase, CPU share of one core:")
    for label, shares in (("fleet only, no page", fleet_only),
                          ("page open on gb1 (+ its blocks)", page_open)):
        ratio = shares["dashboard"] / shares["bare"] if shares["bare"] > 0 else float("nan")
        print(f"  {label:34s} dashboard {shares['dashboard']:5.1f} %   bare subscriber "
              f"{shares['bare']:5.1f} %   ratio {ratio:4.2f}")
        print(f"  {'':34s} (dashboard main thread {shares['dashboard main']:5.1f} %, "
              f"other threads {shares['dashboard'] - shares['dashboard main']:5.1f} %)")
    print(f"server: {(ticks1 - ticks0) / wall:5.1f} pushes/s (fleet + the gearbox view)")
    print(f"headless chromium: {frames:5.1f} frames/s; per second {messages:5.1f} WebSocket "
          f"messages received, {updates:5.1f} fleet and {details:5.1f} gearbox updates drawn")
    if args.screenshot:
        print(f"screenshot: {args.screenshot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
