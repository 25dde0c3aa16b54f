"""What the simulator's dashboard topics cost: this tree against another revision, same run.

For each revision (``--against REV`` checked out into a temporary git worktree, and this tree),
driven through its command lines only:

1. **Live**: ``gear-sim run`` (one gearbox, defaults, ``seed:=1``) and ``gear-monitor record``
   (every topic of the namespace plus ``/diagnostics``) run together; after ``--warm-up`` s
   the CPU of each process (user + system from ``/proc/<pid>/stat``) is measured over
   ``--seconds`` as a share of one core. The recording then gives the messages and bytes per
   simulated second (file size over the span of its block stream).
2. **Offline**: ``gear-sim simulate --duration-s D --seed 1 --out FILE`` (whole process, best of
   ``--repeats``): wall time per simulated second and the file's bytes per simulated second.

The revisions alternate ``--repeats`` times and each figure is the best of its repeats (a shared
machine's load only ever adds); the table prints this tree's figure over the other's.

    python benchmarks/dashboard_topics.py --against 1d144f5 [--seconds 20] [--repeats 2]

The ROS domain is ``ROS_DOMAIN_ID`` or 100 + pid % 100; discovery stays on this machine.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

from bench_dashboard import cpu_seconds
from mcap.reader import make_reader

from gear_vibration_sim.numerics.limits import DEFAULT_BLOCK_DURATION_S

ROOT = Path(__file__).resolve().parents[1]
#: The block stream of a gearbox in the root namespace (the old revision's name is the same).
BLOCK_TOPIC = "/vibration/block"


@contextlib.contextmanager
def checkout(revision: str | None) -> Iterator[Path]:
    """This tree (``None``) or ``revision`` in a temporary worktree, removed afterwards."""
    if revision is None:
        yield ROOT
        return
    with tempfile.TemporaryDirectory(prefix="dashboard_topics_") as parent:
        tree = Path(parent) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), revision],
                       check=True, capture_output=True)
        try:
            yield tree
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                           check=True, capture_output=True)


def recording_figures(path: Path) -> dict[str, float]:
    """Messages and bytes per simulated second of a recording, over its block stream's span."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    counts = summary.statistics.channel_message_counts
    topics = {channel.id: channel.topic for channel in summary.channels.values()}
    blocks = sum(n for cid, n in counts.items() if topics[cid] == BLOCK_TOPIC)
    simulated_s = blocks * DEFAULT_BLOCK_DURATION_S       # the same default in both revisions
    return {"messages_per_s": sum(counts.values()) / simulated_s,
            "bytes_per_s": path.stat().st_size / simulated_s}


def live(tree: Path, workdir: Path, warm_up_s: float, seconds: float) -> dict[str, float]:
    """Simulator and recorder of ``tree`` running together: their CPU shares and the file."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    env.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    path = workdir / "live.mcap"
    path.unlink(missing_ok=True)
    recorder = subprocess.Popen([sys.executable, "-m", "gear_monitor.cli.main", "record", "-o", str(path)],
                                cwd=tree, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(2.0)                                  # its subscriptions first
    sim = subprocess.Popen([sys.executable, "-m", "gear_vibration_sim.cli.main", "run", "--ros-args",
                            "-p", "seed:=1"], cwd=tree, env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(warm_up_s)
        marks = {name: cpu_seconds(p.pid) for name, p in (("sim", sim), ("recorder", recorder))}
        start = time.monotonic()
        time.sleep(seconds)
        wall = time.monotonic() - start
        cpu = {f"{name}_cpu": (cpu_seconds(p.pid) - marks[name]) / wall
               for name, p in (("sim", sim), ("recorder", recorder))}
    finally:
        for process in (sim, recorder):
            process.send_signal(signal.SIGINT)
            process.wait(60)
    return {**cpu, **recording_figures(path)}


def offline(tree: Path, workdir: Path, duration_s: float) -> dict[str, float]:
    """``gear-sim simulate --out`` of ``tree``: wall s and bytes per simulated s."""
    path = workdir / "offline.mcap"
    path.unlink(missing_ok=True)
    start = time.monotonic()
    subprocess.run([sys.executable, "-m", "gear_vibration_sim.cli.main", "simulate", "--duration-s",
                    str(duration_s), "--seed", "1", "--out", str(path)], cwd=tree, check=True,
                   env=dict(os.environ, PYTHONPATH=str(tree)), capture_output=True)
    wall = time.monotonic() - start
    return {"offline_wall_per_s": wall / duration_s, "offline_bytes_per_s": path.stat().st_size / duration_s}


ROWS = (("sim_cpu", "sim node CPU, share of a core", "{:.1%}"),
        ("recorder_cpu", "recorder CPU, share of a core", "{:.1%}"),
        ("messages_per_s", "recorded messages per simulated s", "{:.0f}"),
        ("bytes_per_s", "recorded MB per simulated s", "{:.3f}"),
        ("offline_wall_per_s", "simulate --out: wall s per simulated s", "{:.3f}"),
        ("offline_bytes_per_s", "simulate --out: MB per simulated s", "{:.3f}"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", metavar="REV", required=True,
                        help="the revision to compare with (e.g. the last one with the old topics)")
    parser.add_argument("--seconds", type=float, default=20.0, help="measured live seconds")
    parser.add_argument("--warm-up", type=float, default=8.0, help="live seconds before measuring")
    parser.add_argument("--duration-s", type=float, default=10.0, help="simulated s offline")
    parser.add_argument("--repeats", type=int, default=2, help="alternations of the two revisions")
    args = parser.parse_args()
    best: dict[str, dict[str, float]] = {}
    with checkout(args.against) as other, tempfile.TemporaryDirectory() as workdir:
        trees = {args.against: other, "this tree": ROOT}
        for _ in range(args.repeats):
            for label, tree in trees.items():
                figures = {**live(tree, Path(workdir), args.warm_up, args.seconds),
                           **offline(tree, Path(workdir), args.duration_s)}
                kept = best.setdefault(label, figures)
                for key, value in figures.items():
                    kept[key] = min(kept[key], value)
    print(f"dashboard topics: this tree against {args.against}, best of {args.repeats} "
          f"({os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}); live {args.seconds:g} s, "
          f"offline {args.duration_s:g} simulated s")
    print(f"{'':42} {args.against:>12} {'this tree':>12} {'ratio':>8}")
    for key, label, form in ROWS:
        scale = 1e-6 if "bytes" in key else 1.0
        before, after = best[args.against][key], best["this tree"][key]
        print(f"{label:42} {form.format(before * scale):>12} {form.format(after * scale):>12} "
              f"{after / before:>8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
