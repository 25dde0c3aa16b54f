"""Straight tooth-root crack and the tooth sections it weakens (paper section 2.2, eqs. 19-22).

Model (Tian 2004; Chen & Shao 2011, whose straight-crack form the paper adopts): the crack is a
straight line of depth ``q_c`` from its mouth on the loaded flank, at an angle ``upsilon`` to the
tooth centre line, uniform across the face width. Its tip lies ``q_c sin(upsilon)`` closer to the
centre line than the mouth, at half width ``h_q = h_M - q_c sin(upsilon)`` (the paper's
``h_a = R_b sin(alpha_2) - q_c sin(upsilon)``). Every section whose intact half width ``h_x``
exceeds ``h_q`` loses the material beyond the crack tip on the cracked side, so its area and
moment of inertia are those of a section ``h_q + h_x`` thick (eqs. 19-20); sections narrower than
``h_q`` (``x > d_v``) are intact, and when the contact point is below ``d_v`` the whole loaded
part of the tooth is weakened (eqs. 21-22).

How the equations are read where they are ambiguous (the paper's tooth has a fillet below the
involute, Tian's tooth does not):

* The crack mouth is point C, where the fillet meets the involute. For ``z < 42`` its half width
  is the paper's ``R_b sin(alpha_2)`` to 0.01 % (the form circle lies just above the base
  circle); for a root circle above the base circle it is the first point of the involute.
* The weakened zone is a configuration choice (``GearPair.crack_zone``, see
  :meth:`RootCrack.section_thickness`): by default it runs from the level of the crack tip,
  ``q_c cos(upsilon)`` below the mouth (clipped at the root section), up to ``d_v``; the
  paper's "all ``x <= d_v``" read literally thins every section from the root up.
* The fillet-foundation term (eqs. 11-14) and the Hertz term are unchanged by the crack, as in
  the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.validation import require_choice, require_int, require_range

from .geometry import ToothProfile
from .params import CRACK_ZONES


@dataclass(frozen=True)
class RootCrack:
    """A straight root crack on one pinion tooth.

    Parameters
    ----------
    depth : float
        Crack depth q_c in m (0 = healthy).
    angle : float
        Crack angle upsilon between crack and tooth centre line in rad, (0, pi/2].
    tooth : int
        Index of the cracked pinion tooth; tooth ``i`` enters the mesh at pinion angle
        ``i * 2 pi / z_pinion``.
    """

    depth: float
    angle: float
    tooth: int = 0

    def __post_init__(self) -> None:
        require_range("crack_depth", self.depth, 0.0, unit="m")
        require_range("crack_angle", self.angle, 0.0, math.pi / 2, low_open=True, unit="rad")
        require_int("cracked_tooth", self.tooth, 0)

    @classmethod
    def from_mm_deg(cls, depth_mm: float, angle_deg: float, tooth: int = 0) -> "RootCrack":
        """Crack from depth in mm and angle in degrees (the paper's units), errors in those units."""
        require_range("crack_depth_mm", depth_mm, 0.0, unit="mm")
        require_range("crack_angle_deg", angle_deg, 0.0, 90.0, low_open=True, unit="deg")
        return cls(depth_mm * 1e-3, math.radians(angle_deg), tooth)

    @property
    def depth_mm(self) -> float:
        """Depth in mm."""
        return self.depth * 1e3

    @property
    def angle_deg(self) -> float:
        """Angle in degrees."""
        return math.degrees(self.angle)

    @property
    def is_healthy(self) -> bool:
        """True for a zero-depth crack."""
        return self.depth == 0.0

    def max_depth(self, profile: ToothProfile) -> float:
        """Deepest crack (m) at this angle: its tip stays on the cracked side of the centre line,
        and it is no longer than the tooth is high (root to tip), beyond which a crack at a small
        angle would run through the rim and is no tooth-root crack of eqs. (19)-(22)."""
        whole_depth = float(profile.y[-1] - profile.y[0])
        return min(profile.form_half_thickness / math.sin(self.angle), whole_depth)

    def check_fits(self, profile: ToothProfile) -> None:
        """Raise :class:`ParameterError` if the crack reaches beyond the tooth centre line or the
        cracked tooth does not exist."""
        require_int("cracked_tooth", self.tooth, 0, profile.teeth - 1)
        limit = self.max_depth(profile)
        if self.depth > limit:
            raise ParameterError(
                "crack_depth_mm", round(self.depth_mm, 6),
                f"[0, {limit * 1e3:.4g}] mm at {self.angle_deg:g} deg (the tip must not pass "
                "the tooth centre line, and the crack is at most as long as the tooth is high)")

    def section_thickness(self, profile: ToothProfile, zone: str = "tip_level") -> np.ndarray:
        """Effective section thickness (``h_left + h_right``, m) at every ``profile.y``.

        ``2 h_x`` where intact, ``h_q + h_x`` in the weakened zone (eqs. 19-22).

        Parameters
        ----------
        profile : ToothProfile
        zone : str
            Which sections are weakened (``params.CRACK_ZONES``, set by ``GearPair.crack_zone``):

            * ``"tip_level"`` (default): those from the level of the crack tip up to ``d_v``.
              Material below the crack tip is still attached on both sides, so those sections
              carry their full width, and the weakening vanishes with the crack: as
              ``q_c -> 0`` the tooth tends to the healthy one.
            * ``"literal"``: every section from the root up to ``d_v`` (eqs. 19-20 as
              printed, for all ``x <= d_v``). On the paper's tooth, whose fillet is wider than
              ``2 h_M``, this also thins the fillet below the crack tip, by ``h_x - h_M`` even
              for a vanishing crack, so the stiffness jumps down at the first crack.

            A zero-depth crack is the healthy tooth under either reading.
        """
        self.check_fits(profile)
        thickness = 2.0 * profile.h
        if self.is_healthy:
            return thickness
        tip_half_width = profile.form_half_thickness - self.depth * math.sin(self.angle)
        weakened = profile.h > tip_half_width
        if require_choice("crack_zone", zone, CRACK_ZONES) == "tip_level":
            tip_height = profile.form_height - self.depth * math.cos(self.angle)
            weakened &= profile.y >= tip_height
        thickness[weakened] = profile.h[weakened] + tip_half_width
        return thickness
