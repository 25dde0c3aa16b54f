"""How the project's nodes run and stop: :func:`spin_node` runs a node until Ctrl-C or SIGTERM,
the way every node of the project runs (the tools that write or pace use
:func:`gear_vibration_sim.shutdown.stop_on_signals` instead).
"""

from __future__ import annotations

import contextlib
import sys
from typing import Callable, Iterator, Sequence

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions, install_signal_handlers

from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.shutdown import stop_on_signals


@contextlib.contextmanager
def publishing_until_shutdown(context: Context) -> Iterator[None]:
    """Let a callback's publishing stop quietly once ``context`` is shut down.

    rclpy's SIGINT/SIGTERM handler shuts the context down at once, even in the middle of a
    callback, and the next ``publish`` then raises; the spin loop ends right after the callback.
    """
    try:
        yield
    except Exception:
        if context.ok():
            raise


def default_gearbox_name(namespace: str) -> str:
    """The namespace without its leading slash (``/plant/gb1`` -> ``plant/gb1``), or ``gearbox``."""
    return namespace.strip("/") or "gearbox"


def spin_node(make_node: Callable[[], Node], name: str, args: Sequence[str] | None = None) -> int:
    """Create a node and spin it until Ctrl-C or SIGTERM, the way every node of the project runs.

    Returns 0 (also for Ctrl-C or SIGTERM during start-up), or 2 with one line on stderr when
    the node refuses its start-up parameters (``GearSimError`` or rclpy's
    ``ParameterException``).
    """
    return spin_nodes(lambda: [make_node()], name, args)


def create_all(makers: Sequence[Callable[[], Node]]) -> list[Node]:
    """Call each maker in turn; if one fails, destroy the nodes made so far and re-raise."""
    nodes: list[Node] = []
    try:
        for make in makers:
            nodes.append(make())
    except BaseException:
        for node in nodes:
            node.destroy_node()
        raise
    return nodes


def spin_nodes(make_nodes: Callable[[], Sequence[Node]], name: str,
               args: Sequence[str] | None = None) -> int:
    """:func:`spin_node` for several nodes in one process, spun by one single-threaded executor
    (one DDS participant and one interpreter for all of them). ``make_nodes`` must leave no node
    behind when it raises (see :func:`create_all`).

    The start-up is atomic with respect to Ctrl-C and SIGTERM: during ``rclpy.init`` and the
    creation of the nodes they only raise a flag (:func:`~gear_vibration_sim.shutdown.
    stop_on_signals`); rclpy's own handlers are installed once the nodes exist, and a stop asked
    for meanwhile returns 0 without spinning. Otherwise rclpy's handler shuts the context down
    under a node whose DDS entities are still being created, which is no clean stop.
    """
    nodes: list[Node] = []
    try:
        with stop_on_signals() as stopped:
            rclpy.init(args=None if args is None else list(args),
                       signal_handler_options=SignalHandlerOptions.NO)
            try:
                nodes = list(make_nodes())
            except (GearSimError, ParameterException) as error:
                print(f"{name}: error: {error}", file=sys.stderr)
                return 2
        if stopped:
            return 0
        install_signal_handlers(SignalHandlerOptions.ALL)
        executor = SingleThreadedExecutor()
        try:
            for node in nodes:
                executor.add_node(node)
            executor.spin()
        except RCLError:
            # SIGINT shuts the context down from the signal handler; if that lands while the
            # executor builds its wait set, rclpy raises this instead of ExternalShutdownException.
            if rclpy.ok():
                raise
        finally:
            executor.shutdown()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
