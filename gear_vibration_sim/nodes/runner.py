"""Clean shutdown of the tools that write or pace: SIGINT and SIGTERM only raise a flag.

rclpy's own handlers (and Python's KeyboardInterrupt) would interrupt whatever runs, possibly in
the middle of a write to a recording; with a flag the main loop stops between two iterations and
closes everything in order.
"""

from __future__ import annotations

import contextlib
import signal
from typing import Iterator


@contextlib.contextmanager
def stop_on_signals() -> Iterator[list[bool]]:
    """Within the block, SIGINT and SIGTERM append to the yielded list instead of stopping the
    process; the previous handlers are restored on exit."""
    stop: list[bool] = []
    previous = {sig: signal.signal(sig, lambda *_: stop.append(True))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
