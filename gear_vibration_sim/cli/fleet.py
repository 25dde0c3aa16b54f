"""The fleet options of ``gear-sim run`` and ``gear-monitor monitor``: ``--gearboxes N`` nodes in
one process, gearbox k in ``/gearboxK``, and ``--first-gearbox K`` to start the numbering
elsewhere, so that a fleet's nodes can be spread over several processes (one per core)."""

from __future__ import annotations

import argparse
from typing import Sequence

from gear_vibration_sim.errors import GearSimError
from gear_vibration_sim.numerics.limits import MAX_FLEET_GEARBOXES, MAX_GEARBOX_NUMBER
from gear_vibration_sim.validation import require_int

from .ros_args import check_fleet_ros_args


def add_fleet_arguments(parser: argparse.ArgumentParser, gearboxes_help: str) -> None:
    """``--gearboxes N`` (help ``gearboxes_help``) and ``--first-gearbox K``."""
    parser.add_argument("--gearboxes", type=int, default=None, metavar="N", help=gearboxes_help)
    parser.add_argument(
        "--first-gearbox", type=int, default=None, metavar="K",
        help=f"with --gearboxes N: gearboxes K .. K+N-1 (/gearboxK ...), 1 to "
             f"{MAX_GEARBOX_NUMBER}, to spread a fleet over processes (default 1)")


def fleet_numbers(options: argparse.Namespace, argv: Sequence[str]) -> range | None:
    """The gearbox numbers the options ask for, or None for one node in the namespace of
    ``-r __ns:=``.

    Raises
    ------
    ParameterError
        ``--gearboxes`` or ``--first-gearbox`` out of range.
    GearSimError
        ``--first-gearbox`` without ``--gearboxes``, or ``-r __ns:=`` beside them.
    """
    gearboxes, first = options.gearboxes, options.first_gearbox
    if gearboxes is None:
        if first is not None:
            raise GearSimError(f"--first-gearbox {first} needs --gearboxes N")
        return None
    require_int("--gearboxes", gearboxes, 1, MAX_FLEET_GEARBOXES)
    first = 1 if first is None else first
    require_int("--first-gearbox", first, 1, MAX_GEARBOX_NUMBER - gearboxes + 1)
    check_fleet_ros_args(gearboxes, argv)
    return range(first, first + gearboxes)
