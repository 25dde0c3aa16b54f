"""The dashboard's reduction for display (pure numpy): what the page draws, from known signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gear_monitor.dashboard.fleet import Fleet
from gear_monitor.dashboard.reduction import (
    DashboardConfig,
    GearboxView,
    amplitude_spectrum,
    mesh_marks,
    minmax_envelope,
    peak_bins,
    unpacked,
)
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.numerics.sample_block import SampleBlock

RATE = 20_000.0
SHAFT_HZ = 40.0
NAMES = ("sample_index", "time_s", "pinion_angle_rad", "pinion_y_acc_m_s2")


def blocks(signal, seconds: float, block_samples: int = 1000, start: int = 0):
    """Blocks of ``signal(angle_rad)`` at 40 Hz shaft speed, as the simulator cuts them."""
    for first in range(start, start + round(seconds * RATE), block_samples):
        index = np.arange(first, first + block_samples)
        time_s = index / RATE
        angle = np.mod(2 * math.pi * SHAFT_HZ * time_s, 2 * math.pi)
        yield SampleBlock(NAMES, np.column_stack([index, time_s, angle, signal(angle)]),
                          stamp_ns=round(time_s[0] * 1e9), frame_id="gb")


def test_envelope_keeps_a_one_sample_peak_that_a_mean_would_lose():
    values = np.zeros(20_000)
    values[12_345] = 7.5
    values[999] = -3.25
    lows, highs = minmax_envelope(values, 1000)
    assert len(lows) == len(highs) == 1000
    assert highs.max() == 7.5 and np.argmax(highs) == 12_345 * 1000 // 20_000
    assert lows.min() == -3.25
    assert values.reshape(1000, 20).mean(axis=1).max() == pytest.approx(7.5 / 20)
    short_lows, short_highs = minmax_envelope(np.array([1.0, -2.0]), 1000)
    assert short_lows.tolist() == [1.0, -2.0] == short_highs.tolist()


def test_spectrum_shows_a_sinusoid_at_its_frequency_and_amplitude():
    t = np.arange(20_000) / RATE
    amplitude, df = amplitude_spectrum(2.5 * np.sin(2 * math.pi * 1000.0 * t) + 4.0, RATE)
    assert df == 1.0
    assert np.argmax(amplitude) * df == 1000.0
    assert amplitude.max() == pytest.approx(2.5, rel=1e-3)
    assert amplitude[0] == pytest.approx(0.0, abs=1e-9)          # mean removed
    peaks, group = peak_bins(amplitude, 2000)
    assert group == 6 and len(peaks) <= 2000
    assert peaks.max() == amplitude.max() and np.argmax(peaks) == 1000 // group


def test_mesh_marks_are_tooth_multiples_of_the_shaft_frequency_with_sidebands():
    harmonics, sidebands = mesh_marks(40.0, 25, 10_000.0, sidebands=2)
    assert harmonics == [1000.0 * k for k in range(1, 11)]
    assert {960.0, 920.0, 1040.0, 1080.0} <= set(sidebands)
    assert all(0 < f < 10_000 for f in sidebands)
    assert mesh_marks(math.nan, 25, 10_000.0) == ([], [])


def test_view_measures_the_shaft_and_averages_a_phase_locked_signal():
    """A once-per-revolution signal survives the synchronous average exactly; after the
    baseline the residual shows only what changed (a 'crack' impact at 90 degrees)."""
    config = DashboardConfig(settle_revolutions=2, baseline_revolutions=20, window_revolutions=10)
    view = GearboxView(config)
    healthy = lambda angle: 3.0 * np.sin(25 * angle)                          # noqa: E731
    for block in blocks(healthy, 1.0):
        view.push(block)
    snapshot = view.snapshot()
    assert snapshot["sample_rate_hz"] == pytest.approx(RATE)
    assert snapshot["spectrum"]["shaft_hz"] == pytest.approx(SHAFT_HZ, rel=1e-6)
    assert snapshot["spectrum"]["mesh_hz"] == pytest.approx(1000.0, rel=1e-6)
    assert snapshot["spectrum"]["peak_hz"] == 1000.0
    assert snapshot["waveform"]["highest"] == pytest.approx(3.0, abs=1e-3)
    assert snapshot["waveform"]["samples"] == 20_000
    sync = snapshot["synchronous"]
    assert sync["baseline_progress"] == [20, 20]
    angles = 2 * math.pi * np.arange(config.points_per_revolution) / config.points_per_revolution
    assert np.allclose(unpacked(sync["baseline"]), healthy(angles), atol=2e-3)
    assert sync["residual_peak"] < 2e-3

    impact = lambda angle: healthy(angle) + 5.0 * np.exp(-((angle - math.pi / 2) / 0.02) ** 2)  # noqa: E731
    for block in blocks(impact, 0.5, start=20_000):
        view.push(block)
    sync = view.snapshot()["synchronous"]
    residual = unpacked(sync["residual"])
    assert residual.max() == pytest.approx(5.0, rel=0.05)
    assert angles[np.argmax(residual)] == pytest.approx(math.pi / 2, abs=0.02)


def test_waveform_is_the_last_second_of_the_stream_whatever_the_block_sizes():
    """The ring gives the newest ``waveform_seconds`` of the stream in order, across wraps, a
    block longer than the ring and a restart; the shaft speed is that of those samples."""
    view = GearboxView(DashboardConfig(waveform_seconds=0.05))          # 1000 samples
    rng = np.random.default_rng(7)
    first, stream, angles = 0, np.empty(0), np.empty(0)
    for size in (600, 1, 399, 250, 1700, 3, 999, 1000, 7, 480):
        index = np.arange(first, first + size)
        angle = np.mod(2 * math.pi * (SHAFT_HZ + 5 * np.sin(index / 3000)) * index / RATE,
                       2 * math.pi)
        values = rng.normal(size=size)
        view.push(SampleBlock(NAMES, np.column_stack([index, index / RATE, angle, values]),
                              stamp_ns=round(first / RATE * 1e9), frame_id="gb"))
        first += size
        stream, angles = np.append(stream, values), np.append(angles, angle)
        if size == 3:                                    # the subscription was paused
            view.restart()
            stream, angles = np.empty(0), np.empty(0)
        shown, steps = view.last_samples()
        assert shown.tolist() == stream[-1000:].tolist()
        expected_hz = np.mod(np.diff(angles[-1000:]), 2 * math.pi).mean() / (2 * math.pi) * RATE
        if shown.size > 1:
            assert view.shaft_hz(steps) == pytest.approx(expected_hz, rel=1e-12)


def test_a_given_baseline_is_used_and_its_shape_checked():
    config = DashboardConfig(points_per_revolution=64, window_revolutions=4)
    view = GearboxView(config, baseline_average=np.ones(64))
    for block in blocks(lambda angle: np.ones_like(angle) * 2.0, 0.2):
        view.push(block)
    assert np.allclose(unpacked(view.snapshot()["synchronous"]["residual"]), 1.0)
    with pytest.raises(ParameterError, match="baseline_average"):
        GearboxView(config, baseline_average=np.ones(63))


def test_fleet_tile_goes_stale_when_silent_and_keeps_published_text():
    now = [100.0]
    fleet = Fleet(DashboardConfig(), stale_timeout_s=2.0, clock=lambda: now[0])
    fleet.add("/gb", "gb")
    fleet.on_status("gb", "gear_vibration_sim: gb", 0, "ok",
                    {"speed_rpm": "2400", "crack_depth_mm": "0.75", "samples_published": "1000"})
    fleet.on_indicators("/gb", 5_000_000_000, 1, "warn", {"score": "7.25", "severity": "1",
                                                         "fired": "rms,peak", "rms_z": "7.25"})
    now[0] += 1.0
    fleet.on_status("gb", "gear_vibration_sim: gb", 0, "ok", {"samples_published": "21000"})
    tile = fleet.fleet()["gearboxes"][0]
    assert (tile["score"], tile["fired"], tile["stale"]) == ("7.25", "rms,peak", False)
    assert tile["data_rate_hz"] == 20_000.0
    now[0] += 2.5
    tile = fleet.fleet()["gearboxes"][0]
    assert tile["stale"] and tile["state"] == "stale" and tile["data_rate_hz"] == 0.0
    detail = fleet.detail("gb", 0)
    assert detail["history"][0]["z"][3] == 7.25 and detail["history"][0]["score"] == 7.25
    assert fleet.detail("gb", detail["seq"])["history"] == []
