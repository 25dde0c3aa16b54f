"""The output stage: anti-aliasing filter to the measurement-ADC specification, the usable band,
and statistics that do not depend on the sub-sample phase of the rotation."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import signal

from gear_monitor.detection.resampling import resample_revolutions
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.model.crack import RootCrack
from gear_vibration_sim.numerics.anti_alias import PASS_RIPPLE_DB, STOP_ATTENUATION_DB, anti_alias_taps
from gear_vibration_sim.numerics.channels import (
    CHANNEL_NAMES,
    MEASURED_CHANNELS,
    SENSOR_CHANNELS,
    VELOCITY_NAMES,
)
from gear_vibration_sim.numerics.engine import StreamingEngine
from gear_vibration_sim.numerics.limits import DEFAULT_INTERNAL_RATE_HZ, DEFAULT_SAMPLE_RATE_HZ, PASS_FRACTION

QUIET = dict(noise_std=0.0, noise_reference=np.zeros(len(MEASURED_CHANNELS)))


def _band_rms(x: np.ndarray, rate: float, band_hz: float) -> float:
    """RMS (about the mean) of the content below ``band_hz``: Hann-windowed periodogram, weighted
    by a raised-cosine taper over the top tenth of the band, so that a harmonic crossing the band
    edge as the speed changes enters the statistic smoothly."""
    x = x - x.mean()
    window = np.hanning(len(x))
    power = 2.0 * np.abs(np.fft.rfft(x * window)) ** 2 / (len(x) * np.sum(window ** 2))
    f = np.fft.rfftfreq(len(x), 1.0 / rate)
    taper = 0.5 - 0.5 * np.cos(math.pi * np.clip((band_hz - f) / (0.1 * band_hz), 0.0, 1.0))
    return float(np.sqrt(np.sum(taper * power)))


@pytest.mark.parametrize("sample_rate_hz", [DEFAULT_SAMPLE_RATE_HZ, 25_600.0, 20_000.0, 100_000.0, 5_000.0])
def test_filter_is_flat_in_the_pass_band_and_rejects_everything_that_folds_into_it(sample_rate_hz):
    decimation = math.ceil(DEFAULT_INTERNAL_RATE_HZ / sample_rate_hz - 1e-9)
    internal = decimation * sample_rate_hz
    taps = anti_alias_taps(internal, sample_rate_hz)
    assert len(taps) % 2 == 1 and np.allclose(taps, taps[::-1], rtol=0, atol=1e-15)   # linear phase
    f, h = signal.freqz(taps, worN=1 << 17, fs=internal)         # finer than the design's check
    gain_db = 20 * np.log10(np.maximum(np.abs(h), 1e-300))
    usable = PASS_FRACTION * sample_rate_hz
    assert np.max(np.abs(gain_db[f <= usable])) <= PASS_RIPPLE_DB * 1.001
    # Every frequency that lands in [0, usable] after taking every D-th sample: |f - m fs| <= usable.
    folds = np.abs(f - sample_rate_hz * np.round(f / sample_rate_hz)) <= usable
    assert np.max(gain_db[folds & (f >= sample_rate_hz - usable)]) <= -STOP_ATTENUATION_DB + 0.01


def test_the_default_engine_takes_the_stored_design_without_importing_scipy_signal(paper_pair):
    from gear_vibration_sim.numerics import anti_alias_table
    from gear_vibration_sim.numerics.anti_alias import design_taps

    engine = StreamingEngine(paper_pair, seed=1)
    assert anti_alias_table.DESIGN == (engine.internal_rate, engine.sample_rate, PASS_FRACTION,
                                       PASS_RIPPLE_DB, STOP_ATTENUATION_DB)
    designed = design_taps(engine.internal_rate, engine.sample_rate)
    stored = np.array(anti_alias_table.TAPS)
    # The design of this scipy (bit for bit with the one it was generated with; a rounding-level
    # tolerance so that a scipy release that moves the last bits does not call the table stale;
    # regenerate it if this fails).
    np.testing.assert_allclose(stored, designed, rtol=0.0, atol=1e-9 * np.max(np.abs(designed)))
    built = subprocess.run(
        [sys.executable, "-c", "import sys\n"
         "from gear_vibration_sim.model.params import load_gear_pair\n"
         "from gear_vibration_sim.numerics.engine import StreamingEngine\n"
         "StreamingEngine(load_gear_pair(), seed=1).advance(10)\n"
         "print('scipy.signal' in sys.modules)"], capture_output=True, text=True, check=True)
    assert built.stdout.strip() == "False"


def test_usable_band_is_the_pass_band_edge(paper_pair):
    engine = StreamingEngine(paper_pair, **QUIET)
    assert engine.usable_band_hz == pytest.approx(PASS_FRACTION * engine.sample_rate)
    assert engine.usable_band_hz == pytest.approx(DEFAULT_SAMPLE_RATE_HZ / 2.56)


# 51.2 kHz from 204.8 kHz; 20 kHz from 200 kHz, 200 internal steps per mesh period at 2400 rpm.
@pytest.mark.parametrize("sample_rate_hz, internal_rate_hz", [(51_200.0, DEFAULT_INTERNAL_RATE_HZ),
                                                              (20_000.0, 200_000.0)])
def test_pinion_acceleration_statistics_change_smoothly_with_speed(paper_pair, sample_rate_hz,
                                                                   internal_rate_hz):
    """Reviewer's case (tracker #11): at 2400 rpm the 20 kHz output samples were phase-locked to
    the 1 kHz mesh, and with a 40 dB filter the transition band's content folded coherently onto
    mesh harmonics (usable-band RMS 3 % out of line with 2399 and 2401 rpm). With the ADC-like
    filter the usable band's RMS moves by well under 1 % per rpm. At 20 kHz from 200 kHz the
    internal grid itself locks to the mesh, which with point-sampled mesh jumps still left a 3 %
    dip at 2400 rpm; the band-limited jumps of the kernel remove it (docs/dynamics.md)."""
    rms = []
    for speed in (2398.0, 2399.0, 2400.0, 2401.0, 2402.0):
        engine = StreamingEngine(paper_pair, speed_rpm=speed, sample_rate_hz=sample_rate_hz,
                                 internal_rate_hz=internal_rate_hz, **QUIET)
        engine.advance(round(0.02 * engine.sample_rate))                 # start-up transient
        x = engine.advance(round(0.5 * engine.sample_rate)).column("pinion_y_acc_m_s2")
        rms.append(_band_rms(x, engine.sample_rate, engine.usable_band_hz))
    steps = np.abs(np.diff(rms)) / np.array(rms[:-1])
    assert np.all(steps < 0.01), (rms, steps)


def _non_mesh_rms(pair, speed_rpm: float, crack=None, revolutions: int = 40) -> float:
    """RMS of the non-mesh orders in the usable band of the channel's synchronous average."""
    engine = StreamingEngine(pair, speed_rpm=speed_rpm, crack=crack, **QUIET)
    engine.advance(round(0.05 * engine.sample_rate))                     # start-up transient
    block = engine.advance(round(revolutions * 60.0 / speed_rpm * engine.sample_rate))
    samples = resample_revolutions(block.column("time_s"), block.column("pinion_angle_rad"),
                                   block.column("pinion_y_acc_m_s2"), 1024,
                                   sample_rate_hz=engine.sample_rate).revolutions.samples
    amplitude = 2.0 * np.abs(np.fft.rfft(samples.mean(axis=0))) / 1024
    orders = np.arange(amplitude.size)
    top = 0.95 * engine.usable_band_hz * 60.0 / speed_rpm
    non_mesh = (orders > 0) & (orders < top) & (orders % pair.pinion.teeth != 0)
    return float(np.sqrt(np.sum(amplitude[non_mesh] ** 2) / 2.0))


# 204.8 internal steps per mesh period at 2400 rpm (1024 / 5), 163.84 at 3000 (4096 / 25).
@pytest.mark.parametrize("speed_rpm", [2400.0, 3000.0])
def test_a_healthy_gear_at_a_grid_locked_speed_does_not_look_cracked(paper_pair, speed_rpm):
    """A mesh jump point-sampled on the internal grid is quantised to a step; where the steps
    per mesh period are a ratio of small integers the error repeats every few teeth and survived
    synchronous averaging as non-mesh content ten times that of a 0.5 mm crack (0.43 m/s^2 at
    2400 rpm, ``benchmarks/grid_lock.py --against 4d18de9``). Band-limited jumps (kernel.py, "Band-limited jumps")
    leave a small fraction, of the order of the averaging's own noise floor or less."""
    healthy = _non_mesh_rms(paper_pair, speed_rpm)
    cracked = _non_mesh_rms(paper_pair, speed_rpm, crack=RootCrack.from_mm_deg(0.5, 50.0))
    off_lock = _non_mesh_rms(paper_pair, speed_rpm + 0.37)
    assert healthy < 0.3 * cracked, (healthy, cracked)
    assert off_lock < 0.05 * cracked, (off_lock, cracked)


def _columns(block) -> np.ndarray:
    """A block's channels and velocities side by side, in CHANNEL_NAMES + VELOCITY_NAMES order."""
    return np.hstack([block.columns, block.velocities])


@pytest.mark.parametrize("name", MEASURED_CHANNELS)
def test_each_measured_channel_alone_is_the_channel_of_the_whole_state(paper_pair, name):
    """Asked for alone, every channel comes out bit for bit as with all the others: the stored
    rows a combined channel needs are filtered for it (``output_stage.DERIVED_FROM``)."""
    crack = RootCrack(1.5e-3, math.radians(50))
    options = dict(speed_rpm=2300.0, torque_Nm=140.0, crack=crack, seed=11)
    whole, alone = StreamingEngine(paper_pair, **options), StreamingEngine(paper_pair, **options)
    index = (CHANNEL_NAMES + VELOCITY_NAMES).index(name)
    always = [CHANNEL_NAMES.index(n) for n in ("sample_index", "time_s", "pinion_angle_rad",
                                                "mesh_stiffness_N_m")]
    for n in (700, 1, 1280):
        full, part = _columns(whole.advance(n)), _columns(alone.advance(n, channels={name}))
        assert np.array_equal(part[:, index], full[:, index])
        assert np.array_equal(part[:, always], full[:, always])
        others = np.delete(part, [index, *always], axis=1)
        assert np.isnan(others).all()


def test_the_sensor_channels_do_not_depend_on_what_else_was_measured_before(paper_pair):
    """Switching between the sensors and the whole state mid-run (a recorder of the whole state
    joining and leaving) changes nothing in the sensors' samples, noise included, at another
    speed, seed and noise level than the defaults."""
    options = dict(speed_rpm=880.0, noise_std=0.05, seed=42)
    reference, switching = StreamingEngine(paper_pair, **options), StreamingEngine(paper_pair, **options)
    sensors = [CHANNEL_NAMES.index(n) for n in SENSOR_CHANNELS]
    for k in range(12):
        channels = None if k % 4 == 3 else SENSOR_CHANNELS
        full, part = reference.advance(1024), switching.advance(1024, channels=channels)
        assert np.array_equal(part.columns[:, sensors], full.columns[:, sensors])
        if channels is None:
            assert np.array_equal(_columns(part), _columns(full))


@pytest.mark.parametrize("channels", [{"pinion_y_acc"}, ("gear_y_acc_m_s2", 3), "gear_y_acc_m_s2",
                                      (4, "x")])
def test_an_unknown_channel_is_refused_with_its_name(paper_pair, channels):
    engine = StreamingEngine(paper_pair, seed=1)
    with pytest.raises(ParameterError, match="channels"):
        engine.advance(10, channels=channels)
    assert engine.samples_emitted == 0
