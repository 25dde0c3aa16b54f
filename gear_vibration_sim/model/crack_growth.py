"""Crack depth growing over a time interval: linear, or by a Paris-law-like power.

Paris & Erdogan (1963, "A critical analysis of crack propagation laws", J. Basic Eng. 85(4))
give the growth per load cycle ``da/dN = C (Delta K)^m``; with the stress-intensity range
``Delta K = Y Delta sigma sqrt(pi a)`` at a constant geometry factor ``Y`` and load range, and
cycles proportional to time at constant speed, this is ``da/dt = C' a^(m/2)``, whose solution
through ``a(t_0) = a_0`` and ``a(t_1) = a_1`` is

    a(t)^q = a_0^q + (a_1^q - a_0^q) (t - t_0) / (t_1 - t_0),   q = 1 - m/2   (m != 2)
    a(t)   = a_0 (a_1 / a_0)^((t - t_0) / (t_1 - t_0))                        (m = 2)

(the growth accelerates with depth: slow first, then fast). ``C'`` is fixed by the two end
depths, so the law needs only the exponent; steels have ``m`` of about 3 (Paris & Erdogan).
The crack depth here plays the part of ``a``; a constant ``Y`` ignores that the root crack's
geometry factor changes as it deepens, which is why the law is called Paris-law-like.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.validation import require_range


class GrowthLaw(enum.Enum):
    """How the depth goes from its first to its last value."""

    LINEAR = "linear"
    PARIS = "paris"


@dataclass(frozen=True)
class CrackGrowth:
    """A crack growing from ``depth_from_mm`` at ``start_s`` to ``depth_to_mm`` at ``end_s``.

    Parameters
    ----------
    start_s, end_s : float
        Interval of growth, simulated seconds since the start of the run (``0 <= start < end``).
    depth_from_mm, depth_to_mm : float
        Depths at its ends (``0 < from < to``).
    law : GrowthLaw
        Linear in time, or Paris-law-like (see the module docstring).
    paris_exponent : float
        Exponent ``m`` of the Paris law, in (0, 10]; used by ``GrowthLaw.PARIS``.
    """

    start_s: float
    end_s: float
    depth_from_mm: float
    depth_to_mm: float
    law: GrowthLaw = GrowthLaw.PARIS
    paris_exponent: float = 3.0

    def __post_init__(self) -> None:
        if not isinstance(self.law, GrowthLaw):
            raise ParameterError("law", self.law, "one of " + ", ".join(law.value for law in GrowthLaw))
        require_range("start_s", self.start_s, 0.0, unit="s")
        require_range("end_s", self.end_s, self.start_s, low_open=True, unit="s (after start_s)")
        require_range("depth_from_mm", self.depth_from_mm, 0.0, low_open=True, unit="mm")
        require_range("depth_to_mm", self.depth_to_mm, self.depth_from_mm, low_open=True,
                      unit="mm (deeper than depth_from_mm)")
        require_range("paris_exponent", self.paris_exponent, 0.0, 10.0, low_open=True)

    def depth_mm(self, time_s: float | np.ndarray) -> np.ndarray:
        """Depth at ``time_s``: 0 before ``start_s``, the law inside, ``depth_to_mm`` after."""
        t = np.asarray(time_s, dtype=np.float64)
        fraction = np.clip((t - self.start_s) / (self.end_s - self.start_s), 0.0, 1.0)
        a0, a1 = self.depth_from_mm, self.depth_to_mm
        if self.law is GrowthLaw.LINEAR:
            depth = a0 + (a1 - a0) * fraction
        elif math.isclose(self.paris_exponent, 2.0):
            depth = a0 * (a1 / a0) ** fraction
        else:
            q = 1.0 - self.paris_exponent / 2.0
            depth = (a0 ** q + (a1 ** q - a0 ** q) * fraction) ** (1.0 / q)
        return np.where(t < self.start_s, 0.0, depth)

    def steps(self, step_s: float) -> list[tuple[float, float]]:
        """``(time_s, depth_mm)`` every ``step_s`` from ``start_s`` on, the last at ``end_s``:
        the growth as a schedule of crack changes (each holds until the next)."""
        step = require_range("step_s", step_s, 0.0, self.end_s - self.start_s, low_open=True,
                             unit="s (within the growth interval)")
        count = math.ceil(round((self.end_s - self.start_s) / step, 9))
        times = np.minimum(self.start_s + step * np.arange(count + 1), self.end_s)
        return [(float(t), round(float(d), 9)) for t, d in zip(times, self.depth_mm(times))]
