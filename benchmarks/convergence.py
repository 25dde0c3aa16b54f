"""Convergence study of the Newmark integration (docs/dynamics.md, README "Dynamics").

For a healthy pinion and a 2 mm / 50 deg crack at the defaults (2400 rpm, default torque, 25.6 kHz
output, noise off), the mesh deflection delta at the output samples is compared with a reference
integrated at 3.2 MHz (average acceleration), after the 10 ms start-up transient:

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

DURATION_S = 0.06
REFERENCE_RATE_HZ = 3.2e6
CASES = (("average acceleration (default)", kernel.AVERAGE_ACCELERATION, (50e3, 100e3, 200e3, 400e3)),
         ("Fox-Goodwin, beta = 1/12", kernel.FOX_GOODWIN, (50e3, 100e3, 200e3)))


def deflection(pair, crack, rate, beta):
    engine = StreamingEngine(pair, crack=crack, noise_std=0.0, internal_rate_hz=rate, newmark_beta=beta)
    result = simulate.run(engine, DURATION_S)
    start = int(round(simulate.DEFAULT_TRANSIENT_S * engine.sample_rate))
    return result.column("mesh_deflection_m")[start:], result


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
            for rate in rates:
                x, _ = deflection(pair, crack, rate, beta)
                peak, worst, rms = errors(x, reference)
                print(f"| {label} | {name} | {rate / 1e3:.0f} kHz | {100 * peak:+.3f} % | {100 * worst:.3f} % | "
                      f"{100 * rms:.3f} % |")


if __name__ == "__main__":
    main()
