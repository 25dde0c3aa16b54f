"""Command line: ``gear-sim <command>``.

Commands
--------
tvms
    Time-varying mesh stiffness and load-sharing ratio of the pair, healthy or cracked.
simulate
    Offline run of the 6-DOF dynamics, faster than real time.
run
    The ROS 2 simulator node (:mod:`gear_vibration_sim.cli.run`).
scenario
    Labelled recordings of a scenario file, in parallel (:mod:`gear_vibration_sim.cli.scenario`).

The parser is built from light modules only; each command imports what it needs (numpy for
``tvms``; scipy and numba through the engine for ``simulate``; rclpy for ``run``) when it runs.
"""

from __future__ import annotations

if __name__ == "__main__":      # run as a program: a Ctrl-C during the imports below exits 0
    from gear_vibration_sim.shutdown import exit_quietly_on_signals
    exit_quietly_on_signals()

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from gear_vibration_sim.bag.format import COMPRESSION_CHOICES
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.limits import (
    DEFAULT_NOISE_STD,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
    check_offline_duration_s,
    check_sample_rate_hz,
    check_speed_rpm,
    random_seed,
)
from gear_vibration_sim.numerics.operating import OperatingProfile

from . import run as node_command
from . import scenario as scenario_command
from .commands import Command, add_compression_option, run_command_line
from .commands import build_parser as build_program_parser
from .figures import paper_tvms_figure, require_matplotlib, save_figure
from .output_files import atomic_output, check_output_path

if TYPE_CHECKING:
    from gear_vibration_sim.model.crack import RootCrack
    from gear_vibration_sim.model.params import GearPair
    from gear_vibration_sim.model.stiffness import MeshStiffness

PROG = "gear-sim"

#: The paper's crack series of section 3: Fig. 7 varies the depth at one angle, Fig. 8 the angle
#: at one depth.
PAPER_FIG7_DEPTHS_MM = (0.5, 1.0, 1.5, 2.0)
PAPER_FIG7_ANGLE_DEG = 50.0
PAPER_FIG8_ANGLES_DEG = (20.0, 30.0, 40.0, 50.0)
PAPER_FIG8_DEPTH_MM = 1.0
DESCRIPTION = """\
Spur-gear pair with a tooth-root crack (after Ren et al., Machines 2022, 10, 664): mesh
stiffness, offline dynamics and the real-time ROS 2 simulator node."""
EPILOG = """\
'gear-sim COMMAND --help' shows a command's options and examples.

examples:
  gear-sim tvms --crack-depth-mm 1.0 --json
  gear-sim run --ros-args -r __ns:=/gearbox1 -p speed_rpm:=3000.0"""


def _add_config(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="gear-pair YAML (default: the paper's Table 2, config/paper_table2.yaml)")


def _pair_dict(pair: GearPair) -> dict:
    """Gear-pair parameters as plain JSON-able data."""
    import dataclasses
    return dataclasses.asdict(pair)


def _tvms_cases(args: argparse.Namespace) -> list[RootCrack]:
    from gear_vibration_sim.model.crack import RootCrack
    if args.paper_figures:
        if args.crack_depth_mm is not None or args.crack_angle_deg is not None:
            raise ParameterError("--crack-depth-mm/--crack-angle-deg",
                                 f"{args.crack_depth_mm} / {args.crack_angle_deg}",
                                 "no values together with --paper-figures, which takes the paper's "
                                 "own series")
        tooth = args.cracked_tooth
        return ([RootCrack.from_mm_deg(d, PAPER_FIG7_ANGLE_DEG, tooth) for d in PAPER_FIG7_DEPTHS_MM]
                + [RootCrack.from_mm_deg(PAPER_FIG8_DEPTH_MM, a, tooth) for a in PAPER_FIG8_ANGLES_DEG
                   if a != PAPER_FIG7_ANGLE_DEG])
    depths = args.crack_depth_mm if args.crack_depth_mm is not None else [0.0]
    angles = args.crack_angle_deg if args.crack_angle_deg is not None else [50.0]
    if len(depths) > 1 and len(angles) > 1:
        raise ParameterError("--crack-depth-mm/--crack-angle-deg", f"{depths} / {angles}",
                             "several values for one of the two only (the other is held fixed)")
    return [RootCrack.from_mm_deg(d, a, args.cracked_tooth) for d in depths for a in angles]


def _case_label(crack: RootCrack) -> str:
    return "healthy" if crack.is_healthy else f"q = {crack.depth_mm:g} mm, {crack.angle_deg:g} deg"


def _write_tvms_csv(path: Path, results: list[tuple[RootCrack, MeshStiffness]]) -> None:
    if len(results) == 1:
        results[0][1].to_csv(path)
        return
    import numpy as np
    columns, header = [results[0][1].angle], ["pinion_angle_rad"]
    for crack, result in results:
        tag = f"q{crack.depth_mm:g}mm_a{crack.angle_deg:g}deg"
        columns.append(result.stiffness)
        header.append(f"tvms_N_per_m_{tag}")
        for slot in range(result.lsr.shape[0]):
            columns.append(result.lsr[slot])
            header.append(f"lsr_pair{slot + 1}_{tag}")
    np.savetxt(path, np.column_stack(columns), delimiter=",", header=",".join(header),
               comments="", fmt="%.9g")


def cmd_tvms(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """``gear-sim tvms``: TVMS, LSR and summary figures."""
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.model.stiffness import MeshStiffnessModel

    if args.csv:
        check_output_path("--csv", args.csv, args.overwrite)
    if args.plot:
        check_output_path("--plot", args.plot)
    pair = load_gear_pair(args.config)
    cases = _tvms_cases(args)
    if args.plot:
        require_matplotlib()
    healthy = MeshStiffnessModel(pair)
    results = [(crack, healthy.with_crack(crack).revolution(args.points_per_mesh)) for crack in cases]
    report = dict(results[0][1].as_dict())
    report["parameters"] = {
        "config": str(args.config) if args.config else "paper_table2.yaml",
        "points_per_mesh": args.points_per_mesh, "cracked_tooth": args.cracked_tooth,
        "crack_depth_mm": cases[0].depth_mm, "crack_angle_deg": cases[0].angle_deg,
        "gear_pair": _pair_dict(pair)}
    report["cases"] = [{"crack_depth_mm": c.depth_mm, "crack_angle_deg": c.angle_deg, **r.as_dict()}
                       for c, r in results]
    if args.csv:
        with atomic_output("--csv", args.csv) as temporary:
            _write_tvms_csv(temporary, results)
    if args.plot and args.paper_figures:
        depth_series = [(_case_label(c), r) for c, r in sorted(results, key=lambda cr: cr[0].depth)
                        if c.angle_deg == PAPER_FIG7_ANGLE_DEG]
        angle_series = [(_case_label(c), r) for c, r in sorted(results, key=lambda cr: cr[0].angle)
                        if c.depth_mm == PAPER_FIG8_DEPTH_MM]
        save_figure(paper_tvms_figure(healthy.revolution(args.points_per_mesh), depth_series, angle_series),
                    args.plot, args.json)
    elif args.plot:
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
        tooth = cases[0].tooth
        if not all(c.is_healthy for c in cases):
            healthy.revolution(args.points_per_mesh).plot(axes, label="healthy", tooth=tooth)
        for crack, result in results:
            result.plot(axes, label=_case_label(crack), tooth=tooth)
        axes[0].set_title(f"TVMS and LSR, pinion tooth {tooth} (contact ratio {healthy.contact_ratio:.3f})")
        save_figure(fig, args.plot, args.json)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        for crack, result in results:
            s = result.as_dict()
            print(f"{_case_label(crack)}: mean {s['mean_stiffness_N_per_m']:.4g} N/m, "
                  f"min {s['min_stiffness_N_per_m']:.4g}, max {s['max_stiffness_N_per_m']:.4g}, "
                  f"single-pair mean {s['single_pair_mean_N_per_m']:.4g}, "
                  f"double-pair mean {s['double_pair_mean_N_per_m']:.4g}, "
                  f"cracked-interval reduction {100 * s['cracked_interval_mean_reduction']:.2f} %")
        print(f"contact ratio {healthy.contact_ratio:.4f}, Hertz stiffness {healthy.hertz_stiffness:.4g} N/m")
    return 0


class ProgressBar:
    """A one-line progress bar on stderr (only drawn when stderr is a terminal, or forced)."""

    def __init__(self, label: str, enabled: bool | None = None, width: int = 40):
        self.label = label
        self.width = width
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._shown = -1

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        percent = int(100 * fraction)
        if percent == self._shown:
            return
        self._shown = percent
        filled = int(self.width * fraction)
        sys.stderr.write(f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {percent:3d} %")
        if fraction >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


#: ``OperatingProfile`` fields as ``gear-sim simulate`` options (``--speed-wander-fraction`` ...).
_PROFILE_FIELDS = {
    "speed_wander_fraction": "half width of the slow speed wander, fraction of the speed (0 = off)",
    "speed_wander_time_s": "its correlation time",
    "speed_jitter_fraction": "half width of the fast speed jitter, fraction of the speed (0 = off)",
    "speed_jitter_time_s": "its correlation time",
    "torque_band_fraction": "half width of the torque variation, fraction of the torque (0 = off)",
    "torque_time_s": "its correlation time",
}


def cmd_simulate(args: argparse.Namespace, argv: Sequence[str]) -> int:
    """``gear-sim simulate``: offline run, summary, figure and MCAP file."""
    from gear_vibration_sim.model.crack import RootCrack
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.numerics import simulate
    from gear_vibration_sim.numerics.engine import StreamingEngine

    if args.out:
        check_output_path("--out", args.out, args.overwrite)
    if args.plot:
        check_output_path("--plot", args.plot)
    # Only a figure needs the samples; the report's figures are accumulated block by block.
    keep_samples = bool(args.plot)
    check_offline_duration_s(args.duration_s, check_sample_rate_hz(args.sample_rate_hz),
                             keep_samples=keep_samples)
    check_speed_rpm(args.speed_rpm)
    pair = load_gear_pair(args.config)
    crack = RootCrack.from_mm_deg(args.crack_depth_mm, args.crack_angle_deg, args.cracked_tooth)
    if args.plot:
        require_matplotlib()
    profile = OperatingProfile(**{name: getattr(args, name) for name in _PROFILE_FIELDS})
    seed = random_seed() if args.seed is None else args.seed
    engine = StreamingEngine(pair, speed_rpm=args.speed_rpm, torque_Nm=args.torque_Nm, crack=crack,
                             sample_rate_hz=args.sample_rate_hz, noise_std=args.noise_std, seed=seed,
                             profile=profile)
    long_run = args.duration_s * engine.internal_rate > 2e6
    progress = ProgressBar("simulate", True if args.progress else (None if long_run else False))
    if args.out:
        from gear_vibration_sim.messages.run_writer import McapRunWriter
        block_write_s = 0.0        # in the writer during the loop; close_s after it

        def write_block(block) -> None:
            nonlocal block_write_s
            start = time.perf_counter()
            writer.write_block(block)
            block_write_s += time.perf_counter() - start

        with atomic_output("--out", args.out) as temporary:
            writer = McapRunWriter(temporary, engine, frame_id=args.frame_id, overwrite=True,
                                   compression=COMPRESSION_CHOICES[args.compression])
            try:
                result = simulate.run(engine, args.duration_s, on_block=write_block,
                                      progress=progress, keep_samples=keep_samples)
            finally:
                start = time.perf_counter()
                writer.close()
                close_s = time.perf_counter() - start
    else:
        result = simulate.run(engine, args.duration_s, progress=progress, keep_samples=keep_samples)
    report = result.as_dict()
    if args.out:
        # wall_s is the whole loop, the writer's calls included.
        report["simulate_s"] = report["wall_s"] - block_write_s
        report["write_s"] = block_write_s + close_s
    report["parameters"] = {
        "config": str(args.config) if args.config else "paper_table2.yaml",
        "duration_s": args.duration_s, "crack_depth_mm": args.crack_depth_mm,
        "crack_angle_deg": args.crack_angle_deg, "cracked_tooth": args.cracked_tooth,
        "torque_Nm": args.torque_Nm, "speed_rpm": args.speed_rpm,
        "sample_rate_hz": args.sample_rate_hz, "internal_rate_hz": engine.internal_rate,
        "noise_std": args.noise_std, "seed": seed, "out": str(args.out) if args.out else None,
        **{name: getattr(profile, name) for name in _PROFILE_FIELDS}}
    if args.plot:
        axes = result.plot()
        axes[0].set_title(f"{_case_label(crack)}, {args.speed_rpm:g} rpm, {args.torque_Nm:g} N m")
        save_figure(axes[0].figure, args.plot, args.json)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(f"{_case_label(crack)}: peak delta {report['max_mesh_displacement_m']:.4g} m, "
              f"peak |y_p| {report['max_abs_pinion_y_m']:.4g} m, impact period {report['impact_period_s']:.4g} s, "
              f"{report['steps']} steps in {report['wall_s']:.3g} s ({report['realtime_factor']:.1f}x real time), "
              f"seed {seed}")
    return 0


def _add_tvms_arguments(tvms: argparse.ArgumentParser) -> None:
    _add_config(tvms)
    tvms.add_argument("--crack-depth-mm", type=float, nargs="+", default=None, metavar="MM",
                      help="crack depth q_c; several values overlay (default 0 = healthy)")
    tvms.add_argument("--crack-angle-deg", type=float, nargs="+", default=None, metavar="DEG",
                      help="crack angle to the tooth centre line; several values overlay (default 50)")
    tvms.add_argument("--paper-figures", action="store_true",
                      help="the paper's series instead of --crack-*: depths "
                           f"{', '.join(f'{d:g}' for d in PAPER_FIG7_DEPTHS_MM)} mm at {PAPER_FIG7_ANGLE_DEG:g} deg "
                           f"and angles {', '.join(f'{a:g}' for a in PAPER_FIG8_ANGLES_DEG)} deg at "
                           f"{PAPER_FIG8_DEPTH_MM:g} mm; --plot draws Figs. 7-8 side by side")
    tvms.add_argument("--cracked-tooth", type=int, default=0, metavar="I",
                      help="index of the cracked pinion tooth (default 0)")
    tvms.add_argument("--points-per-mesh", type=int, default=200, metavar="N",
                      help="angle samples per mesh period (default 200)")
    tvms.add_argument("--json", action="store_true", help="print one JSON object")
    tvms.add_argument("--csv", type=Path, metavar="FILE", help="write angle, TVMS and LSR per pair")
    tvms.add_argument("--overwrite", action="store_true", help="replace an existing --csv file")
    tvms.add_argument("--plot", type=Path, metavar="FILE.png", help="draw TVMS and LSR")


def _add_simulate_arguments(sim: argparse.ArgumentParser) -> None:
    _add_config(sim)
    sim.add_argument("--duration-s", type=float, default=0.1, metavar="S", help="simulated time (default 0.1)")
    sim.add_argument("--crack-depth-mm", type=float, default=0.0, metavar="MM", help="crack depth (default 0)")
    sim.add_argument("--crack-angle-deg", type=float, default=50.0, metavar="DEG", help="crack angle (default 50)")
    sim.add_argument("--cracked-tooth", type=int, default=0, metavar="I", help="cracked pinion tooth (default 0)")
    sim.add_argument("--torque-Nm", type=float, default=DEFAULT_TORQUE_NM, metavar="NM",
                     help=f"pinion torque (default {DEFAULT_TORQUE_NM:g})")
    sim.add_argument("--speed-rpm", type=float, default=DEFAULT_SPEED_RPM, metavar="RPM",
                     help=f"pinion speed (default {DEFAULT_SPEED_RPM:g})")
    sim.add_argument("--sample-rate-hz", type=float, default=DEFAULT_SAMPLE_RATE_HZ, metavar="HZ",
                     help=f"output sample rate (default {DEFAULT_SAMPLE_RATE_HZ:g})")
    sim.add_argument("--noise-std", type=float, default=DEFAULT_NOISE_STD, metavar="F",
                     help=f"measurement noise, fraction of the healthy RMS (default {DEFAULT_NOISE_STD:g}; 0 = off)")
    sim.add_argument("--seed", type=int, default=None,
                     help="noise and operating-profile seed (default: a random one, as the node's, "
                          "printed in the report)")
    from gear_vibration_sim.numerics.operating import OperatingProfile
    defaults = OperatingProfile()
    for name, text in _PROFILE_FIELDS.items():
        sim.add_argument("--" + name.replace("_", "-"), type=float, default=getattr(defaults, name),
                         metavar="S" if name.endswith("_s") else "F",
                         help=f"{text} (default {getattr(defaults, name):g})")
    sim.add_argument("--out", type=Path, metavar="FILE.mcap", help="write the node's messages to MCAP")
    sim.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_compression_option(sim)
    sim.add_argument("--frame-id", default="gearbox", help="gearbox name in the messages (default gearbox)")
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.add_argument("--plot", type=Path, metavar="FILE.png", help="draw delta and pinion acceleration")
    sim.add_argument("--progress", action="store_true", help="draw the progress bar even when not a terminal")


COMMANDS: dict[str, Command] = {
    "tvms": Command(
        "time-varying mesh stiffness and load-sharing ratio", _add_tvms_arguments, cmd_tvms,
        description="TVMS by the potential-energy method (paper section 2).",
        epilog="examples:\n"
               "  gear-sim tvms --json\n"
               "  gear-sim tvms --crack-depth-mm 0.5 1.0 2.0 --csv tvms.csv --plot tvms.png\n"
               "  gear-sim tvms --paper-figures --plot figs7_8.png"),
    "simulate": Command(
        "offline run of the 6-DOF dynamics", _add_simulate_arguments, cmd_simulate,
        description="Offline run of the 6-DOF model (paper section 4), faster than real time.",
        epilog="examples:\n"
               "  gear-sim simulate --duration-s 1 --crack-depth-mm 1.0 --json\n"
               "  gear-sim simulate --duration-s 10 --out run.mcap --plot run.png"),
    "run": node_command.COMMAND,
    "scenario": scenario_command.COMMAND,
}


def build_parser() -> argparse.ArgumentParser:
    """The ``gear-sim`` argument parser, one subparser per :data:`COMMANDS` entry."""
    return build_program_parser(PROG, DESCRIPTION, COMMANDS, EPILOG)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``gear-sim``; returns the exit status."""
    return run_command_line(PROG, build_parser(), COMMANDS, argv)


if __name__ == "__main__":
    from gear_vibration_sim.shutdown import end_process
    end_process(main())
