"""Benchmark: real-time factor of the streaming engine at the default settings, with its error.

Prints simulated seconds per wall second (one core) of ``StreamingEngine.advance`` in 50 ms blocks
(the node's block size), for the default average-acceleration integrator at 204.8 kHz (25.6 kHz
output; also at the 51.2 kHz output, at 200 kHz with the former 20 kHz output, with the demo's
operating profile, and measuring only the sensors' channels) and for the Fox-Goodwin option
at 102.4 kHz, each with its peak error of delta against a 3.2 MHz reference; and,
as the baseline measured in the same run, a straightforward Newmark loop in numpy (one 6x6 solve per
step, no event splitting) at the same 200 kHz step. Then where the default engine's time goes,
in milliseconds per simulated second: the integration kernel, the output stage (anti-aliasing
filter, derived channels, noise) and the Python around them.

    python benchmarks/bench_dynamics.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from gear_vibration_sim.model.dynamics import DOF, GearDynamics
from gear_vibration_sim.model.params import load_gear_pair
from gear_vibration_sim.model.stiffness import MeshStiffnessModel
from gear_vibration_sim.numerics import kernel, output_stage, simulate
from gear_vibration_sim.numerics.channels import SENSOR_CHANNELS
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    samples_per_block,
)
from gear_vibration_sim.numerics.mesh_tables import MeshTables
from gear_vibration_sim.numerics.operating import DEMO_PROFILE

RUN_S = 2.0
#: Repeats of every timing; the best counts (this machine's speed varies from run to run).
REPEATS = 5


def _block(engine: StreamingEngine) -> int:
    """Samples of one 50 ms block at the engine's output rate."""
    return samples_per_block(engine.sample_rate)


def engine_rtf(pair, channels=None, **options) -> float:
    """Real-time factor of ``advance(block, channels=channels)``, best of REPEATS."""
    engine = StreamingEngine(pair, **options)
    engine.advance(_block(engine))                                  # compiled code warm
    best = math.inf
    for _ in range(REPEATS):
        start = time.perf_counter()
        for _ in range(int(RUN_S / DEFAULT_BLOCK_DURATION_S)):
            engine.advance(_block(engine), channels=channels)
        best = min(best, time.perf_counter() - start)
    return RUN_S / best


def time_split(pair) -> tuple[float, float, float]:
    """(kernel, output stage, rest) of the default engine, ms per simulated second, best of REPEATS."""
    engine = StreamingEngine(pair)
    engine.advance(_block(engine))
    stages = {"integrate": kernel, "measure": output_stage}
    spent = dict.fromkeys(stages, 0.0)

    def timed(name, function):
        def wrapper(*args):
            start = time.perf_counter()
            result = function(*args)
            spent[name] += time.perf_counter() - start
            return result
        return wrapper

    originals = {name: getattr(module, name) for name, module in stages.items()}
    for name, module in stages.items():
        setattr(module, name, timed(name, originals[name]))
    try:
        best = None
        for _ in range(REPEATS):
            spent.update(integrate=0.0, measure=0.0)
            start = time.perf_counter()
            for _ in range(int(RUN_S / DEFAULT_BLOCK_DURATION_S)):
                engine.advance(_block(engine))
            total = time.perf_counter() - start
            split = (spent["integrate"], spent["measure"], total - spent["integrate"] - spent["measure"])
            if best is None or sum(split) < sum(best):
                best = split
    finally:
        for name, module in stages.items():
            setattr(module, name, originals[name])
    return tuple(1e3 * part / RUN_S for part in best)


def peak_error(pair, **options) -> float:
    def peak(**kw):
        result = simulate.run(StreamingEngine(pair, noise_std=0.0, **kw), 0.06)
        return result.as_dict()["max_mesh_displacement_m"]
    rate = {"sample_rate_hz": options["sample_rate_hz"]} if "sample_rate_hz" in options else {}
    return peak(**options) / peak(internal_rate_hz=3.2e6, **rate) - 1.0


def numpy_newmark_rtf(pair, rate=200e3, steps=4000) -> float:
    """Textbook Newmark (average acceleration), K and C rebuilt and solved every step."""
    dyn = GearDynamics(MeshStiffnessModel(pair))
    tables = MeshTables.from_model(dyn.stiffness_model)
    h, beta, gamma = 1.0 / rate, 0.25, 0.5
    omega = DEFAULT_SPEED_RPM * math.pi / 30
    mass = np.diag(dyn.mass)
    load = np.zeros(DOF)
    load[2], load[5] = DEFAULT_TORQUE_NM, -dyn.gear_torque(DEFAULT_TORQUE_NM)
    d = dyn.static_deflection(*tables.state(dyn, 0.0), DEFAULT_TORQUE_NM)
    v, a = np.zeros(DOF), np.zeros(DOF)
    start = time.perf_counter()
    for n in range(steps):
        k, u = tables.state(dyn, omega * (n + 1) * h)
        stiffness = np.diag(dyn.support_stiffness) + k * np.outer(u, dyn.mesh_vector)
        damping = np.diag(dyn.support_damping) + dyn.mesh_damping * np.outer(u, dyn.mesh_vector)
        d_pred = d + h * v + (0.5 - beta) * h * h * a
        v_pred = v + (1 - gamma) * h * a
        a = np.linalg.solve(mass + gamma * h * damping + beta * h * h * stiffness,
                            load - damping @ v_pred - stiffness @ d_pred)
        a -= dyn.rigid_mode * (dyn.rigid_mode @ (dyn.mass * a)) / (dyn.rigid_mode @ (dyn.mass * dyn.rigid_mode))
        d, v = d_pred + beta * h * h * a, v_pred + gamma * h * a
    return steps * h / (time.perf_counter() - start)


def main() -> None:
    pair = load_gear_pair()
    baseline = numpy_newmark_rtf(pair)
    rows = [
        ("baseline: numpy Newmark loop, 200 kHz, no event splitting", baseline, None),
        ("engine, average acceleration, 204.8 kHz, 51.2 kHz output", engine_rtf(pair, sample_rate_hz=51_200.0),
         peak_error(pair, sample_rate_hz=51_200.0)),
        ("engine, average acceleration, 204.8 kHz, 25.6 kHz output (default)", engine_rtf(pair),
         peak_error(pair)),
        ("engine, average acceleration, 200 kHz, 20 kHz output", engine_rtf(pair, sample_rate_hz=20_000.0),
         peak_error(pair, sample_rate_hz=20_000.0)),
        ("engine, Fox-Goodwin beta = 1/12, 100 kHz", engine_rtf(pair, internal_rate_hz=100e3, newmark_beta=kernel.FOX_GOODWIN),
         peak_error(pair, internal_rate_hz=100e3, newmark_beta=kernel.FOX_GOODWIN)),
        ("engine, average acceleration, default output, noise off", engine_rtf(pair, noise_std=0.0), None),
        ("engine, default output, operating profile of the demo", engine_rtf(pair, profile=DEMO_PROFILE), None),
        ("engine, default output, the sensors' channels only", engine_rtf(pair, channels=SENSOR_CHANNELS), None),
    ]
    print(f"real-time factor (simulated s per wall s, one core), {RUN_S:g} s runs in 50 ms blocks, best of {REPEATS}")
    print(f"{'configuration':<72}{'RTF':>9}{'vs baseline':>13}{'peak error':>12}")
    for label, rtf, error in rows:
        err = "" if error is None else f"{100 * error:+.2f} %"
        print(f"{label:<72}{rtf:>8.1f}x{rtf / baseline:>12.0f}x{err:>12}")
    integrate, measure, rest = time_split(pair)
    engine_steps_per_s = StreamingEngine(pair, noise_std=0.0, noise_reference=np.zeros(20)).internal_rate
    print(f"default engine, ms per simulated second: kernel {integrate:.2f} ({engine_steps_per_s:,.0f} Newmark steps), "
          f"output stage {measure:.2f} (filter, noise), Python per block {rest:.2f}")


if __name__ == "__main__":
    main()
