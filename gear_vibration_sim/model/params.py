"""Gear-pair parameters as frozen dataclasses, loaded from the YAML files in ``config/``.

All values are SI (m, kg, Pa, N/m, N s/m) unless the name says otherwise (``pressure_angle_deg``).
The defaults of the project are the paper's Table 2 (``config/paper_table2.yaml``); every value the
paper leaves out is given there with its source.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from gear_vibration_sim.errors import ConfigFileError, ParameterError
from gear_vibration_sim.resources import config_path
from gear_vibration_sim.validation import require_choice, require_int, require_range

from .config_file import read_yaml

DEFAULT_GEAR_CONFIG = "paper_table2.yaml"

#: Readings of the crack-affected zone of eqs. (19)-(22) (``GearPair.crack_zone``; the reason for
#: the default is in :meth:`gear_vibration_sim.model.crack.RootCrack.section_thickness`):
#: ``"tip_level"`` thins the sections from the crack tip's level up to ``d_v``, ``"literal"``
#: every section from the root up to ``d_v``.
CRACK_ZONES = ("tip_level", "literal")

#: Where the friction of eq. (28) acts (``GearPair.friction_pairs``, see ``dynamics.py``):
#: ``"each"`` pair carries ``f`` times its share of the mesh force, or the ``"dominant"``
#: (stiffest) pair carries ``f`` times the whole of it.
FRICTION_PAIRS = ("each", "dominant")

#: How the mesh damping of eq. (30) varies (``GearPair.mesh_damping_law``, see ``dynamics.py``):
#: ``"constant"`` at the healthy mean TVMS, or ``"proportional"`` to the TVMS.
MESH_DAMPING_LAWS = ("constant", "proportional")


def _store(instance: Any, name: str, value: Any) -> None:
    """Set a field of a frozen dataclass to its validated, normalised value (int -> float)."""
    object.__setattr__(instance, name, value)


@dataclass(frozen=True)
class Wheel:
    """One wheel of the pair (pinion or gear): tooth count, mass and its bearing support.

    Parameters
    ----------
    teeth : int
        Number of teeth Z.
    mass : float
        Mass in kg (Table 2).
    bore_radius : float
        Radius of the shaft bore in m; sets ``h_f = r_f / r_int`` of the fillet-foundation term
        (Sainsot et al. 2004, paper eqs. 11-14).
    support_stiffness_x, support_stiffness_y : float
        Bearing stiffness in N/m (Table 2).
    support_damping_x, support_damping_y : float
        Bearing damping in N s/m (Table 2).
    inertia : float or None
        Polar moment of inertia in kg m^2; ``None`` means a solid disc of the pitch radius,
        ``I = m r^2 / 2``.
    """

    teeth: int
    mass: float
    bore_radius: float
    support_stiffness_x: float
    support_stiffness_y: float
    support_damping_x: float
    support_damping_y: float
    inertia: float | None = None
    name: str = field(default="wheel", compare=False)

    def __post_init__(self) -> None:
        p = f"{self.name}."
        _store(self, "teeth", require_int(p + "teeth", self.teeth, 6, 1000))
        _store(self, "mass", require_range(p + "mass", self.mass, 0.0, low_open=True, unit="kg"))
        _store(self, "bore_radius", require_range(p + "bore_radius", self.bore_radius, 0.0,
                                                  low_open=True, unit="m"))
        for axis in ("x", "y"):
            key = f"support_stiffness_{axis}"
            _store(self, key, require_range(p + key, getattr(self, key), 0.0, low_open=True, unit="N/m"))
            key = f"support_damping_{axis}"
            _store(self, key, require_range(p + key, getattr(self, key), 0.0, unit="N s/m"))
        if self.inertia is not None:
            _store(self, "inertia", require_range(p + "inertia", self.inertia, 0.0, low_open=True,
                                                  unit="kg m^2"))


@dataclass(frozen=True)
class GearPair:
    """A standard (unshifted) involute spur-gear pair cut by a rack with a rounded tip.

    Parameters
    ----------
    module : float
        Module m in m.
    pressure_angle_deg : float
        Pressure angle alpha_0 of the basic rack in degrees.
    face_width : float
        Face width L in m.
    youngs_modulus : float
        Young's modulus E in Pa.
    poisson_ratio : float
        Poisson's ratio nu.
    addendum_coefficient : float
        h_a* (tooth addendum = h_a* m).
    clearance_coefficient : float
        c* (tooth dedendum = (h_a* + c*) m).
    cutter_tip_radius_coefficient : float
        Tip-fillet radius of the rack cutter over the module, R_rho / m. Eq. (2),
        ``c* / (1 - sin alpha_0)``, is the largest possible (full-round tip).
    friction_coefficient : float
        Coulomb friction coefficient f of the tooth flanks (section 4.1).
    mesh_damping_ratio : float
        Damping ratio xi of the mesh (eq. 30), 0.03-0.1 (section 4.1).
    pinion, gear : Wheel
        The driving and the driven wheel.
    crack_zone : str
        Which sections a pinion crack weakens, one of :data:`CRACK_ZONES`; default
        ``"tip_level"``.
    friction_pairs : str
        Which pairs carry the friction force, one of :data:`FRICTION_PAIRS`; default
        ``"each"``.
    mesh_damping_law : str
        How the mesh damping follows the TVMS, one of :data:`MESH_DAMPING_LAWS`; default
        ``"constant"``.
    """

    module: float
    pressure_angle_deg: float
    face_width: float
    youngs_modulus: float
    poisson_ratio: float
    addendum_coefficient: float
    clearance_coefficient: float
    cutter_tip_radius_coefficient: float
    friction_coefficient: float
    mesh_damping_ratio: float
    pinion: Wheel
    gear: Wheel
    crack_zone: str = "tip_level"
    friction_pairs: str = "each"
    mesh_damping_law: str = "constant"

    def __post_init__(self) -> None:
        for key, low, high, low_open, high_open, unit in (
                ("module", 0.0, 0.1, True, False, "m"),
                ("pressure_angle_deg", 10.0, 35.0, False, False, "deg"),
                ("face_width", 0.0, 1.0, True, False, "m"),
                ("youngs_modulus", 0.0, None, True, False, "Pa"),
                ("poisson_ratio", 0.0, 0.5, False, True, ""),
                ("addendum_coefficient", 0.0, 1.5, True, False, ""),
                ("clearance_coefficient", 0.0, 0.6, True, False, ""),
                ("friction_coefficient", 0.0, 0.3, False, False, ""),
                ("mesh_damping_ratio", 0.03, 0.1, False, False, "")):
            _store(self, key, require_range(key, getattr(self, key), low, high, low_open=low_open,
                                            high_open=high_open, unit=unit))
        require_choice("crack_zone", self.crack_zone, CRACK_ZONES)
        require_choice("friction_pairs", self.friction_pairs, FRICTION_PAIRS)
        require_choice("mesh_damping_law", self.mesh_damping_law, MESH_DAMPING_LAWS)
        full_round = self.clearance_coefficient / (1.0 - math.sin(self.pressure_angle))
        _store(self, "cutter_tip_radius_coefficient", require_range(
            "cutter_tip_radius_coefficient", self.cutter_tip_radius_coefficient, 0.0,
            round(full_round, 6), low_open=True))
        for role in ("pinion", "gear"):
            if not isinstance(getattr(self, role), Wheel):
                raise ParameterError(role, getattr(self, role), "a Wheel")
        # The trochoid-involute tooth of geometry.py assumes no undercut (ISO 53: z >= 2 h_a*/sin^2 a).
        z_min = math.ceil(2.0 * self.addendum_coefficient / math.sin(self.pressure_angle) ** 2 - 1e-9)
        for wheel in (self.pinion, self.gear):
            require_int(f"{wheel.name}.teeth", wheel.teeth, z_min, 1000)
            root_radius = self.module * (wheel.teeth / 2.0 - self.addendum_coefficient
                                         - self.clearance_coefficient)
            require_range(f"{wheel.name}.bore_radius", wheel.bore_radius, 0.0, root_radius / 1.4,
                          low_open=True, unit="m (root radius / 1.4, the fillet-foundation fit range)")

    @property
    def pressure_angle(self) -> float:
        """Pressure angle alpha_0 in rad."""
        return math.radians(self.pressure_angle_deg)

    @property
    def shear_modulus(self) -> float:
        """Shear modulus G = E / (2 (1 + nu)) in Pa, eq. (15)."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def gear_ratio(self) -> float:
        """z_gear / z_pinion."""
        return self.gear.teeth / self.pinion.teeth

    def pitch_radius(self, wheel: Wheel) -> float:
        """Pitch-circle radius m z / 2 in m."""
        return 0.5 * self.module * wheel.teeth

    def base_radius(self, wheel: Wheel) -> float:
        """Base-circle radius r cos alpha_0 in m."""
        return self.pitch_radius(wheel) * math.cos(self.pressure_angle)

    def inertia(self, wheel: Wheel) -> float:
        """Polar moment of inertia in kg m^2 (solid disc of the pitch radius unless given)."""
        if wheel.inertia is not None:
            return wheel.inertia
        return 0.5 * wheel.mass * self.pitch_radius(wheel) ** 2

    @property
    def center_distance(self) -> float:
        """Standard centre distance m (z_p + z_g) / 2 in m."""
        return self.pitch_radius(self.pinion) + self.pitch_radius(self.gear)

    def replace(self, **changes: Any) -> "GearPair":
        """Copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def _build(cls: type, mapping: Any, where: str, extra: Mapping[str, Any] | None = None):
    """Build dataclass ``cls`` from a YAML mapping, rejecting unknown and missing keys."""
    if not isinstance(mapping, Mapping):
        raise ConfigFileError(f"{where}: expected a mapping of keys to values, got {type(mapping).__name__}")
    names = {f.name for f in dataclasses.fields(cls) if f.init and f.name != "name"}
    nested = set(extra or {})
    unknown = sorted(set(mapping) - names)
    if unknown:
        raise ConfigFileError(f"{where}: unknown key(s) {unknown}; allowed keys: {sorted(names)}")
    required = {f.name for f in dataclasses.fields(cls)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}
    missing = sorted(required - set(mapping) - nested)
    if missing:
        raise ConfigFileError(f"{where}: missing key(s) {missing}")
    values = {k: v for k, v in mapping.items() if k not in nested}
    values.update(extra or {})
    return cls(**values)


def gear_pair_from_mapping(data: Any, where: str = "gear pair") -> GearPair:
    """Build a :class:`GearPair` from a mapping shaped like ``config/paper_table2.yaml``."""
    if not isinstance(data, Mapping):
        raise ConfigFileError(f"{where}: expected a mapping at the top level")
    wheels = {}
    for role in ("pinion", "gear"):
        if role not in data:
            raise ConfigFileError(f"{where}: missing key '{role}'")
        wheels[role] = _build(Wheel, data[role], f"{where}: {role}", {"name": role})
    return _build(GearPair, data, where, wheels)


def load_gear_pair(path: str | Path | None = None) -> GearPair:
    """Load a gear pair from YAML; ``None`` loads the paper's Table 2 pair."""
    path = Path(path) if path is not None else config_path(DEFAULT_GEAR_CONFIG)
    return gear_pair_from_mapping(read_yaml(path, "gear config"), str(path))
