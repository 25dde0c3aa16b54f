"""Operating conditions of a real drive: slow speed wander, speed jitter and a torque that varies
within a band around the set point.

Each variation is a stationary Ornstein-Uhlenbeck process ``z`` of unit variance and correlation
time ``tau`` (``E[z(t) z(t + s)] = exp(-|s| / tau)``), sampled exactly on the engine's update grid
(``z_{k+1} = a z_k + sqrt(1 - a^2) e_k``, ``a = exp(-dt / tau)``, Gillespie 1996, Phys. Rev. E 54,
2084) and squashed into its band by ``tanh``, so the quantity never leaves the band:

    speed  = nominal speed  (1 + speed_wander_fraction tanh(z_w) + speed_jitter_fraction tanh(z_j))
    torque = nominal torque (1 + torque_band_fraction tanh(z_t))

The processes start at 0 (the run starts at the set point); they run in
:class:`~gear_vibration_sim.numerics.operating_process.OperatingProcess`. This module is pure
Python, so that the command lines' ``--help`` can state the profile's defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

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
