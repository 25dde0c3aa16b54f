"""Time-varying mesh stiffness (TVMS) by the potential-energy method (paper section 2).

Each tooth is a non-uniform cantilever clamped at the root of its fillet (``x = 0``) and loaded at
the contact point, at angle ``alpha1`` to the normal of its centre line. Its compliances are

* bending, eq. (7):  ``1/K_b = int_0^d [(d - x) cos a1 - h sin a1]^2 / (E I_x) dx``
* shear, eq. (8):    ``1/K_s = int_0^d 1.2 cos^2 a1 / (G A_x) dx``
* axial, eq. (9):    ``1/K_a = int_0^d sin^2 a1 / (E A_x) dx``
* fillet foundation, eqs. (11)-(14), Sainsot, Velex & Duverger (2004)

with ``A_x = 2 h_x L`` and ``I_x = (2 h_x)^3 L / 12`` (eqs. 16-17; eqs. 19-22 for a cracked
tooth), and the Hertz contact compliance ``1/K_h = 4 (1 - nu^2) / (pi E L)`` (eq. 10). One tooth
pair is all of these in series (eq. 23); the pairs in contact act in parallel (eq. 24) and share
the load in proportion to their stiffness (LSR, eq. 25).

Fast evaluation: expanding the square in eq. (7) with ``A = d cos a1 - h sin a1``, ``B = cos a1``
gives ``1/K_b = (A^2 J_0(d) - 2 A B J_1(d) + B^2 J_2(d)) / E`` with the cumulative section
integrals ``J_n(d) = int_0^d x^n / I_x dx``, and eqs. (8)-(9) need only ``int_0^d dx / A_x``.
These four running integrals are tabulated once per tooth state (healthy, cracked), so every
contact position costs a few interpolations instead of three quadratures.

Fillet-foundation coefficients (eq. 12, Table 1): the values of Sainsot et al. (2004), as
reproduced by Chaari, Fakhfakh & Haddar (2009) and used by ROSS. The paper's Table 1, as printed,
differs in four places, which we read as typos: L* B = -1.9956e-3 (-1.9986e-3), L* C = -2.3105e-4
(-2.3015e-4), M* C = -8.3431e-4 (-83.431e-4) and P* B = 188.50e-3 (185.50e-3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from gear_vibration_sim.errors import ParameterError

from .crack import RootCrack
from .geometry import ToothProfile, tooth_profile
from .params import GearPair, Wheel

#: Sainsot et al. (2004) coefficients of X* = A/theta_f^2 + B h_f^2 + C h_f/theta_f + D/theta_f
#: + E h_f + F (eq. 12); rows L*, M*, P*, Q*; columns A..F.
SAINSOT_COEFFICIENTS = np.array([
    [-5.574e-5, -1.9986e-3, -2.3015e-4, 4.7702e-3, 0.0271, 6.8045],
    [60.111e-5, 28.100e-3, -83.431e-4, -9.9256e-3, 0.1624, 0.9086],
    [-50.952e-5, 185.50e-3, 0.0538e-4, 53.300e-3, 0.2895, 0.9236],
    [-6.2042e-5, 9.0889e-3, -4.0964e-4, 7.8297e-3, -0.1472, 0.6904],
])

#: Timoshenko shear correction factor of a rectangular section, eq. (8).
SHEAR_FACTOR = 1.2

COMPONENTS = ("bending", "shear", "axial", "fillet")


@dataclass(frozen=True, eq=False)
class SectionIntegrals:
    """Running integrals along the tooth, from the root section, for one tooth state.

    ``x`` is the distance from the root section (m); ``j0, j1, j2`` are ``int_0^x s^n / I(s) ds``
    (m^-3, m^-2, m^-1) and ``area`` is ``int_0^x ds / A(s)`` (m^-1), face width included.
    """

    x: np.ndarray
    j0: np.ndarray
    j1: np.ndarray
    j2: np.ndarray
    area: np.ndarray

    @classmethod
    def from_thickness(cls, profile: ToothProfile, thickness: np.ndarray,
                       face_width: float) -> "SectionIntegrals":
        """Integrate by the trapezoid rule on the profile table (eqs. 16-17 with ``2 h_x`` replaced
        by the effective ``thickness``)."""
        x = profile.y - profile.y[0]
        inv_inertia = 12.0 / (face_width * thickness ** 3)
        inv_area = 1.0 / (face_width * thickness)

        def running(values: np.ndarray) -> np.ndarray:
            out = np.empty_like(values)
            out[0] = 0.0
            np.cumsum(0.5 * (values[1:] + values[:-1]) * np.diff(x), out=out[1:])
            return out

        return cls(x=x, j0=running(inv_inertia), j1=running(x * inv_inertia),
                   j2=running(x * x * inv_inertia), area=running(inv_area))


class ToothCompliance:
    """Bending, shear, axial and fillet-foundation compliance of one tooth (eqs. 7-9, 11-14).

    Parameters
    ----------
    pair : GearPair
        Material and face width.
    wheel : Wheel
        The pinion or the gear.
    crack : RootCrack or None
        A crack on this tooth, or ``None`` for a healthy tooth.
    profile : ToothProfile, optional
        Reuse an already generated profile of ``wheel``.
    """

    def __init__(self, pair: GearPair, wheel: Wheel, crack: RootCrack | None = None,
                 profile: ToothProfile | None = None):
        self.profile = profile if profile is not None else tooth_profile(pair, wheel)
        self.crack = crack
        self._E = pair.youngs_modulus
        self._G = pair.shear_modulus
        self._L = pair.face_width
        thickness = (crack.section_thickness(self.profile, pair.crack_zone) if crack is not None
                     else 2.0 * self.profile.h)
        self.sections = SectionIntegrals.from_thickness(self.profile, thickness, pair.face_width)
        # Fillet foundation, eq. (12): h_f = r_f / r_int, theta_f = half tooth angle at the root.
        theta_f = self.profile.root_half_angle
        h_f = self.profile.root_radius / wheel.bore_radius
        basis = np.array([1 / theta_f ** 2, h_f ** 2, h_f / theta_f, 1 / theta_f, h_f, 1.0])
        self.fillet_lmpq = SAINSOT_COEFFICIENTS @ basis
        self._root_thickness = 2.0 * self.profile.root_radius * theta_f     # S_f

    def components(self, alpha1: np.ndarray | float) -> dict[str, np.ndarray]:
        """Compliances (m/N) of each mechanism for loads at angles ``alpha1`` (rad).

        Returns
        -------
        dict
            ``{"bending", "shear", "axial", "fillet"}`` -> arrays shaped like ``alpha1``.
        """
        alpha1 = np.asarray(alpha1, dtype=float)
        height, half = self.profile.contact_point(alpha1)
        d = height - self.profile.root_height
        s = self.sections
        j0, j1, j2, area = (np.interp(d, s.x, table) for table in (s.j0, s.j1, s.j2, s.area))
        cos_a, sin_a = np.cos(alpha1), np.sin(alpha1)
        lever = d * cos_a - half * sin_a                                    # A of the expansion
        bending = (lever ** 2 * j0 - 2.0 * lever * cos_a * j1 + cos_a ** 2 * j2) / self._E
        shear = SHEAR_FACTOR * cos_a ** 2 * area / self._G
        axial = sin_a ** 2 * area / self._E
        # eq. (14): u_f from the load line's crossing of the centre line down to the root circle.
        u_f = height - half * np.tan(alpha1) - self.profile.root_radius
        ratio = u_f / self._root_thickness
        l_star, m_star, p_star, q_star = self.fillet_lmpq
        fillet = cos_a ** 2 / (self._E * self._L) * (
            l_star * ratio ** 2 + m_star * ratio + p_star * (1.0 + q_star * np.tan(alpha1) ** 2))
        return {"bending": bending, "shear": shear, "axial": axial, "fillet": fillet}

    def compliance(self, alpha1: np.ndarray | float) -> np.ndarray:
        """Total tooth compliance 1/K_b + 1/K_s + 1/K_a + 1/K_f in m/N."""
        parts = self.components(alpha1)
        return parts["bending"] + parts["shear"] + parts["axial"] + parts["fillet"]


class EngagementStage(NamedTuple):
    """One stage of a tooth's engagement (:meth:`MeshStiffness.engagement_stages`).

    Attributes
    ----------
    name : str
        ``"entry"`` (double contact with the tooth before), ``"single"`` or ``"exit"`` (double
        contact with the tooth after).
    start, end : float
        Pinion angles in rad, not wrapped (``end`` may exceed 2 pi).
    drop : float
        Mean TVMS below the healthy curve over the stage, N/m (0 when healthy).
    relative_drop : float
        ``drop`` over the healthy mean of the stage.
    """

    name: str
    start: float
    end: float
    drop: float
    relative_drop: float


@dataclass(frozen=True, eq=False)
class MeshStiffness:
    """TVMS of the pair over one pinion revolution, with each pinion tooth's own state.

    Attributes
    ----------
    angle : ndarray
        Pinion rotation angle in rad, ``[0, 2 pi)``; pinion tooth ``i`` enters the mesh at
        ``i * 2 pi / z_pinion``.
    stiffness : ndarray
        Total mesh stiffness k_m in N/m (eq. 24).
    pair_stiffness, lsr, pair_tooth, pair_position : ndarray, shape (slots, n)
        For each contact slot (0 = the pair that entered last, 1 = the one before...): the pair's
        stiffness (0 when the slot is empty), its load-sharing ratio (eq. 25), the pinion tooth
        in contact (-1 when empty) and the contact position along the line of action, measured
        from the pinion's base-circle tangent point (m, NaN when empty).
    contact_ratio : float
    hertz_stiffness : float
        K_h of eq. (10) in N/m.
    crack : RootCrack or None
    healthy_stiffness : ndarray
        The healthy pair's TVMS at the same angles (equal to ``stiffness`` when healthy).
    """

    angle: np.ndarray
    stiffness: np.ndarray
    pair_stiffness: np.ndarray
    lsr: np.ndarray
    pair_tooth: np.ndarray
    pair_position: np.ndarray
    contact_ratio: float
    hertz_stiffness: float
    pinion_teeth: int
    crack: RootCrack | None
    healthy_stiffness: np.ndarray

    @property
    def pairs_in_contact(self) -> np.ndarray:
        """Number of tooth pairs in contact at each angle."""
        return (self.pair_tooth >= 0).sum(axis=0)

    @property
    def mesh_period_angle(self) -> float:
        """Pinion rotation of one mesh period, 2 pi / z_pinion, in rad."""
        return 2.0 * math.pi / self.pinion_teeth

    def cracked_interval(self) -> np.ndarray:
        """Boolean mask of the angles at which the cracked tooth is in contact."""
        if self.crack is None:
            return np.zeros(self.angle.shape, dtype=bool)
        return (self.pair_tooth == self.crack.tooth).any(axis=0)

    def as_dict(self) -> dict[str, Any]:
        """Scalar figures of the curve (N/m unless the key says otherwise)."""
        single = self.pairs_in_contact == 1
        multiple = self.pairs_in_contact >= 2
        interval = self.cracked_interval()
        reduction = 0.0
        if interval.any():
            healthy_mean = float(self.healthy_stiffness[interval].mean())
            reduction = 1.0 - float(self.stiffness[interval].mean()) / healthy_mean
        return {
            "mean_stiffness_N_per_m": float(self.stiffness.mean()),
            "min_stiffness_N_per_m": float(self.stiffness.min()),
            "max_stiffness_N_per_m": float(self.stiffness.max()),
            "single_pair_mean_N_per_m": float(self.stiffness[single].mean()) if single.any() else 0.0,
            "double_pair_mean_N_per_m": float(self.stiffness[multiple].mean()) if multiple.any() else 0.0,
            "contact_ratio": self.contact_ratio,
            "hertz_stiffness_N_per_m": self.hertz_stiffness,
            "cracked_interval_mean_reduction": reduction,
        }

    def to_csv(self, path: str | Path) -> None:
        """Write pinion angle, TVMS and each slot's LSR as CSV."""
        slots = self.lsr.shape[0]
        header = ",".join(["pinion_angle_rad", "tvms_N_per_m"] + [f"lsr_pair{j + 1}" for j in range(slots)])
        table = np.column_stack([self.angle, self.stiffness, self.lsr.T])
        np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.9g")

    def plot(self, ax=None, label: str | None = None, tooth: int | None = None):
        """Draw the TVMS (top) and one tooth's LSR (bottom) against pinion angle.

        Parameters
        ----------
        ax : sequence of two matplotlib Axes, optional
            Draw into these, e.g. to overlay several cracks as in the paper's Figs. 7-8.
        label : str, optional
            Legend label.
        tooth : int, optional
            Pinion tooth whose LSR is drawn; default the cracked tooth (tooth 0 when healthy).
            The angle axis is limited to that tooth's engagement with one mesh period either side.

        Returns
        -------
        ndarray of two Axes
        """
        import matplotlib.pyplot as plt  # optional dependency, only for plotting

        if ax is None:
            _, ax = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
        if tooth is None:
            tooth = self.crack.tooth if self.crack is not None else 0
        period = self.mesh_period_angle
        # Unwrap around the tooth's engagement so that tooth 0 is not split at 0/360 deg.
        start = tooth * period - period
        shifted = np.mod(self.angle - start, 2.0 * math.pi)
        order = np.argsort(shifted)
        window = shifted[order] <= (self.contact_ratio + 2.0) * period
        degrees = np.degrees(shifted[order][window] + start)
        ax[0].plot(degrees, self.stiffness[order][window], label=label, lw=1)
        ax[0].set_ylabel("mesh stiffness [N/m]")
        ax[1].plot(degrees, self.tooth_lsr(tooth)[order][window], label=label, lw=1)
        ax[1].set_ylabel(f"LSR of pinion tooth {tooth}")
        ax[1].set_xlabel("pinion angle [deg]")
        if label is not None:
            ax[0].legend(fontsize="small")
        return ax

    def engagement_stages(self, tooth: int | None = None) -> list[EngagementStage]:
        """The three stages of one pinion tooth's engagement and this curve's TVMS drop in each
        (paper section 3.1: the stiffness drops in three steps over the cracked tooth's mesh).

        For a contact ratio ``1 < eps < 2`` tooth ``i`` meshes from ``i p`` to ``(i + eps) p``
        (``p`` the mesh period angle): with the tooth before it (entry, double contact) up to
        ``(i + eps - 1) p``, alone up to ``(i + 1) p``, then with the next one (exit, double
        contact).

        Parameters
        ----------
        tooth : int, optional
            Pinion tooth; default the cracked tooth (tooth 0 when healthy).

        Returns
        -------
        list of EngagementStage
            Entry, single, exit, in that order.

        Raises
        ------
        ParameterError
            Contact ratio 2 or more (no single-pair stage).
        """
        if not 1.0 < self.contact_ratio < 2.0:
            raise ParameterError("contact_ratio", round(self.contact_ratio, 4),
                                 "(1, 2) for the three engagement stages")
        if tooth is None:
            tooth = self.crack.tooth if self.crack is not None else 0
        period = self.mesh_period_angle
        entry = tooth * period
        bounds = (("entry", entry, entry + (self.contact_ratio - 1.0) * period),
                  ("single", entry + (self.contact_ratio - 1.0) * period, entry + period),
                  ("exit", entry + period, entry + self.contact_ratio * period))
        # The tooth's contact as the curve has it (right-continuous at entry and exit, with its
        # rounding tolerance), split at the stage boundaries.
        engaged = (self.pair_tooth == tooth).any(axis=0)
        tolerance = 1e-9 * period
        since_entry = np.mod(self.angle - entry + tolerance, 2.0 * math.pi) - tolerance
        stages = []
        for name, start, end in bounds:
            inside = engaged & (since_entry >= start - entry - tolerance)
            if name != "exit":
                inside &= since_entry < end - entry - tolerance
            healthy = float(self.healthy_stiffness[inside].mean())
            drop = healthy - float(self.stiffness[inside].mean())
            stages.append(EngagementStage(name, start, end, drop, drop / healthy))
        return stages

    def tooth_lsr(self, tooth: int) -> np.ndarray:
        """Load-sharing ratio of pinion tooth ``tooth`` at every angle (0 out of contact)."""
        return np.where(self.pair_tooth == tooth, self.lsr, 0.0).sum(axis=0)


class MeshStiffnessModel:
    """Mesh stiffness of a gear pair whose pinion may carry one root crack.

    Parameters
    ----------
    pair : GearPair
    crack : RootCrack or None
        Crack on one pinion tooth; ``None`` or zero depth for a healthy pinion.

    Raises
    ------
    ParameterError
        Contact ratio below 1, contact below the form circle (interference), or a crack that does
        not fit the tooth.
    """

    def __init__(self, pair: GearPair, crack: RootCrack | None = None,
                 _healthy: "MeshStiffnessModel | None" = None):
        self.pair = pair
        if _healthy is not None:
            self.pinion_profile = _healthy.pinion_profile
            self.gear_profile = _healthy.gear_profile
            self.pinion_healthy = _healthy.pinion_healthy
            self.gear_healthy = _healthy.gear_healthy
        else:
            self.pinion_profile = tooth_profile(pair, pair.pinion)
            self.gear_profile = tooth_profile(pair, pair.gear)
            self.pinion_healthy = ToothCompliance(pair, pair.pinion, None, self.pinion_profile)
            self.gear_healthy = ToothCompliance(pair, pair.gear, None, self.gear_profile)
        self.crack = crack if crack is not None and not crack.is_healthy else None
        self.pinion_cracked = (ToothCompliance(pair, pair.pinion, self.crack, self.pinion_profile)
                               if self.crack is not None else None)
        if crack is not None:
            crack.check_fits(self.pinion_profile)

        rb1, rb2 = self.pinion_profile.base_radius, self.gear_profile.base_radius
        self.base_pitch = 2.0 * math.pi * rb1 / pair.pinion.teeth
        #: Length of the line of action between the two base-circle tangent points (m).
        self.tangent_length = (rb1 + rb2) * math.tan(pair.pressure_angle)
        self.contact_start = self.tangent_length - math.sqrt(self.gear_profile.tip_radius ** 2 - rb2 ** 2)
        self.contact_end = math.sqrt(self.pinion_profile.tip_radius ** 2 - rb1 ** 2)
        self.pitch_point = rb1 * math.tan(pair.pressure_angle)
        self.contact_ratio = (self.contact_end - self.contact_start) / self.base_pitch
        if self.contact_ratio < 1.0:
            raise ParameterError("contact_ratio", round(self.contact_ratio, 4), ">= 1 (continuous mesh)")
        for profile, lowest, name in (
                (self.pinion_profile, self.contact_start, "pinion"),
                (self.gear_profile, self.tangent_length - self.contact_end, "gear")):
            form_roll = math.sqrt(profile.form_radius ** 2 - profile.base_radius ** 2)
            if lowest < form_roll:
                raise ParameterError(
                    f"{name}.teeth", profile.teeth,
                    "a tooth count whose mating tip stays above the form circle (no interference)")
        self.hertz_stiffness = math.pi * pair.youngs_modulus * pair.face_width / (
            4.0 * (1.0 - pair.poisson_ratio ** 2))                                 # eq. (10)
        self.slots = math.ceil(self.contact_ratio - 1e-12)

    def with_crack(self, crack: RootCrack | None) -> "MeshStiffnessModel":
        """The same pair with another crack, reusing the healthy teeth (only the cracked tooth is
        integrated again)."""
        return MeshStiffnessModel(self.pair, crack, _healthy=self)

    def healthy(self) -> "MeshStiffnessModel":
        """The same pair without crack."""
        return self if self.crack is None else self.with_crack(None)

    def alpha1(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Load angles alpha1 of the pinion and the gear tooth for contact at ``position`` (m from
        the pinion's tangent point along the line of action): roll angle = alpha1 + alpha2."""
        position = np.asarray(position, dtype=float)
        pinion = position / self.pinion_profile.base_radius - self.pinion_profile.half_angle_base
        gear = ((self.tangent_length - position) / self.gear_profile.base_radius
                - self.gear_profile.half_angle_base)
        return pinion, gear

    def _pinion_tooth(self, cracked: bool) -> ToothCompliance:
        """The cracked pinion tooth when asked for and there is a crack, else a healthy one."""
        return self.pinion_cracked if cracked and self.pinion_cracked is not None else self.pinion_healthy

    def pair_compliance_components(self, position: np.ndarray, cracked: bool = False) -> dict[str, np.ndarray]:
        """Compliance of every mechanism of one tooth pair (m/N), eq. (23) term by term.

        Keys ``pinion_bending`` ... ``gear_fillet`` and ``hertz``.
        """
        alpha_p, alpha_g = self.alpha1(position)
        pinion = self._pinion_tooth(cracked)
        parts = {f"pinion_{k}": v for k, v in pinion.components(alpha_p).items()}
        parts.update({f"gear_{k}": v for k, v in self.gear_healthy.components(alpha_g).items()})
        parts["hertz"] = np.full(np.shape(position), 1.0 / self.hertz_stiffness)
        return parts

    def pair_stiffness(self, position: np.ndarray, cracked: bool = False) -> np.ndarray:
        """Stiffness of one tooth pair in contact at ``position`` (eq. 23), N/m."""
        alpha_p, alpha_g = self.alpha1(position)
        pinion = self._pinion_tooth(cracked)
        compliance = (1.0 / self.hertz_stiffness + pinion.compliance(alpha_p)
                      + self.gear_healthy.compliance(alpha_g))
        return 1.0 / compliance

    def contact_positions(self, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinion tooth and contact position of every contact slot at pinion angles ``angle``.

        Returns ``(tooth, position)``, each shaped ``(slots, len(angle))``; empty slots have
        tooth -1 and position NaN.
        """
        angle = np.mod(np.asarray(angle, dtype=float), 2.0 * math.pi)
        z = self.pair.pinion.teeth
        step = 2.0 * math.pi / z
        rb1 = self.pinion_profile.base_radius
        # Snap angles within rounding of a tooth's entry onto it, so that a grid point exactly at
        # an entry counts the entering pair (the curve is right-continuous at every event).
        newest = np.floor(angle / step + 1e-9)
        phase = np.maximum(angle - newest * step, 0.0)
        tooth = np.full((self.slots, angle.size), -1, dtype=np.int64)
        position = np.full((self.slots, angle.size), np.nan)
        # A pair is in contact for s in [start, end): right-continuous at entry and exit alike.
        leave = self.contact_end - 1e-9 * rb1 * step
        for slot in range(self.slots):
            s = self.contact_start + rb1 * (phase + slot * step)
            engaged = s < leave
            tooth[slot, engaged] = np.mod(newest[engaged] - slot, z).astype(np.int64)
            position[slot, engaged] = s[engaged]
        return tooth, position

    def revolution(self, points_per_mesh: int = 200) -> MeshStiffness:
        """TVMS, pair stiffnesses and LSR over one pinion revolution.

        Parameters
        ----------
        points_per_mesh : int
            Angle samples per mesh period (``z_pinion * points_per_mesh`` in all).
        """
        if isinstance(points_per_mesh, bool) or not isinstance(points_per_mesh, (int, np.integer)) \
                or not 4 <= points_per_mesh <= 100_000:
            raise ParameterError("points_per_mesh", points_per_mesh, "an integer in [4, 100000]")
        n = self.pair.pinion.teeth * points_per_mesh
        angle = np.arange(n) * (2.0 * math.pi / n)
        tooth, position = self.contact_positions(angle)
        engaged = tooth >= 0
        healthy_pairs = np.zeros_like(position)
        healthy_pairs[engaged] = self.pair_stiffness(position[engaged])
        pairs = healthy_pairs.copy()
        if self.crack is not None:
            cracked = tooth == self.crack.tooth
            pairs[cracked] = self.pair_stiffness(position[cracked], cracked=True)
        total = pairs.sum(axis=0)
        return MeshStiffness(
            angle=angle, stiffness=total, pair_stiffness=pairs, lsr=pairs / total,
            pair_tooth=tooth, pair_position=position, contact_ratio=self.contact_ratio,
            hertz_stiffness=self.hertz_stiffness, pinion_teeth=self.pair.pinion.teeth,
            crack=self.crack, healthy_stiffness=healthy_pairs.sum(axis=0))
