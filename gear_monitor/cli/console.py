"""The ``gear-monitor`` console script: quiet on Ctrl-C from its first line.

A console script imports the module of its entry point before it calls it, and the program's own
imports (numpy, numba, rclpy) take seconds: they are made here after
:func:`~gear_vibration_sim.shutdown.exit_quietly_on_signals`, so that a Ctrl-C meanwhile exits 0
without a traceback, as it does a moment later.
"""

from __future__ import annotations

from gear_vibration_sim.shutdown import exit_quietly_on_signals


def main() -> int:
    """Run ``gear-monitor`` with the command line of the process; returns the exit status."""
    exit_quietly_on_signals()
    from .main import main as run_program
    return run_program()
