"""The output stage: anti-aliasing filter to the measurement-ADC specification, the usable band,
and statistics that do not depend on the sub-sample phase of the rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from gear_vibration_sim.numerics.channels import MEASURED_CHANNELS
from gear_vibration_sim.numerics.engine import (
    PASS_FRACTION,
    PASS_RIPPLE_DB,
    STOP_ATTENUATION_DB,
    StreamingEngine,
    anti_alias_taps,
)
from gear_vibration_sim.numerics.limits import DEFAULT_INTERNAL_RATE_HZ, DEFAULT_SAMPLE_RATE_HZ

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


def test_usable_band_is_the_pass_band_edge(paper_pair):
    engine = StreamingEngine(paper_pair, **QUIET)
    assert engine.usable_band_hz == pytest.approx(PASS_FRACTION * engine.sample_rate)
    assert engine.usable_band_hz == pytest.approx(DEFAULT_SAMPLE_RATE_HZ / 2.56)


def test_pinion_acceleration_statistics_change_smoothly_with_speed(paper_pair):
    """Reviewer's case (tracker #11): at 2400 rpm the 20 kHz output samples were phase-locked to
    the 1 kHz mesh, and with a 40 dB filter the transition band's content folded coherently onto
    mesh harmonics (usable-band RMS 3 % out of line with 2399 and 2401 rpm). At 51.2 kHz the
    usable band's RMS of the accelerometer channel moves by well under 1 % per rpm. (At a 20 kHz
    output the 200 kHz internal grid is itself locked to the mesh, 200 steps per mesh period, and
    a dip of that size remains in the band even with this filter: docs/dynamics.md.)"""
    rms = []
    for speed in (2398.0, 2399.0, 2400.0, 2401.0, 2402.0):
        engine = StreamingEngine(paper_pair, speed_rpm=speed, sample_rate_hz=51_200.0, **QUIET)
        engine.advance(round(0.02 * engine.sample_rate))                 # start-up transient
        x = engine.advance(round(0.5 * engine.sample_rate)).column("pinion_y_acc_m_s2")
        rms.append(_band_rms(x, engine.sample_rate, engine.usable_band_hz))
    steps = np.abs(np.diff(rms)) / np.array(rms[:-1])
    assert np.all(steps < 0.01), (rms, steps)
