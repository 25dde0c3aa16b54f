"""How the project's nodes run and stop: :func:`spin_node` runs a node until Ctrl-C or SIGTERM,
the way every node of the project runs.

The whole run is inside :func:`gear_vibration_sim.shutdown.stop_on_signals`: SIGINT and SIGTERM
only raise a flag, which the spin loop looks at between two executor waits (at most
:data:`SPIN_POLL_S` apart), and then the main thread destroys the nodes and shuts rclpy down, in
that order. rclpy's own handlers are never installed. They shut the context down from rclpy's
signal-handling thread while the main thread may be creating DDS entities, publishing or
building a wait set; that raised an exception in whatever ran, and on a busy machine it
occasionally crashed the process (SIGSEGV) instead of stopping it.

The executor is rclpy's ``EventsExecutor`` (``rclpy.experimental``, in Jazzy since rclpy
7.1.4): it dispatches each ready entity from C++, where the ``SingleThreadedExecutor`` rebuilds
its wait set in Python on every wake, walking every entity of every node it spins. That cost
grows with the entities, so with the nodes of a fleet in one process (``--gearboxes N``) it was
the larger part of the process's CPU (README, "Fleet scale"). It does not pass message info to
callbacks, which none of these nodes asks for (the recorder, which needs it, takes its messages
itself: ``gear_monitor/nodes/recorder.py``).
"""

from __future__ import annotations

import sys
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.shutdown import stop_on_signals

#: Longest an executor waits before the stop flag is looked at again, s.
SPIN_POLL_S = 0.1


def default_gearbox_name(namespace: str) -> str:
    """The namespace without its leading slash (``/plant/gb1`` -> ``plant/gb1``), or ``gearbox``."""
    return namespace.strip("/") or "gearbox"


def spin_until(executor: Executor, keep_going: Callable[[], bool]) -> None:
    """Spin ``executor`` while ``keep_going()`` and rclpy are ok, looking at both at least every
    :data:`SPIN_POLL_S`."""
    while keep_going() and rclpy.ok():
        executor.spin_once(timeout_sec=SPIN_POLL_S)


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
    """:func:`spin_node` for several nodes in one process, spun by one ``EventsExecutor`` (one
    DDS participant, one interpreter and one thread for all of them). ``make_nodes`` must leave no
    node behind when it raises (see :func:`create_all`). A stop asked for during start-up returns
    0 once the nodes exist, without spinning.
    """
    nodes: list[Node] = []
    with stop_on_signals() as stopped:
        rclpy.init(args=None if args is None else list(args),
                   signal_handler_options=SignalHandlerOptions.NO)
        try:
            try:
                nodes = list(make_nodes())
            except (GearSimError, ParameterException) as error:
                print(f"{name}: error: {error}", file=sys.stderr)
                return 2
            executor = EventsExecutor()
            try:
                for node in nodes:
                    executor.add_node(node)
                spin_until(executor, lambda: not stopped)
            finally:
                executor.shutdown()
        finally:
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown()
    return 0
