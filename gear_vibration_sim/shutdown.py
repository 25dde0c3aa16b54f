"""Stopping cleanly on SIGINT and SIGTERM: within :func:`stop_on_signals` they only raise a flag.

rclpy's own handlers (and Python's KeyboardInterrupt) would interrupt whatever runs: a write to a
recording, a publish, the creation of a DDS entity, or an import of rclpy or of a compiled module
(a Ctrl-C there turns into an ``ImportError`` or a traceback). With a flag, every node and tool
of the project (the nodes through :mod:`gear_vibration_sim.nodes.runner`; recorder, player,
demo) stops between two iterations and closes everything in order, and a start-up that was
interrupted returns 0, as it would a moment later. A program's last call is :func:`end_process`.
Pure standard library: the command lines use it before anything heavy is imported.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import os
import signal
import sys
from typing import Iterator, NoReturn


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


def exit_quietly_on_signals() -> None:
    """From now on SIGINT and SIGTERM end the process at once with status 0 and no traceback.

    For a program's first line, before its own imports: a Ctrl-C there would print a
    ``KeyboardInterrupt`` traceback from whatever module was being imported. The process ends
    with ``os._exit``, not an exception: one raised while a compiled module initialises (numpy's,
    rclpy's) comes out as an ``ImportError`` with a traceback. Nothing is open yet to be closed.
    Once the program runs, :func:`stop_on_signals` takes over (and restores this on exit).
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: os._exit(0))


def start_quietly(module: str) -> NoReturn:
    """Run ``module``'s ``main()`` after :func:`exit_quietly_on_signals`, importing it only then,
    and end the process with its status (:func:`end_process`).

    For console scripts and ``ros2 run`` executables: their entry point is imported before it is
    called, and the program's own imports (numpy, numba, rclpy) take seconds, so they are made
    here, after the guard.
    """
    exit_quietly_on_signals()
    end_process(importlib.import_module(module).main())


def end_process(status: int) -> NoReturn:
    """End the process with ``status``, without the interpreter's final garbage collections.

    While it clears the modules at exit, the interpreter collects garbage over every object
    alive, and with numba's type system loaded that traversal is a noticeable part of a short
    command's wall time (README, "Start-up"). ``gc.freeze`` moves every object to the permanent
    generation, which those collections skip: what they would free, the end of the process
    frees. Nothing else changes: ``atexit`` handlers run, objects are still released as their
    modules are cleared, and the standard streams are flushed; the programs close their files
    before they return.
    """
    gc.freeze()
    sys.exit(status)
