"""A crack that changes at given simulated times: the simulator's crack schedule.

The times are turned into sample indices once, so a change happens exactly at the first sample at
or after its time, however the run is cut into blocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.geometry import ToothProfile


@dataclass(frozen=True)
class CrackChange:
    """The crack becomes ``crack`` (``depth_mm``, ``angle_deg`` as given) just before sample
    ``sample_index``."""

    sample_index: int
    depth_mm: float
    angle_deg: float
    crack: RootCrack


def validated_crack(depth_mm: float, angle_deg: float, tooth: int, profile: ToothProfile) -> RootCrack:
    """A crack that fits the pinion tooth, else :class:`ParameterError` in the parameters' units."""
    crack = RootCrack.from_mm_deg(depth_mm, angle_deg, tooth)
    crack.check_fits(profile)
    return crack


def crack_schedule(times_s: Sequence[float], depths_mm: Sequence[float],
                   angles_deg: Sequence[float], *, default_angle_deg: float, tooth: int,
                   sample_rate_hz: float, profile: ToothProfile) -> tuple[CrackChange, ...]:
    """Validate the schedule parameters and turn them into crack changes at sample indices.

    Parameters
    ----------
    times_s : sequence of float
        Simulated times since the start of the run, non-decreasing, >= 0. The change happens at
        the first sample at or after the time.
    depths_mm : sequence of float
        Crack depth from each time on, one per time.
    angles_deg : sequence of float
        Crack angle from each time on, one per time, or empty for ``default_angle_deg``.
    default_angle_deg : float
        ``crack_angle_deg``.
    tooth : int
        ``cracked_tooth``.
    sample_rate_hz : float
    profile : ToothProfile
        Pinion tooth, to check that each crack fits.

    Raises
    ------
    ParameterError
        Naming the schedule parameter (and entry) at fault.
    """
    times, depths, angles = list(times_s), list(depths_mm), list(angles_deg)
    if len(depths) != len(times):
        raise ParameterError("crack_schedule_depths_mm", depths,
                             f"{len(times)} value(s), one per crack_schedule_times_s entry "
                             "(set the schedule parameters together, atomically)")
    if angles and len(angles) != len(times):
        raise ParameterError("crack_schedule_angles_deg", angles,
                             f"{len(times)} value(s), one per crack_schedule_times_s entry, or "
                             "none for crack_angle_deg")
    previous = 0.0
    for t in times:
        if not (math.isfinite(t) and t >= previous):
            raise ParameterError("crack_schedule_times_s", times,
                                 "non-decreasing finite times >= 0 s since the start of the run")
        previous = t
    changes = []
    for i, (t, depth) in enumerate(zip(times, depths)):
        angle = angles[i] if angles else default_angle_deg
        try:
            crack = validated_crack(depth, angle, tooth, profile)
        except ParameterError as error:
            name = {"crack_depth_mm": "crack_schedule_depths_mm",
                    "crack_angle_deg": "crack_schedule_angles_deg"}.get(error.name, error.name)
            raise ParameterError(f"{name}[{i}]", error.value, error.allowed) from None
        # round() absorbs float noise in t * rate (0.1 * 20000 is 2000.0000000000002).
        changes.append(CrackChange(math.ceil(round(t * sample_rate_hz, 6)), depth, angle, crack))
    return tuple(changes)
