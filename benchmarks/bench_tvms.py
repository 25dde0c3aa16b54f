"""Benchmark: one pinion revolution of TVMS at 200 points per mesh period, healthy and cracked.

Baseline, measured in the same run: the straightforward implementation of eqs. (7)-(9), three
``scipy.integrate.quad`` calls per tooth per contact point on the same tooth profile. It is timed on
a sample of points and scaled to the revolution; its result is also the accuracy reference.

    python benchmarks/bench_tvms.py
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
from scipy.integrate import quad

from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.model.stiffness import MeshStiffnessModel, ToothCompliance

POINTS_PER_MESH = 200
BASELINE_POINTS = 40


def best_of(function, repeats=7):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times)


def quad_tooth_compliance(tooth: ToothCompliance, thickness: np.ndarray, alpha1: float, pair) -> float:
    """Eqs. (7)-(9) by adaptive quadrature, plus the same fillet term (eq. 14)."""
    prof = tooth.profile
    E, G, L = pair.youngs_modulus, pair.shear_modulus, pair.face_width
    height, half = prof.contact_point(alpha1)
    d = float(height - prof.root_height)
    width = lambda x: float(np.interp(prof.root_height + x, prof.y, thickness))  # noqa: E731
    breaks = [float(prof.form_height - prof.root_height)]
    bending = quad(lambda x: ((d - x) * math.cos(alpha1) - half * math.sin(alpha1)) ** 2
                   / (E * width(x) ** 3 * L / 12), 0, d, limit=200, points=breaks)[0]
    shear = quad(lambda x: 1.2 * math.cos(alpha1) ** 2 / (G * width(x) * L), 0, d, limit=200, points=breaks)[0]
    axial = quad(lambda x: math.sin(alpha1) ** 2 / (E * width(x) * L), 0, d, limit=200, points=breaks)[0]
    return bending + shear + axial + float(tooth.components(alpha1)["fillet"])


def baseline_pair_stiffness(model: MeshStiffnessModel, position: float, cracked: bool) -> float:
    alpha_p, alpha_g = model.alpha1(position)
    pinion = model.pinion_cracked if cracked else model.pinion_healthy
    thickness_p = (model.crack.section_thickness(model.pinion_profile) if cracked
                   else 2 * model.pinion_profile.h)
    compliance = (1 / model.hertz_stiffness
                  + quad_tooth_compliance(pinion, thickness_p, float(alpha_p), model.pair)
                  + quad_tooth_compliance(model.gear_healthy, 2 * model.gear_profile.h, float(alpha_g), model.pair))
    return 1 / compliance


def main() -> None:
    pair = load_gear_pair()
    healthy = MeshStiffnessModel(pair)
    crack = RootCrack.from_mm_deg(2.0, 50.0)
    n = pair.pinion.teeth * POINTS_PER_MESH

    t_healthy = best_of(lambda: MeshStiffnessModel(pair).revolution(POINTS_PER_MESH))
    t_cracked = best_of(lambda: healthy.with_crack(crack).revolution(POINTS_PER_MESH))
    cracked = healthy.with_crack(crack)
    result = cracked.revolution(POINTS_PER_MESH)

    # Baseline on a sample of contact points spread over the revolution (cracked tooth included).
    sample = np.linspace(0, n - 1, BASELINE_POINTS).astype(int)
    start = time.perf_counter()
    worst = 0.0
    for k in sample:
        total = 0.0
        for slot in range(result.pair_tooth.shape[0]):
            tooth = result.pair_tooth[slot, k]
            if tooth >= 0:
                total += baseline_pair_stiffness(cracked, result.pair_position[slot, k], tooth == crack.tooth)
        worst = max(worst, abs(result.stiffness[k] / total - 1))
    per_point = (time.perf_counter() - start) / BASELINE_POINTS
    baseline_revolution = per_point * n

    print(f"TVMS of one pinion revolution, {POINTS_PER_MESH} points per mesh ({n} points)")
    print(f"{'method':<44}{'best [s]':>12}{'median [s]':>12}{'vs baseline':>14}")
    print(f"{'baseline: quad per point (scaled from ' + str(BASELINE_POINTS) + ')':<44}"
          f"{baseline_revolution:>12.3f}{baseline_revolution:>12.3f}{1.0:>13.0f}x")
    for label, (best, median) in (("healthy, from scratch (profiles + tables)", t_healthy),
                                  ("2 mm crack, with_crack() on healthy model", t_cracked)):
        print(f"{label:<44}{best:>12.5f}{median:>12.5f}{baseline_revolution / median:>13.0f}x")
    print(f"largest relative difference to the quadrature baseline: {worst:.2e}")
    print(f"target: < 0.1 s per revolution -> {'met' if max(t_healthy[1], t_cracked[1]) < 0.1 else 'NOT met'}")


if __name__ == "__main__":
    main()
