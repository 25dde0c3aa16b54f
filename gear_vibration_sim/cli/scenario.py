"""``gear-sim scenario FILE --out DIR``: the labelled recordings of a scenario file, generated in
parallel (:mod:`gear_vibration_sim.messages.scenario_run`).

Light module: the scenario parser, the engine and the writer load in :func:`run`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from gear_vibration_sim.validation import require_int

from .commands import Command, add_scheduler_option

HELP = "labelled recordings of a scenario file, generated on every core"
DESCRIPTION = """\
Reads a YAML scenario (runs with their duration, seeds, operating point, crack, speed and torque
steps; format: gear_vibration_sim/numerics/scenario.py, examples in config/scenarios/) and writes
one .mcap per run and seed into DIR, with the ground truth on sim/truth, and DIR/index.json
listing each file and its labels. 'gear-monitor score DIR' scores a detector on them."""
EPILOG = """\
examples:
  gear-sim scenario config/scenarios/smoke.yaml --out /tmp/suite
  gear-sim scenario my.yaml --out suite/ --jobs 2 --overwrite
  gear-sim scenario my.yaml --out /shared/suite --scheduler tcp://10.0.0.5:8786"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE.yaml", help="scenario file")
    parser.add_argument("--out", required=True, metavar="DIR", help="directory of the recordings")
    parser.add_argument("--jobs", type=int, default=None, metavar="N",
                        help="worker processes (default: one per core)")
    add_scheduler_option(parser)
    parser.add_argument("--overwrite", action="store_true", help="replace existing recordings")


def run(options: argparse.Namespace, argv: Sequence[str]) -> int:
    from gear_vibration_sim.messages.scenario_run import generate
    from gear_vibration_sim.numerics.scenario import load_scenario

    jobs = None if options.jobs is None else require_int("--jobs", options.jobs, 1)
    specs = load_scenario(options.file)

    def progress(done: int, total: int, name: str) -> None:
        if not sys.stderr.isatty():
            return
        filled = 30 * done // total
        sys.stderr.write(f"\rscenario [{'#' * filled}{'.' * (30 - filled)}] {done}/{total} {name:<40}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    index = generate(specs, options.out, jobs=jobs, scheduler=options.scheduler, overwrite=options.overwrite,
                     progress=progress)
    print(f"{len(specs)} recordings in {options.out}, index {index}")
    return 0


COMMAND = Command(HELP, add_arguments, run, EPILOG, DESCRIPTION)
