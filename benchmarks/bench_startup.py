"""Benchmark: whole-process wall time of the common commands, against ``python -c pass``.

Each command runs as a fresh process (``python -m <module> ARGS``, what the console scripts
``gear-sim`` and ``gear-monitor`` run), best of ``--repeats`` runs, so the figure includes the
interpreter's start-up and every import. ``python -c pass``, measured in the same run, is the
floor; the ratio to it is what the commands add. Importing numpy and numba alone is the part of
the simulator's start-up that is not the project's. ``gear-monitor info`` reads a recording written
by ``gear-sim simulate --out`` at the start of the run (not timed).

    python benchmarks/bench_startup.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SIM = ("-m", "gear_vibration_sim.cli.main")
MONITOR = ("-m", "gear_monitor.cli.main")


def commands(recording: Path) -> list[tuple[str, tuple[str, ...]]]:
    """(label, interpreter arguments) of each timed command, the floor first."""
    return [
        ("python -c pass", ("-c", "pass")),
        ("python -c 'import numpy, numba'", ("-c", "import numpy, numba")),
        ("gear-sim --help", (*SIM, "--help")),
        ("gear-sim run --help", (*SIM, "run", "--help")),
        ("gear-monitor --help", (*MONITOR, "--help")),
        ("gear-monitor analyze --help", (*MONITOR, "analyze", "--help")),
        ("gear-sim tvms --json", (*SIM, "tvms", "--json")),
        ("gear-sim simulate --duration-s 0.1 --json", (*SIM, "simulate", "--duration-s", "0.1", "--json")),
        ("gear-monitor info FILE", (*MONITOR, "info", str(recording))),
    ]


def wall_time_s(arguments: tuple[str, ...]) -> float:
    """Wall time of one process ``python ARGS``; raises if it fails."""
    start = time.perf_counter()
    subprocess.run([sys.executable, *arguments], check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.PIPE)
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, metavar="N", help="runs per command (default 5)")
    options = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as directory:
        recording = Path(directory) / "run.mcap"
        # Also the first simulate run, which may compile or load the numba kernels' cache.
        subprocess.run([sys.executable, *SIM, "simulate", "--duration-s", "0.1", "--out", str(recording)],
                       check=True, stdout=subprocess.DEVNULL)
        rows = [(label, min(wall_time_s(arguments) for _ in range(options.repeats)))
                for label, arguments in commands(recording)]
    floor = rows[0][1]
    width = max(len(label) for label, _ in rows)
    print(f"best of {options.repeats} whole-process runs, {sys.executable}")
    print(f"{'command':<{width}}  {'wall s':>7}  {'x python -c pass':>16}")
    for label, best in rows:
        print(f"{label:<{width}}  {best:7.3f}  {best / floor:16.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
