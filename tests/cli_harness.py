"""Run the ``gear-sim`` command line in a real subprocess, as a user would."""

from __future__ import annotations

import subprocess
import sys


def gear_sim(*args: str, check: bool = True, timeout_s: float = 300.0) -> subprocess.CompletedProcess:
    """``python -m gear_vibration_sim.cli.main ARGS``; raises on a non-zero exit unless ``check`` is false."""
    result = subprocess.run([sys.executable, "-m", "gear_vibration_sim.cli.main", *args],
                            capture_output=True, text=True, timeout=timeout_s)
    if check and result.returncode != 0:
        raise AssertionError(f"exit {result.returncode}: {result.stderr}")
    return result
