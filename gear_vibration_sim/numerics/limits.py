"""Defaults and allowed ranges of the simulator's settings: the one home of each number.

The engine, the simulator node (its parameter descriptors), the offline command line and the
monitor all validate against these, so a value is accepted or refused the same way everywhere.
Pure Python: a command line's ``--help`` imports this module without numpy.
"""

from __future__ import annotations

import secrets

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
#: Alias-free (usable) band as a fraction of the output rate: fs / 2.56, the vibration
#: analysers' convention. The engine's anti-aliasing filter is flat to it; the monitor analyses
#: no order above it.
PASS_FRACTION = 1.0 / 2.56
#: Duration of one block of the simulator node's stream (and of the offline writers' blocks).
DEFAULT_BLOCK_DURATION_S = 0.05
#: Allowed block durations, s: from one sample at the lowest rate (1 ms at 1 kHz) to a second.
BLOCK_DURATION_RANGE_S = (0.001, 1.0)
DEFAULT_NOISE_STD = 0.05
DEFAULT_TORQUE_RAMP_S = 0.02

#: Slowest pinion speed. Start-up work grows as 1 / speed: the engine measures its noise
#: reference over three pinion revolutions before the first sample, and the monitor averages
#: whole revolutions (1 rpm: three minutes of simulated time at start-up; 1e-9 rpm: centuries,
#: and petabytes of history). At 10 rpm a revolution lasts 6 s and the mesh frequency of the
#: 25-tooth pinion is about 4 Hz, far below the first mesh mode: the response is quasi-static
#: there, so slower runs would add cost but no dynamics.
MIN_SPEED_RPM = 10.0
MAX_SPEED_RPM = 20_000.0
MAX_TORQUE_NM = 1.0e4
#: Largest seed of the noise and the operating profile (numpy seeds are unbounded; ROS integer
#: parameters are int64).
MAX_SEED = 2**63 - 1
#: Most gearboxes one process hosts (``gear-sim run --gearboxes``) or the demo runs.
MAX_FLEET_GEARBOXES = 16
#: Highest gearbox number of a fleet (``/gearbox9999``; ``--first-gearbox``).
MAX_GEARBOX_NUMBER = 9999
#: Output sample rates, Hz: one range for the node and the command line.
MIN_SAMPLE_RATE_HZ = 1_000.0
MAX_SAMPLE_RATE_HZ = 100_000.0
#: Most output samples an offline run that keeps its samples (``gear-sim simulate --plot``,
#: ``simulate.run(keep_samples=True)``) holds: every channel of every sample in memory (24
#: float64 columns), about 200 bytes a sample, so this caps it near 0.8 GB. A run that does not
#: keep them (``--out`` or the figures alone) needs no memory per sample and runs up to
#: :data:`MAX_OFFLINE_DURATION_S`.
MAX_OFFLINE_SAMPLES = 4_000_000
MAX_OFFLINE_DURATION_S = 3600.0


def check_speed_rpm(value: float) -> float:
    """Validate a pinion speed in rpm."""
    return require_range("speed_rpm", value, MIN_SPEED_RPM, MAX_SPEED_RPM, unit="rpm")


def check_torque_nm(value: float) -> float:
    """Validate a pinion torque in N m (the model has one loaded flank, so no reversal)."""
    return require_range("torque_Nm", value, 0.0, MAX_TORQUE_NM, unit="N m")


def check_noise_std(value: float) -> float:
    """Validate a relative noise level."""
    return require_range("noise_std", value, 0.0, 1.0, unit="(fraction of the healthy RMS)")


def check_sample_rate_hz(value: float) -> float:
    """Validate an output sample rate in Hz."""
    return require_range("sample_rate_hz", value, MIN_SAMPLE_RATE_HZ, MAX_SAMPLE_RATE_HZ, unit="Hz")


def check_offline_duration_s(duration_s: float, sample_rate_hz: float, *,
                             keep_samples: bool = True) -> float:
    """Validate the duration of an offline run at ``sample_rate_hz`` (> 0, validated by the
    caller): at most :data:`MAX_OFFLINE_DURATION_S`, and at most :data:`MAX_OFFLINE_SAMPLES`
    samples if the run keeps them."""
    rate = float(sample_rate_hz)
    if not keep_samples:
        return require_range("duration_s", duration_s, 0.0, MAX_OFFLINE_DURATION_S,
                             low_open=True, unit="s")
    return require_range("duration_s", duration_s, 0.0,
                         min(MAX_OFFLINE_DURATION_S, MAX_OFFLINE_SAMPLES / rate), low_open=True,
                         unit=f"s at {rate:g} Hz (a run that keeps its samples, as for a plot, "
                              f"holds at most {MAX_OFFLINE_SAMPLES} in memory)")


def samples_per_block(sample_rate_hz: float, block_duration_s: float = DEFAULT_BLOCK_DURATION_S) -> int:
    """Samples in one block of ``block_duration_s`` at ``sample_rate_hz`` (at least one)."""
    return max(1, round(block_duration_s * sample_rate_hz))


def random_seed() -> int:
    """A fresh seed in [0, MAX_SEED] for a run not given one (reported, so it can be repeated)."""
    return secrets.randbits(63)
