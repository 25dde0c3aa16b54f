"""Grid lock: non-mesh-order content of a healthy, noise-free synchronous average against speed.

Usage::

    python benchmarks/grid_lock.py [--channel NAME] [--revolutions N] [--internal-rate-hz R] [--against REV]

For each speed (pairs: one where the 204.8 kHz internal grid locks to the mesh, one 0.37 rpm
off it) the simulator runs noise-free at the defaults, the channel is resampled onto 1024 points
per pinion revolution and averaged over ``N`` revolutions, and the RMS of the non-mesh orders in
the usable band (orders 1 .. 0.95 x usable band / shaft frequency that are no multiple of the
mesh order) is printed beside that of a 0.5 mm / 50 degree crack and of the healthy run at the
default noise. A healthy gear has no non-mesh content; what there is comes from the numerics.
Locked speeds used to show it tens of times larger than off them (docs/dynamics.md, "Grid lock").

``--against REV`` measures the same table at another revision of the project (checked out into
a temporary git worktree, run in a subprocess of this interpreter) and prints the ratio of
healthy content, REV over the work tree, speed by speed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from gear_vibration_sim.numerics.limits import DEFAULT_INTERNAL_RATE_HZ

ROOT = Path(__file__).resolve().parents[1]
SPEEDS_RPM = (1920.0, 2400.0, 2400.37, 3000.0, 3000.37, 4800.0, 4800.37)


def measure(channel: str, revolutions: int, internal_rate_hz: float) -> dict[str, dict[str, float]]:
    """``{speed: {"healthy", "crack_0.5mm", "noise"}}`` non-mesh RMS (the channel's unit)."""
    from gear_monitor.detection.resampling import resample_revolutions
    from gear_vibration_sim.model.crack import RootCrack
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.numerics.channels import MEASURED_CHANNELS
    from gear_vibration_sim.numerics.engine import StreamingEngine

    pair = load_gear_pair()
    quiet = dict(noise_std=0.0, noise_reference=np.zeros(len(MEASURED_CHANNELS)))
    quiet["internal_rate_hz"] = internal_rate_hz
    points = 1024

    def non_mesh_rms(speed_rpm: float, **options) -> float:
        engine = StreamingEngine(pair, speed_rpm=speed_rpm, **options)
        engine.advance(round(0.05 * engine.sample_rate))                  # start-up transient
        block = engine.advance(round(revolutions * 60.0 / speed_rpm * engine.sample_rate))
        samples = resample_revolutions(block.column("time_s"), block.column("pinion_angle_rad"),
                                       block.column(channel), points,
                                       sample_rate_hz=engine.sample_rate).revolutions.samples
        amplitude = 2.0 * np.abs(np.fft.rfft(samples.mean(axis=0))) / points
        orders = np.arange(amplitude.size)
        top = 0.95 * engine.usable_band_hz * 60.0 / speed_rpm
        non_mesh = (orders > 0) & (orders < top) & (orders % pair.pinion.teeth != 0)
        return float(np.sqrt(np.sum(amplitude[non_mesh] ** 2) / 2.0))

    return {f"{speed:g}": {"healthy": non_mesh_rms(speed, **quiet),
                           "crack_0.5mm": non_mesh_rms(speed, crack=RootCrack.from_mm_deg(0.5, 50.0), **quiet),
                           "noise": non_mesh_rms(speed, internal_rate_hz=internal_rate_hz)}
            for speed in SPEEDS_RPM}


def measure_at(revision: str, channel: str, revolutions: int, internal_rate_hz: float
               ) -> dict[str, dict[str, float]]:
    """:func:`measure` run on ``revision`` of the repository, in a temporary worktree."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), revision],
                       check=True, capture_output=True)
        try:
            env = dict(os.environ, PYTHONPATH=str(tree))
            done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--channel", channel,
                                   "--revolutions", str(revolutions), "--internal-rate-hz",
                                   repr(internal_rate_hz), "--json"],
                                  cwd=tree, env=env, check=True, capture_output=True, text=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                           check=True, capture_output=True)
    return json.loads(done.stdout)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--channel", default="pinion_y_acc_m_s2")
    parser.add_argument("--revolutions", type=int, default=80)
    parser.add_argument("--internal-rate-hz", type=float, default=DEFAULT_INTERNAL_RATE_HZ)
    parser.add_argument("--against", metavar="REV", help="also measure this revision and compare")
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    table = measure(args.channel, args.revolutions, args.internal_rate_hz)
    if args.json:
        print(json.dumps(table))
        return 0
    other = measure_at(args.against, args.channel, args.revolutions, args.internal_rate_hz) if args.against else None
    print(f"non-mesh RMS of the {args.revolutions}-revolution TSA of {args.channel}, usable band, "
          f"internal rate {args.internal_rate_hz:g} Hz")
    header = f"{'speed rpm':>10} {'healthy':>10} {'0.5 mm':>10} {'noise':>10} {'healthy/0.5 mm':>15}"
    print(header + (f" {args.against + ' healthy':>16} {'ratio':>8}" if other else ""))
    for speed, row in table.items():
        line = (f"{speed:>10} {row['healthy']:10.3g} {row['crack_0.5mm']:10.3g} {row['noise']:10.3g}"
                f" {row['healthy'] / row['crack_0.5mm']:15.3f}")
        if other:
            line += f" {other[speed]['healthy']:16.3g} {other[speed]['healthy'] / row['healthy']:8.1f}"
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
