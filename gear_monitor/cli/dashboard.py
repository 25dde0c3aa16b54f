"""``gear-monitor dashboard``: the live web dashboard node (:mod:`gear_monitor.nodes.dashboard_node`).

The options map to the node's parameters; ``--ros-args`` reaches the node unchanged (e.g.
``-p use_sim_time:=true`` beside ``gear-monitor replay --clock``). Only the package's constants
are imported here: the node (rclpy, aiohttp, numpy) is imported when the command runs.
"""

from __future__ import annotations

import argparse
from typing import Sequence

from gear_monitor.dashboard import DEFAULT_HOST, DEFAULT_PORT


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--port", type=int, default=DEFAULT_PORT,
                        help=f"TCP port of the page (default {DEFAULT_PORT}; 0 = any free one)")
    parser.add_argument("--host", default=DEFAULT_HOST,
                        help=f"address to bind (default {DEFAULT_HOST}, this machine only; any "
                             "other is warned about: the page is then visible to the network)")
    parser.add_argument("--update-rate-hz", type=float, default=10.0,
                        help="pushes to each page per second (default 10)")
    parser.add_argument("--use-sim-time", action="store_true",
                        help="follow /clock (with gear-monitor replay --clock)")
    parser.add_argument("--baseline-file", metavar="FILE.npz",
                        help="monitor baseline whose average the page shows (default: learn one "
                             "from each stream's start)")


def run(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from rclpy.parameter import Parameter

    from gear_monitor.nodes.dashboard_node import run as run_node
    overrides = [Parameter("port", value=options.port), Parameter("host", value=options.host),
                 Parameter("update_rate_hz", value=float(options.update_rate_hz))]
    if options.use_sim_time:
        overrides.append(Parameter("use_sim_time", value=True))
    if options.baseline_file:
        overrides.append(Parameter("baseline_file", value=options.baseline_file))
    return run_node(list(argv), overrides)
