"""Start-up cost of the command lines, counted in imported modules rather than seconds.

``--help`` of every command of ``gear-sim`` and ``gear-monitor`` (and of the node executables)
must import none of numpy, scipy, numba, rclpy, mcap; ``gear-sim tvms`` needs numpy only, not
scipy or numba. Each check runs a fresh interpreter, which reports the top-level packages it
has loaded, so the figures hold however busy the machine is.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gear_monitor.cli.main import COMMANDS as MONITOR_COMMANDS
from gear_vibration_sim.cli.main import COMMANDS as SIM_COMMANDS

HEAVY = {"numpy", "scipy", "numba", "llvmlite", "rclpy", "mcap", "zstandard", "matplotlib"}
ROOT = Path(__file__).resolve().parents[1]

# Runs each command line of argv[1] (JSON) in this interpreter and prints, per command line, its
# exit status and the heavy packages loaded after it ran.
_PROBE = """
import contextlib, io, json, sys
from importlib import import_module
module, lines, heavy = sys.argv[1], json.loads(sys.argv[2]), set(json.loads(sys.argv[3]))
main = import_module(module).main
report = []
for argv in lines:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            status = main(argv)
        except SystemExit as stop:
            status = stop.code
    loaded = sorted(name for name in sys.modules if name.split(".")[0] in heavy)
    report.append({"argv": argv, "status": status, "loaded": loaded, "output": out.getvalue()})
print(json.dumps(report))
"""


def probe(module: str, lines: list[list[str]]) -> list[dict]:
    result = subprocess.run([sys.executable, "-c", _PROBE, module, json.dumps(lines),
                             json.dumps(sorted(HEAVY))], capture_output=True, text=True,
                            timeout=300, check=True)
    return json.loads(result.stdout)


@pytest.mark.parametrize("module, commands", [("gear_vibration_sim.cli.main", SIM_COMMANDS),
                                              ("gear_monitor.cli.main", MONITOR_COMMANDS)])
def test_help_of_every_command_imports_no_heavy_module(module, commands):
    lines = [["--help"]] + [[name, "--help"] for name in commands]
    for entry in probe(module, lines):
        assert entry["status"] == 0, entry
        assert "usage:" in entry["output"], entry
        assert entry["loaded"] == [], entry


def test_tvms_imports_numpy_but_not_scipy_or_numba():
    (entry,) = probe("gear_vibration_sim.cli.main", [["tvms", "--points-per-mesh", "20", "--json"]])
    assert entry["status"] == 0, entry
    assert json.loads(entry["output"])["parameters"]["points_per_mesh"] == 20
    assert "numpy" in entry["loaded"]
    assert not {"scipy", "numba", "rclpy", "mcap"} & {name.split(".")[0] for name in entry["loaded"]}


@pytest.mark.parametrize("executable", ["gear_vibration_sim/sim", "gear_monitor/monitor"])
def test_node_executables_print_help_without_importing_the_node(executable):
    path = ROOT / "ros2_executables" / executable
    code = ("import runpy, sys; sys.argv = [sys.argv[1], '--help']\n"
            "try:\n    runpy.run_path(sys.argv[0], run_name='__main__')\n"
            "except SystemExit as stop:\n    assert stop.code == 0, stop.code\n"
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {sorted(HEAVY)!r}))")
    result = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert "--ros-args" in result.stdout
    assert result.stdout.rstrip().endswith("[]"), result.stdout


def test_sim_node_module_prints_help_instead_of_starting():
    # Imports the node (seconds), but must exit at once with the help, not spin.
    result = subprocess.run([sys.executable, "-m", "gear_vibration_sim.cli.run", "--help"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: sim [-h] [--ros-args ...]")
    assert "speed_rpm" in result.stdout and "-r __ns:=" in result.stdout


def test_console_scripts_run_the_cli():
    scripts = Path(sys.executable).parent
    if not (scripts / "gear-sim").exists():
        pytest.skip("console scripts not installed next to this interpreter")
    for program, first_command in (("gear-sim", "tvms"), ("gear-monitor", "record")):
        result = subprocess.run([str(scripts / program), "--help"], capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 0, result.stderr
        assert result.stdout.startswith(f"usage: {program} ")
        assert f"    {first_command} " in result.stdout


def test_end_process_keeps_the_status_the_exit_handlers_and_the_buffered_output(tmp_path):
    """``end_process`` only skips the final garbage collections: the status is the program's,
    ``atexit`` handlers run, buffered output and objects released at module clean-up reach
    their files; and the objects alive then are frozen (left out of those collections)."""
    log = tmp_path / "log.txt"
    code = ("import atexit, gc, sys\n"
            "from gear_vibration_sim.shutdown import end_process\n"
            f"stream = open({str(log)!r}, 'w')\n"
            "stream.write('buffered ')\n"
            "atexit.register(lambda: print('handler ran', gc.get_freeze_count() > 0))\n"
            "sys.stdout.write('unflushed ')\n"
            "end_process(3)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 3, result.stderr
    assert result.stdout == "unflushed handler ran True\n"
    assert log.read_text() == "buffered "
