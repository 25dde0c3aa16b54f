"""Check that two revisions of the project produce the same stream, recording and analysis.

Usage::

    python benchmarks/compare_revisions.py [REV_A] [REV_B]      # defaults: HEAD~1 and the work tree

Each revision is checked out into a temporary git worktree (the work tree itself for ``.``) and
driven through its command lines only, so the check holds across a reorganisation of the modules:

1. ``gear-sim simulate --out`` writes a healthy 2.5 s offline recording
   and a second, cracked from the start (``--crack-depth-mm``), with fixed seeds;
2. every message of it is decoded with ``mcap-ros2-support`` (an independent reader) and its
   values are compared field by field, which covers the engine's stream (every channel of every
   block is in the recording);
3. ``gear-monitor analyze --json`` of the cracked recording against the healthy one is compared
   with its wall time removed.

It prints one line per check and exits with 1 when anything differs. Run it in the project's
venv (it needs the test extra).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from mcap_ros2.reader import read_ros2_messages

ROOT = Path(__file__).resolve().parents[1]
#: Entry points of the two command lines, older layout last (the check spans the move).
GEAR_SIM = ("gear_vibration_sim.cli.main", "gear_vibration_sim.cli")
GEAR_MONITOR = ("gear_monitor.cli.main", "gear_monitor.cli")


def _entry(source: Path, candidates: tuple[str, ...]) -> str:
    for module in candidates:
        if (source / (module.replace(".", "/") + ".py")).is_file():
            return module
    raise SystemExit(f"no entry point {candidates} in {source}")


def _run(source: Path, candidates: tuple[str, ...], *args: str) -> str:
    env = dict(os.environ, PYTHONPATH=str(source))
    result = subprocess.run([sys.executable, "-m", _entry(source, candidates), *args], cwd=source,
                            env=env, capture_output=True, text=True, timeout=900)
    if result.returncode != 0:
        raise SystemExit(f"{source}: {' '.join(args)} failed: {result.stderr.strip()}")
    return result.stdout


def _plain(value):
    """A decoded message as plain data (lists, dicts, numbers)."""
    if hasattr(value, "__slots__") or hasattr(value, "__dataclass_fields__"):
        names = getattr(value, "__slots__", None) or list(value.__dataclass_fields__)
        return {name: _plain(getattr(value, name)) for name in names}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if isinstance(value, (bytes, bytearray)):
        return bytes(value).hex()
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def _messages(path: Path) -> list:
    return [(m.channel.topic, m.log_time_ns, _plain(m.ros_msg)) for m in read_ros2_messages(str(path))]


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return a == b


def produce(source: Path, out: Path) -> dict:
    """Recordings and analysis of one revision."""
    common = ["simulate", "--duration-s", "2.5", "--noise-std", "0.05"]
    _run(source, GEAR_SIM, *common, "--seed", "1", "--out", str(out / "healthy.mcap"))
    _run(source, GEAR_SIM, *common, "--seed", "2", "--crack-depth-mm", "1.5",
         "--out", str(out / "cracked.mcap"))
    analysis = json.loads(_run(source, GEAR_MONITOR, "analyze", str(out / "cracked.mcap"),
                               "--baseline", str(out / "healthy.mcap"),
                               "--baseline-revolutions", "60", "--window-revolutions", "10",
                               "--json"))
    analysis.pop("wall_s", None)
    for key in ("recording", "baseline"):
        analysis.pop(key, None)
    return {"healthy": _messages(out / "healthy.mcap"), "cracked": _messages(out / "cracked.mcap"),
            "analysis": analysis}


def _checkout(rev: str, workdir: Path) -> Path:
    if rev == ".":
        return ROOT
    target = workdir / rev.replace("/", "_").replace("~", "_")
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(target), rev],
                   check=True)
    return target


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev_a", nargs="?", default="HEAD~1")
    parser.add_argument("rev_b", nargs="?", default=".")
    options = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        sources = [_checkout(rev, workdir) for rev in (options.rev_a, options.rev_b)]
        try:
            results = []
            for index, source in enumerate(sources):
                out = workdir / f"out{index}"
                out.mkdir()
                results.append(produce(source, out))
        finally:
            for source in sources:
                if source != ROOT:
                    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                    str(source)], check=False)
    failures = 0
    for name in ("healthy", "cracked"):
        a, b = results[0][name], results[1][name]
        differing = sum(1 for x, y in zip(a, b) if x[:2] != y[:2] or not _equal_tree(x[2], y[2]))
        same = len(a) == len(b) and differing == 0
        failures += not same
        print(f"{name} recording: {len(a)} / {len(b)} messages, {differing} differ -> "
              f"{'identical' if same else 'DIFFERENT'}")
    same = _equal_tree(results[0]["analysis"], results[1]["analysis"])
    failures += not same
    print(f"analyze --json: {'identical' if same else 'DIFFERENT'}")
    return 1 if failures else 0


def _equal_tree(a, b) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal_tree(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_equal_tree(x, y) for x, y in zip(a, b))
    return _same(a, b)


if __name__ == "__main__":
    sys.exit(main())
