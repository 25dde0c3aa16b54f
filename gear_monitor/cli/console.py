"""The ``gear-monitor`` console script: quiet on Ctrl-C from its first line
(:func:`gear_vibration_sim.shutdown.start_quietly`)."""

from gear_vibration_sim.shutdown import start_quietly


def main() -> int:
    """Run ``gear-monitor`` with the command line of the process; returns the exit status."""
    return start_quietly("gear_monitor.cli.main")
