"""Operating conditions of a real drive: slow speed wander, speed jitter and a torque that varies
within a band around the set point.

Each variation is a stationary Ornstein-Uhlenbeck process ``z`` of unit variance and correlation
time ``tau`` (``E[z(t) z(t + s)] = exp(-|s| / tau)``), sampled exactly on the engine's update grid
(``z_{k+1} = a z_k + sqrt(1 - a^2) e_k``, ``a = exp(-dt / tau)``, Gillespie 1996, Phys. Rev. E 54,
2084) and squashed into its band by ``tanh``, so the quantity never leaves the band:

    speed  = nominal speed  (1 + speed_wander_fraction tanh(z_w) + speed_jitter_fraction tanh(z_j))
    torque = nominal torque (1 + torque_band_fraction tanh(z_t))

The processes start at 0 (the run starts at the set point) and are drawn from their own seeded
generator, one deviate per process and update in a fixed order, so a run is reproducible and does
not depend on how it is cut into blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.validation import require_range

#: The engine holds speed and torque constant over update intervals of this length (a drive
#: controller's update period; short against every correlation time allowed below).
UPDATE_INTERVAL_S = 0.005
#: Shortest correlation time: a few update intervals, so a process is resolved by the grid.
MIN_CORRELATION_TIME_S = 4 * UPDATE_INTERVAL_S


@dataclass(frozen=True)
class OperatingProfile:
    """How speed and torque vary about their set points (all zero: they do not).

    Parameters
    ----------
    speed_wander_fraction : float
        Half width of the slow speed wander, fraction of the nominal speed, [0, 0.1].
    speed_wander_time_s : float
        Its correlation time, s, [0.02, 1000].
    speed_jitter_fraction : float
        Half width of the fast speed jitter, fraction of the nominal speed, [0, 0.05].
    speed_jitter_time_s : float
        Its correlation time, s, [0.02, 1000].
    torque_band_fraction : float
        Half width of the torque variation, fraction of the nominal torque, [0, 0.5].
    torque_time_s : float
        Its correlation time, s, [0.02, 1000].
    """

    speed_wander_fraction: float = 0.0
    speed_wander_time_s: float = 2.0
    speed_jitter_fraction: float = 0.0
    speed_jitter_time_s: float = 0.05
    torque_band_fraction: float = 0.0
    torque_time_s: float = 1.0

    def __post_init__(self) -> None:
        for name, high in (("speed_wander_fraction", 0.1), ("speed_jitter_fraction", 0.05),
                           ("torque_band_fraction", 0.5)):
            object.__setattr__(self, name, require_range(name, getattr(self, name), 0.0, high,
                                                         unit="(fraction of the nominal value)"))
        for name in ("speed_wander_time_s", "speed_jitter_time_s", "torque_time_s"):
            object.__setattr__(self, name, require_range(name, getattr(self, name), MIN_CORRELATION_TIME_S,
                                                         1000.0, unit="s"))

    @property
    def active(self) -> bool:
        """Whether anything varies."""
        return self.speed_wander_fraction > 0.0 or self.speed_jitter_fraction > 0.0 or self.torque_band_fraction > 0.0

    @property
    def speed_band_fraction(self) -> float:
        """Largest relative deviation of the speed from its set point."""
        return self.speed_wander_fraction + self.speed_jitter_fraction


#: The profile of the demo (``gear-monitor demo``): a drive holding its speed to +-0.5 % with a
#: wander over seconds and a little jitter, under a load varying by +-1 % (the monitor compares
#: synchronous averages with a baseline learned at one load, and a wider band raised WARN on the
#: demo's healthy control gearbox).
DEMO_PROFILE = OperatingProfile(speed_wander_fraction=0.005, speed_wander_time_s=2.0,
                                speed_jitter_fraction=0.0005, speed_jitter_time_s=0.05,
                                torque_band_fraction=0.01, torque_time_s=1.0)


class OperatingProcess:
    """The three processes of a profile, advanced one update at a time.

    Parameters
    ----------
    profile : OperatingProfile
    seed : int or None
        Seed of the processes' generator (independent of the engine's noise).
    """

    def __init__(self, profile: OperatingProfile, seed: int | None):
        self.profile = profile
        self._rng = np.random.default_rng(None if seed is None else [seed, 1])
        self._z = np.zeros(3)
        times = (profile.speed_wander_time_s, profile.speed_jitter_time_s, profile.torque_time_s)
        self._a = np.array([math.exp(-UPDATE_INTERVAL_S / tau) for tau in times])
        self._b = np.sqrt(1.0 - self._a ** 2)

    def factors(self) -> tuple[float, float]:
        """(speed factor, torque factor) of the current update."""
        p = self.profile
        wander, jitter, torque = np.tanh(self._z)
        return (1.0 + p.speed_wander_fraction * wander + p.speed_jitter_fraction * jitter,
                1.0 + p.torque_band_fraction * torque)

    def step(self) -> None:
        """Advance to the next update."""
        self._z = self._a * self._z + self._b * self._rng.standard_normal(3)
