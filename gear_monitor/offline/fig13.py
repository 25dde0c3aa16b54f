"""The paper's Fig. 13: residual-signal indicators against crack grade, from simulated runs.

Ren et al. (2022, section 4.3) take the healthy signal as the regular signal, subtract it from the
signal of each fault condition and evaluate Max, Min, Peak, RMS and Variance of the residual for
crack grades 0-4: grade 0 healthy, grades 1-4 the depth series 0.5/1.0/1.5/2.0 mm at 50 deg, or the
angle series 20/30/40/50 deg at 1.0 mm. Here each condition is simulated offline, synchronously
averaged over ``revolutions`` pinion revolutions (after the start-up transient), and the residual
is that average minus the healthy average; grade 0 compares a second healthy run (another noise
seed) with the first, so it shows the floor set by the measurement noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear_monitor.detection.indicators import compute_indicators
from gear_monitor.detection.resampling import DEFAULT_POINTS_PER_REVOLUTION, RevolutionResampler
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import GearPair
from gear_vibration_sim.numerics.engine import StreamingEngine

PAPER_INDICATORS = ("max_value", "min_value", "peak", "rms", "variance")
DEPTH_SERIES_MM = (0.5, 1.0, 1.5, 2.0)      # at 50 deg
ANGLE_SERIES_DEG = (20.0, 30.0, 40.0, 50.0)  # at 1.0 mm
SETTLE_REVOLUTIONS = 4
BLOCK = 1000


@dataclass(frozen=True)
class Fig13Result:
    """Indicators per grade for both series.

    Attributes
    ----------
    channel : str
    noise_std : float
    depth, angle : dict
        ``{indicator: [grade 0, ..., grade 4]}`` for the depth and the angle series.
    """

    channel: str
    noise_std: float
    depth: dict[str, list[float]]
    angle: dict[str, list[float]]

    def as_dict(self) -> dict:
        return {"channel": self.channel, "noise_std": self.noise_std,
                "grades": [0, 1, 2, 3, 4], "depth_series_mm_at_50_deg": list(DEPTH_SERIES_MM),
                "angle_series_deg_at_1_mm": list(ANGLE_SERIES_DEG), "depth": self.depth, "angle": self.angle}

    def plot(self, ax=None):
        """Two panels as the paper's Fig. 13: indicators (normalised by their largest magnitude
        in the series) against grade, (a) depth series, (b) angle series.

        Parameters
        ----------
        ax : sequence of two matplotlib Axes, optional
            Draw into these (default: a new figure).

        Returns
        -------
        ndarray of two Axes
        """
        import matplotlib.pyplot as plt  # optional dependency, only for plotting

        axes = ax if ax is not None else plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)[1]
        for ax, series, title in ((axes[0], self.depth, "(a) crack depth 0.5-2.0 mm at 50 deg"),
                                  (axes[1], self.angle, "(b) crack angle 20-50 deg at 1.0 mm")):
            for name in PAPER_INDICATORS:
                values = np.asarray(series[name])
                scale = np.abs(values).max() or 1.0
                ax.plot(range(5), values / scale, marker="o", label=name)
            ax.set_xticks(range(5))
            ax.set_xlabel("crack grade")
            ax.set_title(title, fontsize="medium")
            ax.grid(alpha=0.3)
        axes[0].set_ylabel(f"indicator / max |indicator|  ({self.channel})")
        axes[1].legend(fontsize="small")
        return axes


def synchronous_average(pair: GearPair, crack: RootCrack | None, channel: str, revolutions: int,
                        noise_std: float, seed: int, points_per_revolution: int = DEFAULT_POINTS_PER_REVOLUTION) -> np.ndarray:
    """Time-synchronous average of ``channel`` over ``revolutions`` revolutions of an offline run."""
    engine = StreamingEngine(pair, crack=crack, noise_std=noise_std, seed=seed)
    resampler = RevolutionResampler(points_per_revolution, sample_rate_hz=engine.sample_rate)
    collected = []
    needed = revolutions + SETTLE_REVOLUTIONS
    while sum(len(batch) for batch in collected) < needed:
        block = engine.advance(BLOCK)
        batch = resampler.push(block.column("time_s"), block.column("pinion_angle_rad"), block.column(channel),
                               block.column("sample_index")).revolutions
        if len(batch):
            collected.append(batch.samples)
    return np.concatenate(collected)[SETTLE_REVOLUTIONS:needed].mean(axis=0)


def fig13(pair: GearPair, channel: str = "mesh_deflection_m", revolutions: int = 40,
          noise_std: float = 0.0) -> Fig13Result:
    """Indicators of the residual for crack grades 0-4 of both series (see the module docstring)."""
    regular = synchronous_average(pair, None, channel, revolutions, noise_std, seed=1)

    def indicators(crack: RootCrack | None) -> dict[str, float]:
        residual = synchronous_average(pair, crack, channel, revolutions, noise_std, seed=2) - regular
        return compute_indicators(residual).as_dict()

    grade0 = indicators(None)
    depth = [grade0] + [indicators(RootCrack.from_mm_deg(q, 50.0)) for q in DEPTH_SERIES_MM]
    angle = [grade0] + [indicators(RootCrack.from_mm_deg(1.0, a)) for a in ANGLE_SERIES_DEG]
    return Fig13Result(channel, noise_std,
                       {name: [g[name] for g in depth] for name in PAPER_INDICATORS},
                       {name: [g[name] for g in angle] for name in PAPER_INDICATORS})
