"""Child processes of a launch, started together and stopped in reverse order (what ``ros2
launch`` would do; launch is not installable from PyPI)."""

from __future__ import annotations

import signal
import subprocess
from dataclasses import dataclass
from typing import Sequence

#: Seconds a child gets to stop after SIGINT, then after SIGTERM, before SIGKILL.
STOP_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class ProcessSpec:
    """One node process: a name for the log and its command line."""

    name: str
    argv: tuple[str, ...]


class ProcessGroup:
    """Child processes started together and stopped in reverse order."""

    def __init__(self, specs: Sequence[ProcessSpec]):
        self.specs = list(specs)
        self.processes: list[subprocess.Popen] = []

    def start(self, env: dict[str, str], log=None) -> None:
        """Start every child with ``env``; their stdout and stderr go to ``log`` (an open file),
        or to the terminal if it is None."""
        for spec in self.specs:
            # Children ignore the terminal's Ctrl-C (own session): the launcher stops them itself,
            # in order.
            self.processes.append(subprocess.Popen(
                spec.argv, start_new_session=True, env=env, stdin=subprocess.DEVNULL,
                stdout=log, stderr=None if log is None else subprocess.STDOUT))

    def failed(self) -> list[tuple[str, int]]:
        """Children that have exited by themselves, with their exit codes."""
        return [(spec.name, p.returncode) for spec, p in zip(self.specs, self.processes)
                if p.poll() is not None]

    def stop(self) -> dict[str, int]:
        """SIGINT every child (simulators first, recorder last); escalate if one hangs."""
        codes = {}
        for spec, process in reversed(list(zip(self.specs, self.processes))):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    process.terminate()
                    try:
                        process.wait(STOP_TIMEOUT_S)
                    except subprocess.TimeoutExpired:
                        process.kill()
                        process.wait()
            codes[spec.name] = process.returncode
        return codes
