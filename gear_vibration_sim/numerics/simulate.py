"""Offline simulation: run the streaming engine for a duration and summarise the response.

The result object carries the samples and the figures ``gear-sim simulate --json`` reports, and
draws the time-domain response as the paper's Figs. 10-12.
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
from .limits import DEFAULT_BLOCK_DURATION_S, check_offline_duration_s

#: Start-up transient excluded from the peak figures (the run starts at static equilibrium and
#: the mesh modes decay within about a millisecond at xi = 0.07).
DEFAULT_TRANSIENT_S = 0.01


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Samples of an offline run and its settings.

    Attributes
    ----------
    columns : ndarray, shape (n, len(CHANNELS))
    velocities : ndarray, shape (n, 6)
    sample_rate : float
    crack : RootCrack or None
    speed_rpm, torque_Nm, noise_std : float
    pinion_teeth : int
    steps : int
        Internal integration steps taken.
    wall_s : float
        Wall-clock time of the integration.
    transient_s : float
        Leading time left out of the peak figures.
    """

    columns: np.ndarray
    velocities: np.ndarray = field(repr=False)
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
        return self.columns.shape[0] / self.sample_rate

    def _settled(self) -> slice:
        return slice(min(int(round(self.transient_s * self.sample_rate)), self.columns.shape[0] - 1), None)

    def mesh_residual(self, name: str = "mesh_deflection_m") -> np.ndarray:
        """The channel minus its mesh-synchronous average (the regular meshing vibration),
        leaving what does not repeat every tooth: the crack's once-per-revolution impacts."""
        values = self.column(name)
        period = 2.0 * math.pi / self.pinion_teeth
        bins = 64
        phase_bin = np.minimum((np.mod(self.column("pinion_angle_rad"), period) / period * bins).astype(int), bins - 1)
        settled = self._settled()
        counts = np.bincount(phase_bin[settled], minlength=bins)
        means = np.bincount(phase_bin[settled], weights=values[settled], minlength=bins) / np.maximum(counts, 1)
        return values - means[phase_bin]

    def impact_period_s(self) -> float:
        """Dominant repetition period of the crack impacts (s), 0 for a healthy pinion.

        The autocorrelation of the mesh residual (:meth:`mesh_residual`), searched from two mesh
        periods to half the run.
        """
        if self.crack is None:
            return 0.0
        residual = self.mesh_residual()[self._settled()]
        residual = residual - residual.mean()
        n = residual.size
        spectrum = np.fft.rfft(residual, 2 * n)
        autocorr = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
        mesh_period_s = 60.0 / (self.speed_rpm * self.pinion_teeth)
        low = int(math.ceil(2 * mesh_period_s * self.sample_rate))
        high = n // 2
        if high <= low:
            return 0.0
        lag = low + int(np.argmax(autocorr[low:high]))
        return lag / self.sample_rate

    def as_dict(self) -> dict:
        """Figures of ``gear-sim simulate --json`` (SI; after the transient)."""
        settled = self._settled()
        return {
            "max_mesh_displacement_m": float(self.column("mesh_deflection_m")[settled].max()),
            "max_abs_pinion_y_m": float(np.abs(self.column("pinion_y_m")[settled]).max()),
            "rms_pinion_y_acc_m_s2": float(np.sqrt(np.mean(self.column("pinion_y_acc_m_s2")[settled] ** 2))),
            "impact_period_s": self.impact_period_s(),
            "pinion_revolution_s": 60.0 / self.speed_rpm,
            "samples": int(self.columns.shape[0]),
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

        if ax is None:
            _, ax = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
        start = self._settled().start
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
        progress: Callable[[float], None] | None = None) -> SimulationResult:
    """Advance ``engine`` by ``duration_s`` in blocks and collect the samples.

    Parameters
    ----------
    engine : StreamingEngine
    duration_s : float
        Simulated duration, (0, 3600] s and at most ``limits.MAX_OFFLINE_SAMPLES`` samples.
    block_samples : int or None
        Samples per engine call (the result does not depend on it); ``None``: the node's block,
        ``DEFAULT_BLOCK_DURATION_S`` of samples.
    transient_s : float
        Leading time excluded from the peak figures.
    on_block : callable, optional
        Called with every block (e.g. to write it to MCAP).
    progress : callable, optional
        Called with the fraction done after every block.
    """
    duration_s = check_offline_duration_s(duration_s, engine.sample_rate)
    total = max(1, int(round(duration_s * engine.sample_rate)))
    if block_samples is None:
        block_samples = max(1, round(DEFAULT_BLOCK_DURATION_S * engine.sample_rate))
    # Filled in place: collecting blocks and concatenating them would hold every sample twice.
    columns = np.empty((total, len(CHANNEL_NAMES)))
    velocities = np.empty((total, len(VELOCITY_NAMES)))
    steps_before = engine.internal_steps
    start = time.perf_counter()
    done = 0
    while done < total:
        block = engine.advance(min(block_samples, total - done))
        columns[done:done + len(block)] = block.columns
        velocities[done:done + len(block)] = block.velocities
        done += len(block)
        if on_block is not None:
            on_block(block)
        if progress is not None:
            progress(done / total)
    wall = time.perf_counter() - start
    return SimulationResult(
        columns=columns, velocities=velocities,
        sample_rate=engine.sample_rate, crack=engine.crack, speed_rpm=engine.speed_rpm,
        torque_Nm=engine.torque_Nm, noise_std=engine.noise_std,
        pinion_teeth=engine.dynamics.pinion_teeth, steps=engine.internal_steps - steps_before,
        wall_s=wall, transient_s=transient_s)
