"""Paper section 4.2: peak mesh deflection for crack depths and angles, beside the paper's values.

2400 rpm, the default torque (calibrated so that the healthy raw peak is the paper's 1.25e-7 m),
noise off, 0.1 s runs, peak after the 10 ms start-up transient. The paper's values are the raw
Newmark solution, so the model is compared on its raw response: the integrator's own samples at
the default internal rate, without the output stage's anti-aliasing filter. The peaks of the
default 25.6 kHz output, which passes only the usable band, are printed beside them.

    python benchmarks/reproduce_section42.py
"""

from __future__ import annotations

from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics import simulate
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_INTERNAL_RATE_HZ

PAPER_DEPTH = {0.5: 1.28, 1.0: 1.32, 1.5: 1.36, 2.0: 1.45}     # x 1e-7 m, crack angle 50 deg
PAPER_ANGLE = {20: 1.27, 30: 1.29, 40: 1.31, 50: 1.33}         # x 1e-7 m, crack depth 1.0 mm


def peak(pair, crack, raw: bool = True, **engine) -> float:
    """Peak delta of the raw response (``raw``) or of the default output; ``engine``: further
    arguments of :class:`StreamingEngine` (e.g. ``torque_Nm``)."""
    rate = {"sample_rate_hz": DEFAULT_INTERNAL_RATE_HZ} if raw else {}
    result = simulate.run(StreamingEngine(pair, crack=crack, noise_std=0.0, **rate, **engine), 0.1)
    return result.as_dict()["max_mesh_displacement_m"]


def table(title, cases, paper, pair):
    print(f"\n{title}")
    print("| crack | peak delta, raw response [1e-7 m] | paper [1e-7 m] | default output [1e-7 m] |")
    print("|---|---|---|---|")
    raw, output = [], []
    for key, crack in cases:
        raw.append(peak(pair, crack) / 1e-7)
        output.append(peak(pair, crack, raw=False) / 1e-7)
        print(f"| {key[0]} | {raw[-1]:.3f} | {paper[key[1]]:.2f} | {output[-1]:.3f} |")
    first, last = list(paper.values())[0], list(paper.values())[-1]
    print(f"| increase first -> last | {100 * (raw[-1] / raw[0] - 1):+.1f} % | "
          f"{100 * (last / first - 1):+.1f} % | {100 * (output[-1] / output[0] - 1):+.1f} % |")


def main() -> None:
    pair = load_gear_pair()
    print(f"healthy peak delta: raw {peak(pair, None) / 1e-7:.3f} e-7 m, default output "
          f"{peak(pair, None, raw=False) / 1e-7:.3f} e-7 m (paper: about 1.25e-7 m)")
    table("Depth series, crack angle 50 deg",
          [((f"{q:g} mm, 50 deg", q), RootCrack.from_mm_deg(q, 50)) for q in PAPER_DEPTH], PAPER_DEPTH, pair)
    table("Angle series, crack depth 1.0 mm",
          [((f"1.0 mm, {a} deg", a), RootCrack.from_mm_deg(1.0, a)) for a in PAPER_ANGLE], PAPER_ANGLE, pair)


if __name__ == "__main__":
    main()
