"""Labelled recordings of a scenario (:mod:`gear_vibration_sim.numerics.scenario`), one task
per recording on local processes or a Dask cluster (:func:`gear_vibration_sim.parallel.worker_pool`),
and their index.

Each recording is what ``gear-sim simulate --out`` writes (:class:`~.run_writer.McapRunWriter`),
with the scenario's steps applied to the engine between blocks; its ``sim/truth`` states them.
The index, ``index.json`` in the output directory, lists each file with its labels.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import as_completed
from pathlib import Path
from typing import Callable, Sequence

from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_BLOCK_DURATION_S, samples_per_block
from gear_vibration_sim.numerics.scenario import RunSpec
from gear_vibration_sim.parallel import worker_pool

from .run_writer import McapRunWriter

INDEX_FILE = "index.json"


def write_run(spec: RunSpec, path: str | os.PathLike, *, overwrite: bool = False) -> None:
    """Simulate one run of a scenario into ``path``, the steps applied at block boundaries."""
    engine = StreamingEngine(load_gear_pair(), speed_rpm=spec.speed_rpm, torque_Nm=spec.torque_Nm,
                             noise_std=spec.noise_std, seed=spec.seed, profile=spec.profile)
    block = samples_per_block(engine.sample_rate)
    n_blocks = round(spec.duration_s / DEFAULT_BLOCK_DURATION_S)
    # (block index, action): the first block starting at or after the step's time.
    actions = sorted(
        [(_block_at(t, block, engine.sample_rate), 0, lambda c=c: engine.set_crack(c)) for t, c in spec.crack]
        + [(_block_at(t, block, engine.sample_rate), 1, lambda s=s, r=r: engine.set_speed(s, r))
           for t, s, r in spec.speed_steps]
        + [(_block_at(t, block, engine.sample_rate), 2, lambda q=q: engine.set_torque(q))
           for t, q in spec.torque_steps], key=lambda action: action[:2])
    with McapRunWriter(path, engine, frame_id="gearbox", overwrite=overwrite) as writer:
        for k in range(n_blocks):
            while actions and actions[0][0] <= k:
                actions.pop(0)[2]()
            writer.write_block(engine.advance(block))


def _block_at(time_s: float, block_samples: int, sample_rate_hz: float) -> int:
    """Index of the first block starting at or after ``time_s``."""
    return -(-round(time_s * sample_rate_hz) // block_samples)


def _write(spec: RunSpec, path: str, overwrite: bool) -> str:
    write_run(spec, path, overwrite=overwrite)
    return path


def generate(specs: Sequence[RunSpec], directory: str | os.PathLike, *, jobs: int | None = None,
             scheduler: str | None = None, overwrite: bool = False,
             progress: Callable[[int, int, str], None] | None = None) -> Path:
    """Write every run into ``directory`` on ``jobs`` processes (default: every core) and the index.

    Parameters
    ----------
    specs : sequence of RunSpec
        From :func:`~gear_vibration_sim.numerics.scenario.load_scenario`.
    directory : str or os.PathLike
        Created if missing.
    jobs : int or None
        Worker processes.
    scheduler : str or None
        Address of a Dask scheduler to run on instead (``directory`` then on a file system the
        workers share).
    overwrite : bool
        Replace existing recordings.
    progress : callable, optional
        Called with (files done, files, file name) as each recording is finished.

    Returns
    -------
    Path
        The index file.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    with worker_pool(jobs, scheduler) as pool:
        futures = [pool.submit(_write, spec, str(out / spec.file_name), overwrite) for spec in specs]
        for done, future in enumerate(as_completed(futures), 1):
            name = Path(future.result()).name
            if progress is not None:
                progress(done, len(specs), name)
    index = out / INDEX_FILE
    index.write_text(json.dumps({"recordings": [{"file": spec.file_name, **spec.labels()} for spec in specs]},
                                indent=2) + "\n", encoding="utf-8")
    return index
