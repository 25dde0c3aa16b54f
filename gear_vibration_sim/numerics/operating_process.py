"""The random processes of an :class:`~gear_vibration_sim.numerics.operating.OperatingProfile`.

They are drawn from their own seeded generator, one deviate per process and update in a fixed
order, so a run is reproducible and does not depend on how it is cut into blocks.
"""

from __future__ import annotations

import math

import numpy as np

from .operating import UPDATE_INTERVAL_S, OperatingProfile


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
