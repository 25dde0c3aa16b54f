"""Scenario files: labelled runs for scoring detectors (``gear-sim scenario FILE --out DIR``).

A scenario is a YAML mapping with one key, ``runs``, a list of runs::

    runs:
      - name: healthy              # file stem; one file per seed: healthy_s1.mcap ...
        duration_s: 15             # (0, 3600], rounded to whole blocks
        seeds: [1, 2]              # integers >= 0, at least one
        speed_rpm: 2400            # optional, the engine's defaults otherwise
        torque_Nm: 50
        noise_std: 0.05
        crack_angle_deg: 50        # angle and tooth of every crack of the run
        cracked_tooth: 0
        crack:                     # steps: from time_s on the crack is depth_mm deep
          - {time_s: 11, depth_mm: 1.5}
        crack_growth:              # instead of crack: growth over [start_s, end_s]
          {start_s: 11, end_s: 41, depth_from_mm: 0.2, depth_to_mm: 2.0,
           law: paris, paris_exponent: 3, step_s: 0.5}   # law: linear or paris (Paris-law-like)
        speed_steps:               # from time_s on the set point, reached by a ramp of ramp_s
          - {time_s: 5, speed_rpm: 3000, ramp_s: 1}
        torque_steps:              # from time_s on (ramped as the engine ramps torque)
          - {time_s: 8, torque_Nm: 80}
        profile:                   # OperatingProfile fields: speed wander, jitter, torque band
          torque_band_fraction: 0.2

A growth becomes a crack step every ``step_s`` (default 0.5 s), each at the depth of
:class:`~gear_vibration_sim.model.crack_growth.CrackGrowth` at its time. Steps take effect at the first block boundary at or after their time (blocks of
``DEFAULT_BLOCK_DURATION_S``), where the recording's ``sim/truth`` stamps them. A bad file
raises :class:`~gear_vibration_sim.errors.ParameterError` naming the key as a path
(``runs[1].crack[0].depth_mm``), the value and the allowed range.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from typing import Any

import yaml

from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.crack_growth import CrackGrowth, GrowthLaw
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.model.stiffness import MeshStiffnessModel
from gear_vibration_sim.validation import require_int, require_range

from .crack_schedule import validated_crack
from .limits import (
    DEFAULT_NOISE_STD,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    check_noise_std,
    check_speed_rpm,
    check_torque_nm,
)
from .operating import OperatingProfile

MAX_DURATION_S = 3600.0
_RUN_KEYS = ("name", "duration_s", "seeds", "speed_rpm", "torque_Nm", "noise_std", "crack_angle_deg",
             "cracked_tooth", "crack", "crack_growth", "speed_steps", "torque_steps", "profile")
_GROWTH_KEYS = ("start_s", "end_s", "depth_from_mm", "depth_to_mm", "law", "paris_exponent", "step_s")
DEFAULT_GROWTH_STEP_S = 0.5
_STEP_KEYS = {"crack": ("time_s", "depth_mm"), "speed_steps": ("time_s", "speed_rpm", "ramp_s"),
              "torque_steps": ("time_s", "torque_Nm")}


@dataclass(frozen=True)
class RunSpec:
    """One recording to make: a run of the scenario with one seed.

    ``crack`` holds ``(time_s, RootCrack or None)``, ``speed_steps`` ``(time_s, speed_rpm,
    ramp_s)``, ``torque_steps`` ``(time_s, torque_Nm)``, each in time order.
    """

    name: str
    seed: int
    duration_s: float
    speed_rpm: float
    torque_Nm: float
    noise_std: float
    crack: tuple[tuple[float, RootCrack | None], ...]
    speed_steps: tuple[tuple[float, float, float], ...]
    torque_steps: tuple[tuple[float, float], ...]
    profile: OperatingProfile

    @property
    def file_name(self) -> str:
        return f"{self.name}_s{self.seed}.mcap"

    def labels(self) -> dict[str, Any]:
        """What the run is, for the suite's index (JSON-ready)."""
        return {"name": self.name, "seed": self.seed, "duration_s": self.duration_s,
                "speed_rpm": self.speed_rpm, "torque_Nm": self.torque_Nm, "noise_std": self.noise_std,
                "crack": [{"time_s": t, "depth_mm": 0.0 if c is None else c.depth_mm,
                           "angle_deg": 0.0 if c is None else c.angle_deg,
                           "tooth": -1 if c is None else c.tooth} for t, c in self.crack],
                "speed_steps": [{"time_s": t, "speed_rpm": s, "ramp_s": r} for t, s, r in self.speed_steps],
                "torque_steps": [{"time_s": t, "torque_Nm": q} for t, q in self.torque_steps]}


def _mapping(key: str, value: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ParameterError(key, value, f"a mapping of {', '.join(allowed)}")
    for name in value:
        if name not in allowed:
            raise ParameterError(f"{key}.{name}", value[name], f"a key of {key}: {', '.join(allowed)}")
    return value


def _checked(key: str, check, value: Any):
    """``check(value)`` with its error renamed to the key's path."""
    try:
        return check(value)
    except ParameterError as error:
        raise ParameterError(key, value, error.allowed) from None
    except TypeError:
        raise ParameterError(key, value, "a number") from None


def _steps(key: str, value: Any, duration_s: float) -> list[dict[str, Any]]:
    names = _STEP_KEYS[key.rpartition(".")[2]]
    if not isinstance(value, list):
        raise ParameterError(key, value, f"a list of mappings of {', '.join(names)}")
    steps, last = [], -math.inf
    for k, step in enumerate(value):
        where = f"{key}[{k}]"
        step = _mapping(where, step, names)
        if "time_s" not in step or names[1] not in step:
            raise ParameterError(where, step, f"time_s and {names[1]}")
        time_s = _checked(f"{where}.time_s", lambda t: require_range("time_s", t, max(last, 0.0), duration_s,
                                                                       unit="s (in time order, within duration_s)"),
                          step["time_s"])
        last = time_s
        steps.append(dict(step, time_s=time_s))
    return steps


def _growth_steps(key: str, value: Any, duration_s: float) -> list[dict[str, Any]]:
    """The crack steps of a ``crack_growth`` mapping."""
    value = _mapping(key, value, _GROWTH_KEYS)
    missing = [name for name in _GROWTH_KEYS[:4] if name not in value]
    if missing:
        raise ParameterError(key, value, "a mapping with " + ", ".join(missing))
    law = value.get("law", CrackGrowth.law.value)
    if law not in [member.value for member in GrowthLaw]:
        raise ParameterError(f"{key}.law", law, "one of " + ", ".join(m.value for m in GrowthLaw))
    end_s = _checked(f"{key}.end_s", lambda v: require_range("end_s", v, 0.0, duration_s,
                                                             unit="s (within duration_s)"), value["end_s"])
    try:
        growth = CrackGrowth(value["start_s"], end_s, value["depth_from_mm"], value["depth_to_mm"],
                             GrowthLaw(law), value.get("paris_exponent", CrackGrowth.paris_exponent))
        steps = growth.steps(value.get("step_s", DEFAULT_GROWTH_STEP_S))
    except ParameterError as error:
        raise ParameterError(f"{key}.{error.name}", error.value, error.allowed) from None
    except TypeError:
        raise ParameterError(key, value, "numbers for " + ", ".join(_GROWTH_KEYS[:4])) from None
    return [{"time_s": t, "depth_mm": depth} for t, depth in steps]


def parse_scenario(data: Any, source: str = "scenario") -> list[RunSpec]:
    """The runs of a scenario mapping (see the module docstring), one per run and seed.

    Raises
    ------
    ParameterError
        Naming the key, the value and the allowed range.
    """
    data = _mapping(source, data, ("runs",))
    runs = data.get("runs")
    if not isinstance(runs, list) or not runs:
        raise ParameterError(f"{source}.runs", runs, "a non-empty list of runs")
    profile_fields = tuple(f.name for f in fields(OperatingProfile))
    tooth_profile = MeshStiffnessModel(load_gear_pair()).pinion_profile
    specs: list[RunSpec] = []
    names: set[str] = set()
    for i, run in enumerate(runs):
        where = f"runs[{i}]"
        run = _mapping(where, run, _RUN_KEYS)
        name = run.get("name")
        if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "").replace(".", "").isalnum():
            raise ParameterError(f"{where}.name", name, "a file stem of letters, digits, '_', '-', '.'")
        if name in names:
            raise ParameterError(f"{where}.name", name, "a name no other run has")
        names.add(name)
        duration_s = _checked(f"{where}.duration_s", lambda v: require_range(
            "duration_s", v, 0.0, MAX_DURATION_S, low_open=True, unit="s"), run.get("duration_s"))
        seeds = run.get("seeds")
        if not isinstance(seeds, list) or not seeds:
            raise ParameterError(f"{where}.seeds", seeds, "a non-empty list of integers >= 0")
        seeds = [_checked(f"{where}.seeds[{k}]", lambda v: require_int("seed", v, 0), s) for k, s in enumerate(seeds)]
        speed = _checked(f"{where}.speed_rpm", check_speed_rpm, run.get("speed_rpm", DEFAULT_SPEED_RPM))
        torque = _checked(f"{where}.torque_Nm", check_torque_nm, run.get("torque_Nm", DEFAULT_TORQUE_NM))
        noise = _checked(f"{where}.noise_std", check_noise_std, run.get("noise_std", DEFAULT_NOISE_STD))
        angle = _checked(f"{where}.crack_angle_deg", lambda v: require_range(
            "crack_angle_deg", v, 0.0, 90.0, low_open=True, unit="deg"), run.get("crack_angle_deg", 50.0))
        tooth = _checked(f"{where}.cracked_tooth", lambda v: require_int(
            "cracked_tooth", v, 0, tooth_profile.teeth - 1), run.get("cracked_tooth", 0))
        crack = []
        steps = _steps(f"{where}.crack", run.get("crack", []), duration_s)
        if "crack_growth" in run:
            if steps:
                raise ParameterError(f"{where}.crack_growth", run["crack_growth"],
                                     "absent when the run has crack steps (one of crack, crack_growth)")
            steps = _growth_steps(f"{where}.crack_growth", run["crack_growth"], duration_s)
        for k, step in enumerate(steps):
            depth = _checked(f"{where}.crack[{k}].depth_mm", lambda v: require_range(
                "depth_mm", v, 0.0, None, unit="mm"), step["depth_mm"])
            fitted = None if depth == 0 else _checked(
                f"{where}.crack[{k}].depth_mm", lambda v: validated_crack(v, angle, tooth, tooth_profile), depth)
            crack.append((step["time_s"], fitted))
        speed_steps = []
        for k, step in enumerate(_steps(f"{where}.speed_steps", run.get("speed_steps", []), duration_s)):
            speed_steps.append((step["time_s"],
                                _checked(f"{where}.speed_steps[{k}].speed_rpm", check_speed_rpm, step["speed_rpm"]),
                                _checked(f"{where}.speed_steps[{k}].ramp_s", lambda v: require_range(
                                    "ramp_s", v, 0.0, 1000.0, unit="s"), step.get("ramp_s", 0.0))))
        torque_steps = [(step["time_s"], _checked(f"{where}.torque_steps[{k}].torque_Nm", check_torque_nm,
                                                  step["torque_Nm"]))
                        for k, step in enumerate(_steps(f"{where}.torque_steps", run.get("torque_steps", []),
                                                        duration_s))]
        profile_values = _mapping(f"{where}.profile", run.get("profile", {}), profile_fields)
        try:
            profile = OperatingProfile(**profile_values)
        except ParameterError as error:
            raise ParameterError(f"{where}.profile.{error.name}", error.value, error.allowed) from None
        for seed in seeds:
            specs.append(RunSpec(name, seed, duration_s, speed, torque, noise, tuple(crack),
                                 tuple(speed_steps), tuple(torque_steps), profile))
    return specs


def load_scenario(path: str | os.PathLike) -> list[RunSpec]:
    """The runs of a scenario file (see :func:`parse_scenario`).

    Raises
    ------
    ParameterError
        A bad key or value, or a file that is not YAML.
    """
    try:
        with open(path, encoding="utf-8") as stream:
            data = yaml.safe_load(stream)
    except (OSError, yaml.YAMLError) as error:
        raise ParameterError("FILE", os.fspath(path), f"a readable YAML scenario ({error})") from None
    return parse_scenario(data, os.path.basename(os.fspath(path)))
