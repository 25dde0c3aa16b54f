"""Fuzz-style probe of the command lines (issue 12): hostile numbers and hostile files.

Every numeric option of ``gear-sim tvms``, ``gear-sim simulate`` and ``gear-monitor analyze`` gets
boundaries, tiny, huge, NaN, +-inf and wrong types; ``gear-monitor info`` and ``analyze`` get
truncations of a real recording at many offsets, random bytes, damaged chunks, a FIFO, a folder,
an empty and a missing file. Each run must end with exit 0 (valid input) or 2 with exactly one
stderr line naming what was wrong, no traceback, within a time limit, within a memory limit,
and touch no file. The runs are in-process (``main([...])``), under a soft address-space limit
a few GiB above what the test process already maps and a SIGALRM timeout; the inputs that once
exhausted memory run in real subprocesses under ``RLIMIT_AS`` = 3 GiB.
"""

from __future__ import annotations

import contextlib
import os
import random
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gear_monitor.cli.main import main as monitor_main
from gear_vibration_sim.cli.main import main as sim_main

#: Values tried for every numeric option.
HOSTILE = ["0", "-1", "1e-9", "1e-300", "1e300", "nan", "inf", "-inf", "abc", "", "1.5",
           "99999999999999999999"]
TVMS_OPTIONS = ["--crack-depth-mm", "--crack-angle-deg", "--cracked-tooth", "--points-per-mesh"]
SIMULATE_OPTIONS = ["--duration-s", "--crack-depth-mm", "--crack-angle-deg", "--cracked-tooth",
                    "--torque-Nm", "--speed-rpm", "--sample-rate-hz", "--noise-std", "--seed",
                    "--speed-wander-fraction", "--speed-wander-time-s", "--speed-jitter-fraction",
                    "--speed-jitter-time-s", "--torque-band-fraction", "--torque-time-s"]
ANALYZE_OPTIONS = ["--points-per-revolution", "--window-revolutions", "--hop-revolutions",
                   "--baseline-revolutions", "--settle-revolutions", "--speed-rpm", "--torque-Nm",
                   "--k-warn", "--k-error", "--k-immediate"]
#: Short runs, so that the valid values cost little: 10 ms of simulation; a quick detector.
SIMULATE_BASE = ["--duration-s", "0.01"]
ANALYZE_BASE = {"--window-revolutions": "2", "--hop-revolutions": "1",
                "--baseline-revolutions": "11", "--settle-revolutions": "0",
                "--speed-rpm": "2400", "--torque-Nm": "0.62"}
#: Growth of the address space an in-process run may cause; time one run may take.
IN_PROCESS_MEMORY = 2 << 30
IN_PROCESS_TIMEOUT_S = 60
SUBPROCESS_MEMORY = 3 << 30


def _virtual_size() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmSize in /proc/self/status")


class _Timeout(Exception):
    pass


@contextlib.contextmanager
def _bounded():
    """Soft RLIMIT_AS a bounded growth above the current size, and a SIGALRM timeout."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _virtual_size() + IN_PROCESS_MEMORY
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY
                                            else min(limit, hard), hard))

    def expire(signum, frame):
        raise _Timeout()

    previous = signal.signal(signal.SIGALRM, expire)
    signal.alarm(IN_PROCESS_TIMEOUT_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _snapshot(folder: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(folder)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in folder.rglob("*") if p.is_file() and not p.is_symlink()}


def run(main, argv: list[str], capsys, folder: Path) -> tuple[int, list[str]]:
    """Run a CLI in-process; check the one-line rule and that ``folder`` is untouched."""
    before = _snapshot(folder)
    try:
        with _bounded():
            status = main(argv)
    except SystemExit as exited:                          # argparse exits itself
        status = exited.code
    except _Timeout:
        raise AssertionError(f"{argv}: still running after {IN_PROCESS_TIMEOUT_S} s") from None
    except MemoryError:
        raise AssertionError(f"{argv}: MemoryError past {IN_PROCESS_MEMORY >> 30} GiB") from None
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert "Traceback" not in captured.err, (argv, captured.err)
    assert status in (0, 2), (argv, status, captured.err)
    if status == 2:
        assert len(lines) == 1, (argv, captured.err)
    assert _snapshot(folder) == before, argv
    return status, lines


def _names(option: str) -> tuple[str, str]:
    """The two spellings an error may use: the flag and the parameter name."""
    return option, option.lstrip("-").replace("-", "_")


def _check_named(option: str, value: str, status: int, lines: list[str]) -> None:
    if status == 2:
        flag, name = _names(option)
        assert flag in lines[0] or name.lower() in lines[0].lower(), (option, value, lines)


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("option", TVMS_OPTIONS)
def test_tvms_numeric_options(option, capsys, folder):
    for value in HOSTILE:
        status, lines = run(sim_main, ["tvms", option, value], capsys, folder)
        _check_named(option, value, status, lines)


@pytest.mark.parametrize("option", SIMULATE_OPTIONS)
def test_simulate_numeric_options(option, capsys, folder):
    for value in HOSTILE:
        base = [] if option == "--duration-s" else SIMULATE_BASE
        status, lines = run(sim_main, ["simulate", *base, option, value], capsys, folder)
        _check_named(option, value, status, lines)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A real small recording (1.5 s of the simulator's messages)."""
    path = tmp_path_factory.mktemp("fuzz") / "small.mcap"
    assert sim_main(["simulate", "--duration-s", "1.5", "--out", str(path)]) == 0
    return path


def _analyze_argv(path: Path, changes: dict[str, str] | None = None) -> list[str]:
    options = {**ANALYZE_BASE, **(changes or {})}
    return ["analyze", str(path), *[item for pair in options.items() for item in pair]]


@pytest.mark.parametrize("option", ANALYZE_OPTIONS)
def test_analyze_numeric_options(option, recording, capsys, folder):
    for value in HOSTILE:
        status, lines = run(monitor_main, _analyze_argv(recording, {option: value}), capsys, folder)
        _check_named(option, value, status, lines)


# -- file readers -------------------------------------------------------------------------------

def _hostile_files(recording: Path, folder: Path) -> dict[str, Path]:
    data = recording.read_bytes()
    rng = random.Random(12)
    files: dict[str, Path] = {}
    offsets = sorted({0, 1, 7, 8, 9, 12, 20, 40, 100, len(data) - 1, len(data) - 8,
                      len(data) - 9, len(data) - 30, len(data) - 100}
                     | {len(data) * k // 37 for k in range(1, 37)})
    for offset in offsets:
        files[f"cut_{offset}"] = folder / f"cut_{offset}.mcap"
        files[f"cut_{offset}"].write_bytes(data[:offset])
    for seed in range(4):
        noise = random.Random(seed).randbytes(rng.choice((16, 1000, 100_000)))
        files[f"random_{seed}"] = folder / f"random_{seed}.mcap"
        files[f"random_{seed}"].write_bytes(noise)
        damaged = bytearray(data)
        start = rng.randrange(100, len(data) - 200)
        damaged[start:start + 64] = random.Random(seed).randbytes(64)
        files[f"damaged_{seed}"] = folder / f"damaged_{seed}.mcap"
        files[f"damaged_{seed}"].write_bytes(bytes(damaged))
    files["magic_then_random"] = folder / "magic_then_random.mcap"
    files["magic_then_random"].write_bytes(data[:8] + rng.randbytes(5000))
    fifo = folder / "pipe.mcap"
    os.mkfifo(fifo)
    files["fifo"] = fifo
    (folder / "folder.mcap").mkdir()
    files["folder"] = folder / "folder.mcap"
    files["missing"] = folder / "missing.mcap"
    return files


def test_info_and_analyze_on_hostile_files(recording, capsys, tmp_path):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    files = _hostile_files(recording, inputs)
    # The expected outcome of the good file, for comparison.
    assert run(monitor_main, ["info", str(recording)], capsys, inputs)[0] == 0
    for name, path in files.items():
        for argv in (["info", str(path)], ["info", "--recover", str(path)]):
            status, lines = run(monitor_main, argv, capsys, inputs)
            assert status == 2 or name.startswith(("cut_", "damaged_")), (name, argv)
            if status == 2:
                assert str(path) in lines[0], (name, lines)
    analyzed = [n for n in files if not n.startswith("cut_")] + [
        n for i, n in enumerate(n for n in files if n.startswith("cut_")) if i % 4 == 0]
    for name in analyzed:
        for extra in ([], ["--recover"]):
            status, lines = run(monitor_main, _analyze_argv(files[name]) + extra, capsys, inputs)
            if status == 2:
                assert str(files[name]) in lines[0] or "--" in lines[0], (name, lines)


# -- the inputs that once exhausted memory, in real processes -------------------------------------

def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (SUBPROCESS_MEMORY, SUBPROCESS_MEMORY))


@pytest.mark.parametrize("module, argv, needle", [
    ("gear_vibration_sim.cli.main", ["simulate", "--speed-rpm", "1"], "speed_rpm"),
    ("gear_vibration_sim.cli.main", ["simulate", "--speed-rpm", "1e-9"], "speed_rpm"),
    ("gear_vibration_sim.cli.main", ["simulate", "--sample-rate-hz", "0.001"], "sample_rate_hz"),
    ("gear_vibration_sim.cli.main", ["simulate", "--duration-s", "3600", "--plot", "p.png"],
     "duration_s"),
    ("gear_vibration_sim.cli.main", ["tvms", "--config", "/dev/zero"], "/dev/zero"),
])
def test_memory_exhausting_inputs_in_a_limited_process(module, argv, needle, tmp_path):
    result = subprocess.run([sys.executable, "-m", module, *argv], capture_output=True,
                            text=True, timeout=120, preexec_fn=_limit_memory, cwd=tmp_path)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert needle in lines[0] and "Traceback" not in result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("changes, needle", [
    ({"--baseline-revolutions": "1000000"}, "baseline_revolutions"),
    ({"--window-revolutions": "100000", "--baseline-revolutions": "1000000"}, "window_revolutions"),
    ({"--points-per-revolution": "65536", "--baseline-revolutions": "10000"},
     "baseline_revolutions"),
])
def test_analyze_detector_sizes_are_bounded_before_allocation(changes, needle, recording, capsys,
                                                               folder):
    """Baseline revolutions x points once asked for 7.6 GiB (1e6 x 1024) or 4.8 TiB."""
    status, lines = run(monitor_main, _analyze_argv(recording, changes), capsys, folder)
    assert status == 2 and needle in lines[0], lines


def test_tvms_config_on_hostile_files(capsys, tmp_path):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    fifo = inputs / "pipe.yaml"
    os.mkfifo(fifo)
    (inputs / "random.yaml").write_bytes(random.Random(3).randbytes(4000))
    (inputs / "dup.yaml").write_text("pinion:\n  teeth: 25\n  teeth: 26\n")
    (inputs / "list.yaml").write_text("- 1\n- 2\n")
    (inputs / "folder.yaml").mkdir()
    for name in ("pipe.yaml", "random.yaml", "dup.yaml", "list.yaml", "folder.yaml", "missing.yaml"):
        status, lines = run(sim_main, ["tvms", "--config", str(inputs / name)], capsys, inputs)
        assert status == 2 and str(inputs / name) in lines[0], (name, lines)
