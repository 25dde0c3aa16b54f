"""Convergence study of the Newmark integration (docs/dynamics.md, README "Dynamics").

For a healthy pinion and a 2 mm / 50 deg crack at the defaults (2400 rpm, default torque, noise
off), the raw response (the integrator's own samples, no output filter: the filter's design
changes with the internal rate and would mix its differences into the integration error) is
compared with a reference integrated at 3.2768 MHz (average acceleration), after the 10 ms
start-up transient. The internal rates are multiples of the 25.6 kHz output rate, the ones the
engine uses; the errors are taken on the 25.6 kHz grid that all rates share:

* peak error: relative error of the peak value max(delta) (the quantity of the paper's section 4.2)
* max error: max |delta - delta_ref| / max(delta_ref)
* RMS error: rms(delta - delta_ref) / rms(delta_ref)

    python benchmarks/convergence.py
"""

from __future__ import annotations

import numpy as np

from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.numerics import kernel, simulate
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_SAMPLE_RATE_HZ

DURATION_S = 0.06
GRID_HZ = DEFAULT_SAMPLE_RATE_HZ
REFERENCE_RATE_HZ = 128 * GRID_HZ
CASES = (("average acceleration (default)", kernel.AVERAGE_ACCELERATION, (2, 4, 8, 16)),
         ("Fox-Goodwin, beta = 1/12", kernel.FOX_GOODWIN, (4, 8)))   # 51.2 kHz is below its bound


def deflection(pair, crack, rate, beta):
    """Raw delta after the transient, on the common grid."""
    engine = StreamingEngine(pair, crack=crack, noise_std=0.0, sample_rate_hz=rate,
                             internal_rate_hz=rate, newmark_beta=beta)
    result = simulate.run(engine, DURATION_S)
    start = int(round(simulate.DEFAULT_TRANSIENT_S * GRID_HZ)) * round(rate / GRID_HZ)
    return result.column("mesh_deflection_m")[start::round(rate / GRID_HZ)], result


def errors(x, ref):
    e = x - ref
    return (x.max() / ref.max() - 1.0, np.abs(e).max() / ref.max(), np.sqrt(np.mean(e ** 2) / np.mean(ref ** 2)))


def main() -> None:
    pair = load_gear_pair()
    print("| pinion | integrator | internal rate | peak error | max error | RMS error |")
    print("|---|---|---|---|---|---|")
    for label, crack in (("healthy", None), ("2 mm, 50 deg", RootCrack.from_mm_deg(2.0, 50.0))):
        reference, _ = deflection(pair, crack, REFERENCE_RATE_HZ, kernel.AVERAGE_ACCELERATION)
        for name, beta, rates in CASES:
            for multiple in rates:
                rate = multiple * GRID_HZ
                x, _ = deflection(pair, crack, rate, beta)
                peak, worst, rms = errors(x, reference)
                print(f"| {label} | {name} | {rate / 1e3:.1f} kHz | {100 * peak:+.3f} % | {100 * worst:.3f} % | "
                      f"{100 * rms:.3f} % |")


if __name__ == "__main__":
    main()
