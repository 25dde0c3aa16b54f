"""Defaults and allowed ranges of the simulator's settings: the one home of each number.

The engine, the simulator node (its parameter descriptors), the offline command line and the
monitor all validate against these, so a value is accepted or refused the same way everywhere.
Pure Python: a command line's ``--help`` imports this module without numpy.
"""

from __future__ import annotations

from gear_vibration_sim.validation import require_range

DEFAULT_SPEED_RPM = 2400.0
#: Pinion torque that gives the paper's healthy peak delta of 1.25e-7 m at 2400 rpm in the raw
#: model response (the integrator's own samples, no output filter), as the paper's Newmark
#: solution is (section 4.2; the paper does not state its torque). See README, "Dynamics".
DEFAULT_TORQUE_NM = 0.62
#: Output rate: a standard vibration-acquisition rate whose usable band (fs / 2.56 = 10 kHz)
#: holds the first ten mesh harmonics at the default speed (docs/dynamics.md, "Output rate").
DEFAULT_SAMPLE_RATE_HZ = 25_600.0
DEFAULT_INTERNAL_RATE_HZ = 200_000.0
#: Duration of one block of the simulator node's stream (and of the offline writers' blocks).
DEFAULT_BLOCK_DURATION_S = 0.05
DEFAULT_NOISE_STD = 0.05
DEFAULT_TORQUE_RAMP_S = 0.02

MAX_SPEED_RPM = 20_000.0
MAX_TORQUE_NM = 1.0e4
#: Output sample rates, Hz: one range for the node and the command line.
MIN_SAMPLE_RATE_HZ = 1_000.0
MAX_SAMPLE_RATE_HZ = 100_000.0


def check_speed_rpm(value: float) -> float:
    """Validate a pinion speed in rpm."""
    return require_range("speed_rpm", value, 0.0, MAX_SPEED_RPM, low_open=True, unit="rpm")


def check_torque_nm(value: float) -> float:
    """Validate a pinion torque in N m (the model has one loaded flank, so no reversal)."""
    return require_range("torque_Nm", value, 0.0, MAX_TORQUE_NM, unit="N m")


def check_noise_std(value: float) -> float:
    """Validate a relative noise level."""
    return require_range("noise_std", value, 0.0, 1.0, unit="(fraction of the healthy RMS)")


def check_sample_rate_hz(value: float) -> float:
    """Validate an output sample rate in Hz."""
    return require_range("sample_rate_hz", value, MIN_SAMPLE_RATE_HZ, MAX_SAMPLE_RATE_HZ, unit="Hz")
