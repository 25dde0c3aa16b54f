"""The ``gear-monitor`` console script: quiet on Ctrl-C from its first line
(:func:`gear_vibration_sim.shutdown.start_quietly`)."""

from typing import NoReturn

from gear_vibration_sim.shutdown import start_quietly


def main() -> NoReturn:
    """Run ``gear-monitor`` with the command line of the process and end the process with its exit status."""
    start_quietly("gear_monitor.cli.main")
