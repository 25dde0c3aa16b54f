"""Offline simulation: run the streaming engine for a duration and summarise the response.

The result object carries the figures ``gear-sim simulate --json`` reports
(:mod:`.run_summary`), the samples unless the run was told not to keep them, and draws the
time-domain response as the paper's Figs. 10-12.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gear_vibration_sim.model.crack import RootCrack

from .channels import CHANNEL_INDEX, CHANNEL_NAMES
from .engine import VELOCITY_NAMES, SimulationBlock, StreamingEngine
from .limits import check_offline_duration_s, samples_per_block
from .run_summary import RunSummary

#: Start-up transient excluded from the peak figures (the run starts at static equilibrium and
#: the mesh modes decay within about a millisecond at xi = 0.07).
DEFAULT_TRANSIENT_S = 0.01


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Figures of an offline run, its settings and, when kept, its samples.

    Attributes
    ----------
    columns : ndarray, shape (n, len(CHANNELS))
        The samples; no rows when the run did not keep them.
    velocities : ndarray, shape (n, 6)
        Likewise.
    figures : dict
        :meth:`RunSummary.as_dict <gear_vibration_sim.numerics.run_summary.RunSummary.as_dict>`
        of the run.
    samples : int
        Samples simulated.
    sample_rate : float
    crack : RootCrack or None
    speed_rpm, torque_Nm, noise_std : float
    pinion_teeth : int
    steps : int
        Internal integration steps taken.
    wall_s : float
        Wall-clock time of the integration.
    transient_s : float
        Leading time left out of the figures.
    """

    columns: np.ndarray
    velocities: np.ndarray = field(repr=False)
    figures: dict
    samples: int
    sample_rate: float
    crack: RootCrack | None
    speed_rpm: float
    torque_Nm: float
    noise_std: float
    pinion_teeth: int
    steps: int
    wall_s: float
    transient_s: float = DEFAULT_TRANSIENT_S

    def column(self, name: str) -> np.ndarray:
        """One channel by name (``channels.CHANNEL_NAMES``)."""
        return self.columns[:, CHANNEL_INDEX[name]]

    @property
    def time(self) -> np.ndarray:
        return self.column("time_s")

    @property
    def duration_s(self) -> float:
        return self.samples / self.sample_rate

    def impact_period_s(self) -> float:
        """Dominant repetition period of the crack impacts (s), 0 for a healthy pinion (see
        :mod:`~gear_vibration_sim.numerics.run_summary`)."""
        return self.figures["impact_period_s"]

    def as_dict(self) -> dict:
        """Figures of ``gear-sim simulate --json`` (SI; after the transient)."""
        return {
            **self.figures,
            "pinion_revolution_s": 60.0 / self.speed_rpm,
            "samples": self.samples,
            "steps": int(self.steps),
            "wall_s": self.wall_s,
            "realtime_factor": self.duration_s / self.wall_s if self.wall_s > 0 else math.inf,
        }

    def plot(self, ax=None, label: str | None = None, revolutions: float = 2.0):
        """Time-domain response as the paper's Figs. 10-12: mesh deflection delta (top) and pinion
        acceleration along the line of action (bottom) over ``revolutions`` pinion revolutions after
        the transient.

        Returns
        -------
        ndarray of two Axes
        """
        import matplotlib.pyplot as plt  # optional dependency, only for plotting

        if len(self.columns) == 0:
            raise ValueError("plot: the run kept no samples (simulate.run(..., keep_samples=True))")
        if ax is None:
            _, ax = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
        start = min(int(round(self.transient_s * self.sample_rate)), len(self.columns) - 1)
        stop = start + int(round(revolutions * 60.0 / self.speed_rpm * self.sample_rate))
        t = self.time[start:stop]
        ax[0].plot(t, self.column("mesh_deflection_m")[start:stop], lw=0.8, label=label)
        ax[0].set_ylabel("mesh deflection delta [m]")
        ax[1].plot(t, self.column("pinion_y_acc_m_s2")[start:stop], lw=0.6, label=label)
        ax[1].set_ylabel("pinion y acceleration [m/s^2]")
        ax[1].set_xlabel("time [s]")
        if label is not None:
            ax[0].legend(fontsize="small", loc="upper right")
        return ax


def run(engine: StreamingEngine, duration_s: float, *, block_samples: int | None = None,
        transient_s: float = DEFAULT_TRANSIENT_S,
        on_block: Callable[[SimulationBlock], None] | None = None,
        progress: Callable[[float], None] | None = None,
        keep_samples: bool = True) -> SimulationResult:
    """Advance ``engine`` by ``duration_s`` in blocks, summarise them and collect the samples.

    Parameters
    ----------
    engine : StreamingEngine
    duration_s : float
        Simulated duration, (0, 3600] s; at most ``limits.MAX_OFFLINE_SAMPLES`` samples if they
        are kept.
    block_samples : int or None
        Samples per engine call (the result does not depend on it); ``None``: the node's block,
        ``DEFAULT_BLOCK_DURATION_S`` of samples.
    transient_s : float
        Leading time excluded from the peak figures.
    on_block : callable, optional
        Called with every block (e.g. to write it to MCAP).
    progress : callable, optional
        Called with the fraction done after every block.
    keep_samples : bool
        Whether the result holds every sample (for :meth:`SimulationResult.plot` and analysis);
        without them a run needs no memory per sample (the figures are accumulated per block).
    """
    duration_s = check_offline_duration_s(duration_s, engine.sample_rate, keep_samples=keep_samples)
    total = max(1, int(round(duration_s * engine.sample_rate)))
    if block_samples is None:
        block_samples = samples_per_block(engine.sample_rate)
    kept = total if keep_samples else 0
    # Filled in place: collecting blocks and concatenating them would hold every sample twice.
    columns = np.empty((kept, len(CHANNEL_NAMES)))
    velocities = np.empty((kept, len(VELOCITY_NAMES)))
    summary = RunSummary(sample_rate=engine.sample_rate, speed_rpm=engine.speed_rpm,
                         pinion_teeth=engine.dynamics.pinion_teeth, cracked=engine.crack is not None,
                         transient_s=transient_s)
    steps_before = engine.internal_steps
    start = time.perf_counter()
    done = 0
    while done < total:
        block = engine.advance(min(block_samples, total - done))
        if keep_samples:
            columns[done:done + len(block)] = block.columns
            velocities[done:done + len(block)] = block.velocities
        summary.add(block.columns)
        done += len(block)
        if on_block is not None:
            on_block(block)
        if progress is not None:
            progress(done / total)
    wall = time.perf_counter() - start
    return SimulationResult(
        columns=columns, velocities=velocities, figures=summary.as_dict(), samples=total,
        sample_rate=engine.sample_rate, crack=engine.crack, speed_rpm=engine.speed_rpm,
        torque_Nm=engine.torque_Nm, noise_std=engine.noise_std,
        pinion_teeth=engine.dynamics.pinion_teeth, steps=engine.internal_steps - steps_before,
        wall_s=wall, transient_s=transient_s)
