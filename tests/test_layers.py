"""The layers of docs/architecture.md hold: imports go downwards only, and the core runs without
ROS or MCAP."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("gear_vibration_sim", "gear_monitor")

#: Rank of each layer: a module may import project modules of its own rank or below.
FOUNDATION = {"gear_vibration_sim.errors", "gear_vibration_sim.validation",
              "gear_vibration_sim.units", "gear_vibration_sim.resources",
              "gear_vibration_sim.shutdown", "gear_vibration_sim.parallel", "gear_monitor.errors",
              "gear_vibration_sim", "gear_monitor"}
RANKS = {"model": 1, "numerics": 2, "detection": 3, "bag": 4, "messages": 5, "offline": 6,
         "scoring": 6.5, "nodes": 7, "dashboard": 7, "cli": 8}
CORE_FOLDERS = ("gear_vibration_sim/model", "gear_vibration_sim/numerics", "gear_monitor/detection")
#: Packages a core module must run without.
ROS_AND_MCAP = ("rclpy", "rcl_interfaces", "rosidl_runtime_py", "builtin_interfaces", "std_msgs",
                "sensor_msgs", "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs", "mcap",
                "mcap_ros2")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _rank(module: str) -> int:
    if module in FOUNDATION:
        return 0
    layer = module.split(".")[1]
    if layer not in RANKS:
        raise AssertionError(f"{module} is in no layer of docs/architecture.md")
    return RANKS[layer]


def _project_modules() -> list[Path]:
    return sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` of every project import in ``path``, relative ones resolved."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            found.append((node.lineno, base))
    return [(line, module) for line, module in found if module.split(".")[0] in PACKAGES]


def test_every_module_is_in_a_layer_and_imports_only_downwards():
    offences = []
    for path in _project_modules():
        own = _rank(_module_name(path))
        for line, module in _imports(path):
            target = module if module in FOUNDATION else ".".join(module.split(".")[:2])
            if _rank(target) > own:
                offences.append(f"{path.relative_to(ROOT)}:{line} imports {module}")
    assert not offences, "imports against the layers:\n" + "\n".join(offences)


def test_the_layer_rule_catches_an_upward_import(tmp_path):
    """The scan itself: a model module importing a node is reported."""
    offender = ROOT / "gear_vibration_sim" / "model" / "_layer_probe.py"
    offender.write_text("from gear_vibration_sim.nodes import runner\n", encoding="utf-8")
    try:
        with pytest.raises(AssertionError, match="_layer_probe.py:1 imports gear_vibration_sim.nodes"):
            test_every_module_is_in_a_layer_and_imports_only_downwards()
    finally:
        offender.unlink()


CORE_WITHOUT_ROS = textwrap.dedent("""
    import importlib, importlib.abc, pathlib, sys
    blocked = set(sys.argv[2].split(","))

    class Block(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in blocked:
                raise ImportError(f"{name} is blocked in this test")
            return None

    sys.meta_path.insert(0, Block())
    root = pathlib.Path(sys.argv[1])
    sys.path.insert(0, str(root))
    for folder in sys.argv[3].split(","):
        for path in sorted((root / folder).glob("*.py")):
            module = ".".join(path.relative_to(root).with_suffix("").parts)
            importlib.import_module(module.removesuffix(".__init__"))

    import numpy as np
    from gear_vibration_sim.model.crack import RootCrack
    from gear_vibration_sim.model.params import load_gear_pair
    from gear_vibration_sim.numerics.engine import StreamingEngine
    from gear_monitor.detection.indicators import (RegularComponents, compute_indicators,
                                                   difference_signal)
    from gear_monitor.detection.resampling import resample_revolutions

    engine = StreamingEngine(load_gear_pair(), crack=RootCrack.from_mm_deg(1.0, 50.0), seed=1)
    block = engine.advance(round(engine.sample_rate * 0.2))
    revolutions = resample_revolutions(block.column("time_s"), block.column("pinion_angle_rad"),
                                       block.column("pinion_y_acc_m_s2"), 512).revolutions.samples
    average = revolutions.mean(axis=0)
    indicators = compute_indicators(average - average.mean(),
                                    difference_signal(average, RegularComponents()))
    assert np.isfinite(indicators.rms) and indicators.rms > 0
    loaded = sorted(m for m in sys.modules if m.split(".")[0] in blocked)
    print("ok", len(revolutions), indicators.rms, loaded)
""")


def test_the_core_imports_and_runs_without_ros_or_mcap():
    result = subprocess.run(
        [sys.executable, "-c", CORE_WITHOUT_ROS, str(ROOT), ",".join(ROS_AND_MCAP),
         ",".join(CORE_FOLDERS + ("gear_vibration_sim", "gear_monitor"))],
        capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    words = result.stdout.split()
    assert words[0] == "ok" and int(words[1]) >= 5, result.stdout
    assert result.stdout.strip().endswith("[]"), result.stdout


def test_the_block_in_that_subprocess_is_real():
    """The blocker works: importing a ROS message module there fails."""
    probe = CORE_WITHOUT_ROS.split("root = pathlib.Path")[0] + "import sensor_msgs.msg\n"
    result = subprocess.run([sys.executable, "-c", probe, str(ROOT), ",".join(ROS_AND_MCAP), ""],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "sensor_msgs is blocked" in result.stderr


OFFLINE_WRITING = textwrap.dedent("""
    import sys
    from gear_vibration_sim.cli.main import main
    assert main(["simulate", "--duration-s", "0.2", "--seed", "3", "--out", sys.argv[1]]) == 0
    print(sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "rcl_interfaces")))
""")


def test_an_offline_recording_is_written_without_the_ros_client_library(tmp_path):
    """``gear-sim simulate --out`` encodes every message itself and records QoS as plain data
    (``bag.qos.OfferedQos``): rclpy, a tenth of a second of start-up, is never loaded."""
    out = tmp_path / "run.mcap"
    result = subprocess.run([sys.executable, "-c", OFFLINE_WRITING, str(out)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]", result.stdout
    assert out.stat().st_size > 0
