"""Every open modelling choice measured alone, beside the paper's section 4.2 growth figures.

Each row changes one choice of the default model (``config/paper_table2.yaml``) and keeps the
rest, at the default torque and 2400 rpm. Columns: healthy mean TVMS; mean stiffness drop over
the cracked tooth's engagement for 0.5 and 2.0 mm cracks at 50 deg; healthy peak delta of the raw
response (internal rate, no output filter, peak after the start-up transient, as
``reproduce_section42.py``); growth of that peak from 0.5 to 2.0 mm at 50 deg and from 20 to 50 deg
at 1.0 mm (paper: +13.3 % and +4.7 %).

The choices and how each is set:

* crack-affected zone: ``GearPair.crack_zone`` (``tip_level`` / ``literal``).
* mesh lever arms: the model uses base radii. Pitch radii are measured by an exact change of
  coordinates: with ``theta' = theta r_p / r_b`` the pitch-radius model is the base-radius model
  with inertias times ``cos^2 alpha_0`` and the pinion torque times ``cos alpha_0`` (same mesh
  damping, same deflection ``delta``). Only the friction moments differ: they come out times
  ``cos alpha_0`` (0.94), as if ``f`` were 0.028 in the moments alone.
* friction: ``GearPair.friction_pairs`` (``each`` / ``dominant``).
* mesh damping ratio: ``GearPair.mesh_damping_ratio`` 0.03 / 0.07 / 0.10.
* mesh damping law: ``GearPair.mesh_damping_law`` (``constant`` / ``proportional`` to the TVMS).
  Eq. (30) with the TVMS under the root lies between the two, to first order half way.
* bore radius: ``Wheel.bore_radius`` of both wheels 8 / 9 / 10 mm (fillet-foundation term).

A last row takes the paper's text at its word on all four readings together (literal crack zone,
pitch radii, one friction force on the dominant pair, damping following the TVMS).

    python benchmarks/modelling_choices.py
"""

from __future__ import annotations

import dataclasses
import math

from reproduce_section42 import PAPER_ANGLE, PAPER_DEPTH, peak

from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.model.stiffness import MeshStiffnessModel
from gear_vibration_sim.numerics.limits import DEFAULT_TORQUE_NM

CRACKS = {"0.5/50": (0.5, 50), "2.0/50": (2.0, 50), "1.0/20": (1.0, 20), "1.0/50": (1.0, 50)}


def pitch_lever_arms(pair):
    """The base-radius model equivalent to pitch radii as lever arms, and its torque factor."""
    cos_a = math.cos(pair.pressure_angle)
    wheels = {role: dataclasses.replace(wheel, inertia=pair.inertia(wheel) * cos_a ** 2)
              for role, wheel in (("pinion", pair.pinion), ("gear", pair.gear))}
    return pair.replace(**wheels), cos_a


def variants(pair):
    """(group, setting, pair, torque factor); the first setting of each group is the default."""
    bore = {mm: pair.replace(pinion=dataclasses.replace(pair.pinion, bore_radius=mm * 1e-3),
                             gear=dataclasses.replace(pair.gear, bore_radius=mm * 1e-3)) for mm in (8, 10)}
    return [
        ("crack zone", "tip level (default)", pair, 1.0),
        ("crack zone", "literal", pair.replace(crack_zone="literal"), 1.0),
        ("lever arms", "base radii (default)", pair, 1.0),
        ("lever arms", "pitch radii (equivalent)", *pitch_lever_arms(pair)),
        ("friction", "each pair (default)", pair, 1.0),
        ("friction", "dominant pair", pair.replace(friction_pairs="dominant"), 1.0),
        ("damping ratio", "0.03", pair.replace(mesh_damping_ratio=0.03), 1.0),
        ("damping ratio", "0.07 (default)", pair, 1.0),
        ("damping ratio", "0.10", pair.replace(mesh_damping_ratio=0.10), 1.0),
        ("c_m", "constant (default)", pair, 1.0),
        ("c_m", "proportional to k_m", pair.replace(mesh_damping_law="proportional"), 1.0),
        ("bore radius", "8 mm", bore[8], 1.0),
        ("bore radius", "9 mm (default)", pair, 1.0),
        ("bore radius", "10 mm", bore[10], 1.0),
        ("all as printed", "literal, pitch, dominant, proportional",
         *pitch_lever_arms(pair.replace(crack_zone="literal", friction_pairs="dominant",
                                        mesh_damping_law="proportional"))),
    ]


def measure(pair, torque_factor):
    """The row's figures: mean TVMS (N/m), drops (fractions), peaks (m)."""
    model = MeshStiffnessModel(pair)
    drops = {key: model.with_crack(RootCrack.from_mm_deg(*CRACKS[key])).revolution(200)
             .as_dict()["cracked_interval_mean_reduction"] for key in ("0.5/50", "2.0/50")}
    torque = DEFAULT_TORQUE_NM * torque_factor
    peaks = {key: peak(pair, RootCrack.from_mm_deg(*crack), torque_Nm=torque)
             for key, crack in CRACKS.items()}
    peaks["healthy"] = peak(pair, None, torque_Nm=torque)
    return float(model.revolution(200).stiffness.mean()), drops, peaks


def main() -> None:
    pair = load_gear_pair()
    paper_depth = 100 * (PAPER_DEPTH[2.0] / PAPER_DEPTH[0.5] - 1)
    paper_angle = 100 * (PAPER_ANGLE[50] / PAPER_ANGLE[20] - 1)
    print(f"torque {DEFAULT_TORQUE_NM} N m, 2400 rpm, raw response; paper: depth growth "
          f"{paper_depth:+.1f} %, angle growth {paper_angle:+.1f} %")
    print("| choice | setting | healthy mean TVMS [1e8 N/m] | drop 0.5 mm [%] | drop 2.0 mm [%] | "
          "healthy peak delta [1e-7 m] | growth 0.5 -> 2.0 mm at 50 deg [%] | "
          "growth 20 -> 50 deg at 1.0 mm [%] |")
    print("|---|---|---|---|---|---|---|---|")
    cache: dict[tuple[int, float], tuple] = {}          # the default model is measured once
    for group, setting, variant, factor in variants(pair):
        key = (id(variant), factor)
        if key not in cache:
            cache[key] = measure(variant, factor)
        mean, drops, peaks = cache[key]
        depth = 100 * (peaks["2.0/50"] / peaks["0.5/50"] - 1)
        angle = 100 * (peaks["1.0/50"] / peaks["1.0/20"] - 1)
        print(f"| {group} | {setting} | {mean / 1e8:.3f} | {100 * drops['0.5/50']:.2f} | "
              f"{100 * drops['2.0/50']:.2f} | {peaks['healthy'] / 1e-7:.3f} | {depth:+.1f} | {angle:+.1f} |")
    print(f"| paper | | | | | 1.25 | {paper_depth:+.1f} | {paper_angle:+.1f} |")


if __name__ == "__main__":
    main()
