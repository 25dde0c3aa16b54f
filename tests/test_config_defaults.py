"""The shipped parameter files state the nodes' defaults, as their headers say (no ROS processes)."""

from __future__ import annotations

from pathlib import Path

import yaml

from gear_monitor.detection.detector import DetectorConfig
from gear_monitor.detection.resampling import DEFAULT_POINTS_PER_REVOLUTION
from gear_vibration_sim.numerics.limits import (
    DEFAULT_BLOCK_DURATION_S,
    DEFAULT_NOISE_STD,
    DEFAULT_SAMPLE_RATE_HZ,
    DEFAULT_SPEED_RPM,
    DEFAULT_TORQUE_NM,
)

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


def _parameters(name: str, node: str) -> dict:
    return yaml.safe_load((CONFIG_DIR / name).read_text())[node]["ros__parameters"]


def test_sim_yaml_holds_the_simulators_defaults():
    parameters = _parameters("sim.yaml", "/**")
    assert {name: parameters[name] for name in (
        "sample_rate_hz", "block_duration_s", "speed_rpm", "torque_Nm", "noise_std")} == {
        "sample_rate_hz": DEFAULT_SAMPLE_RATE_HZ, "block_duration_s": DEFAULT_BLOCK_DURATION_S,
        "speed_rpm": DEFAULT_SPEED_RPM, "torque_Nm": DEFAULT_TORQUE_NM, "noise_std": DEFAULT_NOISE_STD}


def test_monitor_yaml_holds_the_detectors_defaults():
    parameters = _parameters("monitor.yaml", "/**/monitor")
    defaults = DetectorConfig()
    assert parameters["points_per_revolution"] == DEFAULT_POINTS_PER_REVOLUTION == defaults.points_per_revolution
    for name in ("channel", "band_fraction", "window_revolutions", "hop_revolutions",
                 "baseline_revolutions", "settle_revolutions"):
        assert parameters[name] == getattr(defaults, name), name
