"""Tooth geometry: involute flank plus the trochoid fillet cut by the rack cutter's tip radius.

The tooth is described in its own frame: the tooth centre line is the radial axis, ``y`` is the
distance from the gear centre along it and ``h`` the half thickness of the tooth (distance of the
flank from the centre line) at that height. The profile runs from the root of the fillet
(paper Fig. 1, point D) over the fillet-involute junction (C) to the tip (B).

Fillet (transition curve CD), paper eqs. (1)-(5), the standard generated-trochoid form
(Litvin & Fuentes, *Gear Geometry and Applied Theory*, 2004, ch. 5; Chen & Shao 2013)::

    x = R_d sin(phi) - (a_1 / sin(gamma) + R_rho) cos(gamma - phi)
    y = R_d cos(phi) - (a_1 / sin(gamma) + R_rho) sin(gamma - phi)
    phi = (a_1 / tan(gamma) + b_1) / R_d,     alpha_0 <= gamma <= pi / 2

with ``a_1 = (h_a* + c*) m - R_rho`` (eq. 3) and ``b_1 = pi m / 4 + a_1 tan(alpha_0) +
R_rho / cos(alpha_0)``, which is eq. (4) for the full-round tip ``R_rho = c* m / (1 - sin alpha_0)``
(eq. 2) and holds for any smaller tip radius as well. At ``gamma = alpha_0`` the curve meets the
involute (the form circle); at ``gamma = pi / 2`` it meets the root circle.

Involute flank (BC), eq. (18) second line: a point of pressure angle ``a`` at radius
``r_b / cos(a)`` lies at the polar angle ``alpha_2 - inv(a)`` from the centre line, with
``alpha_2 = pi / (2 z) + inv(alpha_0)`` the half tooth angle on the base circle.

Both cases of the root circle, below the base circle (``z < 42`` for standard teeth, as for the
paper's pair) and above it, are the same construction: the involute starts at the form circle
``gamma = alpha_0``, which lies above the base circle in either case for an unshifted tooth
without undercut.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import GearPair, Wheel

#: Points on the fillet and on the involute of the tabulated profile. The section integrals of
#: ``stiffness.py`` converge to < 1e-6 relative with these (see tests/test_stiffness.py).
FILLET_POINTS = 801
INVOLUTE_POINTS = 1601


def involute_function(angle: np.ndarray | float) -> np.ndarray | float:
    """inv(a) = tan(a) - a."""
    return np.tan(angle) - angle


@dataclass(frozen=True, eq=False)
class ToothProfile:
    """Tabulated tooth profile of one wheel, from the root of the fillet to the tip.

    Attributes
    ----------
    teeth : int
        Number of teeth z.
    pitch_radius, base_radius, root_radius, tip_radius, form_radius : float
        Radii in m; the form radius is where the fillet meets the involute (point C).
    half_angle_base : float
        alpha_2 = pi / (2 z) + inv(alpha_0), the half tooth angle on the base circle in rad.
    root_half_angle : float
        theta_f, the polar half angle of the tooth where the fillet meets the root circle in rad
        (Sainsot et al. 2004, Fig. 2 of the paper).
    y, h : ndarray
        Height along the tooth centre line (from the gear centre) and half thickness, in m,
        ``y`` strictly increasing. ``y[0]`` is the root of the fillet (the cantilever's clamped
        section, ``x = 0`` of eqs. 7-9), ``y[form_index]`` the point C.
    form_index : int
        Index of point C in ``y`` and ``h``.
    """

    teeth: int
    pitch_radius: float
    base_radius: float
    root_radius: float
    tip_radius: float
    form_radius: float
    half_angle_base: float
    root_half_angle: float
    y: np.ndarray
    h: np.ndarray
    form_index: int

    @property
    def root_height(self) -> float:
        """Height y of the clamped root section (x = 0 of eqs. 7-9) in m."""
        return float(self.y[0])

    @property
    def form_height(self) -> float:
        """Height y of the fillet-involute junction C in m."""
        return float(self.y[self.form_index])

    @property
    def form_half_thickness(self) -> float:
        """Half thickness at C in m (the paper's ``R_b sin(alpha_2)`` for ``z < 42``)."""
        return float(self.h[self.form_index])

    def half_thickness(self, y: np.ndarray | float) -> np.ndarray:
        """Half thickness h(y) of the tooth at heights ``y`` (m), interpolated on the table."""
        return np.interp(y, self.y, self.h)

    def contact_point(self, alpha1: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Height and half thickness of the involute point loaded at angle ``alpha1``.

        ``alpha1`` is the angle between the line of action and the normal to the tooth centre
        line; the roll angle of the contact point is ``alpha1 + alpha2``, so (paper, below
        eq. 5) ``h = R_b [(alpha1 + alpha2) cos(alpha1) - sin(alpha1)]`` and the height is
        ``R_b [(alpha1 + alpha2) sin(alpha1) + cos(alpha1)]``.
        """
        alpha1 = np.asarray(alpha1, dtype=float)
        roll = alpha1 + self.half_angle_base
        height = self.base_radius * (roll * np.sin(alpha1) + np.cos(alpha1))
        half = self.base_radius * (roll * np.cos(alpha1) - np.sin(alpha1))
        return height, half

    def alpha1_at_radius(self, radius: np.ndarray | float) -> np.ndarray:
        """Load angle alpha1 of the involute point at ``radius`` (m): tan(a_r) - alpha2."""
        radius = np.asarray(radius, dtype=float)
        return np.sqrt((radius / self.base_radius) ** 2 - 1.0) - self.half_angle_base


def tooth_profile(pair: GearPair, wheel: Wheel) -> ToothProfile:
    """Generate the tooth profile of ``wheel`` cut by the pair's rack cutter.

    Parameters
    ----------
    pair : GearPair
        Module, pressure angle, rack coefficients.
    wheel : Wheel
        The pinion or the gear of ``pair``.

    Returns
    -------
    ToothProfile
    """
    m = pair.module
    alpha0 = pair.pressure_angle
    z = wheel.teeth
    pitch_radius = 0.5 * m * z
    base_radius = pitch_radius * math.cos(alpha0)
    dedendum = (pair.addendum_coefficient + pair.clearance_coefficient) * m
    root_radius = pitch_radius - dedendum
    tip_radius = pitch_radius + pair.addendum_coefficient * m
    half_angle_base = math.pi / (2 * z) + float(involute_function(alpha0))

    tip_fillet = pair.cutter_tip_radius_coefficient * m             # R_rho
    a1 = dedendum - tip_fillet                                      # eq. (3)
    b1 = math.pi * m / 4 + a1 * math.tan(alpha0) + tip_fillet / math.cos(alpha0)  # eq. (4)

    # Fillet from the root (gamma = pi/2) up to C (gamma = alpha_0), eqs. (1) and (5). Points are
    # spaced evenly in gamma, which crowds them near the root where h(y) turns fastest.
    gamma = np.linspace(math.pi / 2, alpha0, FILLET_POINTS)
    phi = (a1 / np.tan(gamma) + b1) / pitch_radius
    reach = a1 / np.sin(gamma) + tip_fillet
    fillet_h = pitch_radius * np.sin(phi) - reach * np.cos(gamma - phi)
    fillet_y = pitch_radius * np.cos(phi) - reach * np.sin(gamma - phi)
    form_radius = float(math.hypot(fillet_h[-1], fillet_y[-1]))

    # Involute from C to the tip, eq. (18), evenly in radius.
    radius = np.linspace(form_radius, tip_radius, INVOLUTE_POINTS)
    pressure = np.arccos(base_radius / radius)
    polar = half_angle_base - involute_function(pressure)
    involute_h = radius * np.sin(polar)
    involute_y = radius * np.cos(polar)

    y = np.concatenate([fillet_y, involute_y[1:]])
    h = np.concatenate([fillet_h, involute_h[1:]])
    if not np.all(np.diff(y) > 0):
        raise ValueError(f"{wheel.name}: generated tooth profile folds back (undercut); "
                         "the potential-energy model needs a profile monotonic in height")
    return ToothProfile(
        teeth=z, pitch_radius=pitch_radius, base_radius=base_radius, root_radius=root_radius,
        tip_radius=tip_radius, form_radius=form_radius, half_angle_base=half_angle_base,
        root_half_angle=float(phi[0]), y=y, h=h, form_index=FILLET_POINTS - 1)
