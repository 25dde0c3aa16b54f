"""The ``dashboard`` node as a real process started by ``gear-monitor dashboard``: the URL it
prints, the warning for a non-loopback host, and one-line errors for bad settings."""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import urllib.request

import pytest
from ros_harness import RosProcess, ros_environment

pytest.importorskip("aiohttp")
pytestmark = pytest.mark.ros

CLI = [sys.executable, "-m", "gear_monitor.cli.main", "dashboard"]


def test_cli_serves_on_loopback_prints_its_url_and_stops_cleanly():
    with RosProcess([*CLI, "--port", "0"]) as dashboard:
        dashboard.wait_for_output("dashboard at http://127.0.0.1:", timeout_s=60.0)
        url = re.search(r"dashboard at (http://\S+)", dashboard.stderr).group(1)
        with urllib.request.urlopen(url + "api/stats", timeout=10) as response:
            stats = json.load(response)
        assert stats["clients"] == 0 and stats["update_rate_hz"] == 10.0
        assert "WARN" not in dashboard.stderr
        assert dashboard.stop(signal.SIGINT) == 0
        assert "Traceback" not in dashboard.stderr


def test_a_host_beyond_loopback_is_warned_about():
    with RosProcess([*CLI, "--port", "0", "--host", "0.0.0.0"]) as dashboard:
        dashboard.wait_for_output("dashboard at http://0.0.0.0:", timeout_s=60.0)
        assert "[WARN]" in dashboard.stderr and "not only this machine" in dashboard.stderr


def test_bad_settings_exit_2_with_one_line():
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    port = busy.getsockname()[1]
    try:
        cases = [([*CLI, "--port", str(port)], ["cannot serve", str(port)]),
                 ([*CLI, "--update-rate-hz", "0.5"], ["update_rate_hz"]),
                 ([*CLI, "--port", "0", "--ros-args", "-p", "k_error:=2.0"], ["k_error", "k_warn"])]
        # Started together: each spends its seconds importing before it refuses.
        processes = [(subprocess.Popen(command, env=ros_environment(), stdout=subprocess.PIPE,
                                       stderr=subprocess.PIPE, text=True), words)
                     for command, words in cases]
        try:
            outcomes = [(process.communicate(timeout=60)[1], process.returncode, words)
                        for process, words in processes]
        finally:
            for process, _ in processes:
                if process.poll() is None:
                    process.kill()
                    process.communicate()
        for stderr, returncode, words in outcomes:
            assert returncode == 2, stderr
            assert all(word in stderr for word in words), stderr
            assert "Traceback" not in stderr
    finally:
        busy.close()
