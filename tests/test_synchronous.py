"""Revolution resampling and sliding synchronous averages (gear_monitor.detection.resampling)."""

import math

import numpy as np
import pytest

from gear_monitor.detection.interpolation import SINC_HALF_WIDTH, band_limited_interpolation
from gear_monitor.detection.resampling import (
    RevolutionBatch,
    RevolutionResampler,
    angle_from_tach_pulses,
    resample_revolutions,
)
from gear_monitor.detection.stream_events import StreamEventKind
from gear_monitor.detection.synchronous_average import SlidingSynchronousAverage, window_means
from gear_monitor.errors import SignalShapeError

SAMPLE_RATE_HZ = 20_000.0
SHAFT_HZ = 40.0  # 2400 rpm
POINTS = 512


def shaft_signal(angle):
    """A signal defined in the angle domain: low orders, so linear interpolation is exact-ish."""
    return np.cos(3 * angle) + 0.5 * np.sin(5 * angle + 0.3)


def constant_speed_stream(duration_s, start_index=0):
    index = np.arange(start_index, start_index + round(duration_s * SAMPLE_RATE_HZ))
    time = index / SAMPLE_RATE_HZ
    unwrapped = 2 * np.pi * SHAFT_HZ * time
    return time, np.mod(unwrapped, 2 * np.pi), shaft_signal(unwrapped), index


def test_revolutions_sample_the_signal_in_angle_with_start_time_and_speed():
    time, angle, values, index = constant_speed_stream(0.5)
    result = resample_revolutions(time, angle, values, POINTS, sample_index=index)
    revolutions = result.revolutions
    assert result.events == ()
    # Revolution 0 starts at the first sample and 19 ends at the last: the interpolation kernel
    # needs SINC_HALF_WIDTH samples on both sides, so revolutions 1 .. 18 are complete.
    assert len(revolutions) == 18
    grid = 2 * np.pi * np.arange(POINTS) / POINTS
    np.testing.assert_allclose(revolutions.samples, np.tile(shaft_signal(grid), (18, 1)),
                               atol=5e-4)
    np.testing.assert_allclose(revolutions.start_time_s, np.arange(1, 19) / SHAFT_HZ, atol=1e-12)
    np.testing.assert_allclose(revolutions.speed_rpm, 2400.0, rtol=1e-9)
    np.testing.assert_array_equal(revolutions.index, np.arange(18))
    np.testing.assert_array_equal(revolutions.segment, 0)


def test_variable_speed_is_resampled_against_angle_not_time():
    time = np.arange(10_000) / SAMPLE_RATE_HZ
    unwrapped = 2 * np.pi * (30.0 * time + 40.0 * time ** 2)  # 30 Hz accelerating at 80 Hz/s
    result = resample_revolutions(time, np.mod(unwrapped, 2 * np.pi), shaft_signal(unwrapped),
                                  POINTS)
    grid = 2 * np.pi * np.arange(POINTS) / POINTS
    assert len(result.revolutions) == 23  # 25 turns in 0.5 s, minus the first and the last
    np.testing.assert_allclose(result.revolutions.samples,
                               np.tile(shaft_signal(grid), (23, 1)), atol=3e-4)
    assert np.all(np.diff(result.revolutions.speed_rpm) > 0.0)


def test_mesh_harmonics_near_the_band_edge_are_resampled_without_images():
    # Orders 170 and 190 at 41.3 Hz are 0.35 and 0.39 fs; a linear interpolator would leave
    # errors of about 0.2 (images at fs - f); the windowed sinc keeps them below 0.3 %.
    time = np.arange(10_000) / SAMPLE_RATE_HZ
    unwrapped = 2 * np.pi * 41.3 * time
    def mesh(angle):
        return np.cos(170 * angle) + 0.5 * np.sin(190 * angle + 0.2)
    revolutions = resample_revolutions(time, np.mod(unwrapped, 2 * np.pi), mesh(unwrapped),
                                       POINTS).revolutions
    grid = 2 * np.pi * np.arange(POINTS) / POINTS
    assert np.abs(revolutions.samples - mesh(grid)).max() < 3e-3


@pytest.mark.parametrize("target", [SINC_HALF_WIDTH - 1.5, 100 - SINC_HALF_WIDTH, 99.0, -5.0])
def test_interpolation_refuses_a_target_without_the_kernels_samples(target):
    """The compiled sums read the samples unchecked: a target with fewer than SINC_HALF_WIDTH
    samples on a side is refused, not summed from memory beside the array; the last allowed
    positions on both sides interpolate a constant exactly."""
    abscissa = np.arange(100.0)
    with pytest.raises(SignalShapeError, match="samples on each side"):
        band_limited_interpolation(abscissa, np.ones(100), np.array([50.0, target]))
    with pytest.raises(SignalShapeError, match="99 values for 100 abscissae"):
        band_limited_interpolation(abscissa, np.ones(99), np.array([50.0]))
    edges = np.array([SINC_HALF_WIDTH - 1.0, 100 - SINC_HALF_WIDTH - 1e-9])
    np.testing.assert_allclose(band_limited_interpolation(abscissa, np.ones(100), edges), 1.0,
                               rtol=1e-12)


def test_arbitrary_block_splits_give_the_same_revolutions_as_one_call():
    time, angle, values, index = constant_speed_stream(0.6)
    whole = resample_revolutions(time, angle, values, POINTS, sample_index=index).revolutions
    rng = np.random.default_rng(7)
    cuts = np.sort(np.concatenate((rng.integers(0, time.size, 60), [5, 5, 6, 1000, 1001])))
    resampler = RevolutionResampler(POINTS)
    pieces = []
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, time.size]):
        result = resampler.push(time[lo:hi], angle[lo:hi], values[lo:hi], index[lo:hi])
        assert result.events == ()
        pieces.append(result.revolutions)
    split = RevolutionBatch.concatenate(pieces, POINTS)
    assert len(split) == len(whole) == 22
    np.testing.assert_allclose(split.samples, whole.samples, rtol=0, atol=1e-12)
    np.testing.assert_allclose(split.start_time_s, whole.start_time_s, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(split.index, whole.index)


def test_time_going_backwards_is_reported_and_starts_a_new_segment():
    time, angle, values, _ = constant_speed_stream(0.3)
    resampler = RevolutionResampler(POINTS)
    first = resampler.push(time, angle, values)
    replay = resampler.push(time, angle, values)  # a looped replay without sample indices
    assert first.events == ()
    (event,) = replay.events
    assert event.kind is StreamEventKind.TIME_BACKWARDS
    assert event.time_s == 0.0 and event.previous_time_s == pytest.approx(time[-1])
    assert event.segment == 1 and event.discarded_samples > 0
    assert len(replay.revolutions) == len(first.revolutions) == 10
    np.testing.assert_array_equal(replay.revolutions.segment, 1)
    np.testing.assert_array_equal(replay.revolutions.index_in_segment, np.arange(10))
    np.testing.assert_array_equal(replay.revolutions.index, 10 + np.arange(10))


def test_sample_index_going_back_is_a_restart():
    time, angle, values, index = constant_speed_stream(0.2)
    resampler = RevolutionResampler(POINTS)
    resampler.push(time, angle, values, index)
    later = time + 1.0  # the clock goes on, the run restarts at sample 0
    (event,) = resampler.push(later, angle, values, index).events
    assert event.kind is StreamEventKind.RESTART
    assert (event.previous_sample_index, event.sample_index) == (index[-1], 0)


@pytest.mark.parametrize("with_index", [True, False])
def test_a_gap_is_reported_and_no_revolution_spans_it(with_index):
    time, angle, values, index = constant_speed_stream(0.5)
    keep = np.r_[0:4_000, 4_300:time.size]
    resampler = RevolutionResampler(POINTS)
    result = resampler.push(time[keep], angle[keep], values[keep],
                            index[keep] if with_index else None)
    (event,) = result.events
    assert event.kind is StreamEventKind.GAP
    assert event.time_s == pytest.approx(4_300 / SAMPLE_RATE_HZ)
    assert event.previous_time_s == pytest.approx(3_999 / SAMPLE_RATE_HZ)
    if with_index:
        assert (event.previous_sample_index, event.sample_index) == (3_999, 4_300)
    revolutions = result.revolutions
    np.testing.assert_allclose(revolutions.end_time_s - revolutions.start_time_s, 1 / SHAFT_HZ)
    before_gap = revolutions.end_time_s <= 4_000 / SAMPLE_RATE_HZ
    assert np.all(revolutions.start_time_s[~before_gap] >= 4_300 / SAMPLE_RATE_HZ)
    assert before_gap.sum() == 6 and len(revolutions) == 6 + 10  # 1 .. 6, then 9 .. 18


def test_gap_between_blocks_is_detected_with_the_given_sample_rate():
    time, angle, values, _ = constant_speed_stream(0.2)
    resampler = RevolutionResampler(POINTS, sample_rate_hz=SAMPLE_RATE_HZ)
    assert resampler.push(time[:10], angle[:10], values[:10]).events == ()
    (event,) = resampler.push(time[12:], angle[12:], values[12:]).events
    assert event.kind is StreamEventKind.GAP and event.previous_time_s == time[9]


def test_invalid_samples_and_standstill_give_one_event_per_run():
    time, angle, values, index = constant_speed_stream(0.3)
    values = values.copy()
    values[2_000:2_050] = np.nan
    angle = angle.copy()
    angle[4_000:4_100] = angle[4_000]  # the shaft stops for 100 samples
    result = resample_revolutions(time, angle, values, POINTS, sample_index=index)
    kinds = [event.kind for event in result.events]
    assert kinds == [StreamEventKind.INVALID_SAMPLES, StreamEventKind.ANGLE_DISCONTINUITY]
    assert result.events[1].discarded_samples >= 99
    assert np.all(np.isfinite(result.revolutions.samples))


def test_reset_drops_the_partial_revolution_without_an_event():
    time, angle, values, index = constant_speed_stream(0.1)
    resampler = RevolutionResampler(POINTS)
    resampler.push(time[:700], angle[:700], values[:700], index[:700])
    resampler.reset()
    result = resampler.push(time[700:], angle[700:], values[700:], index[700:])
    assert result.events == ()
    assert result.revolutions.start_time_s[0] == pytest.approx(2 / SHAFT_HZ)
    assert result.revolutions.segment[0] == 1


def test_tach_pulses_give_the_same_revolutions_as_the_angle():
    time, angle, values, _ = constant_speed_stream(0.3)
    pulses = np.arange(11) / SHAFT_HZ  # the pulses of the first 10 revolutions only
    from_tach = resample_revolutions(time, angle_from_tach_pulses(time, pulses), values, POINTS)
    from_angle = resample_revolutions(time, angle, values, POINTS)
    assert from_tach.events == ()  # the NaN angles after the last pulse are still pending
    assert len(from_tach.revolutions) == 8  # 1 .. 8: 9 ends at the last pulse, no samples after
    np.testing.assert_allclose(from_tach.revolutions.samples,
                               from_angle.revolutions.samples[:8], atol=1e-9)


def test_mismatched_block_lengths_raise():
    with pytest.raises(SignalShapeError, match="differ in length"):
        RevolutionResampler(POINTS).push(np.zeros(3), np.zeros(3), np.zeros(2))


def _batch(samples, segment):
    count = samples.shape[0]
    return RevolutionBatch(samples, np.arange(count) * 0.025, np.arange(1, count + 1) * 0.025,
                           np.arange(count), np.asarray(segment), np.arange(count))


def test_sliding_average_matches_direct_means_across_pushes_and_resets_on_new_segment():
    rng = np.random.default_rng(3)
    samples = rng.standard_normal((40, 8))
    sliding = SlidingSynchronousAverage(window_revolutions=6, hop_revolutions=4)
    batch = _batch(samples, np.zeros(40, dtype=np.int64))
    windows = [sliding.push(batch.select(slice(lo, hi)))
               for lo, hi in ((0, 5), (5, 6), (6, 23), (23, 40))]
    averages = np.concatenate([w.averages for w in windows])
    ends = [6, 10, 14, 18, 22, 26, 30, 34, 38]
    np.testing.assert_allclose(averages, [samples[e - 6:e].mean(axis=0) for e in ends],
                               atol=1e-12)
    np.testing.assert_allclose(np.concatenate([w.speed_rad_s for w in windows]),
                               2 * math.pi * SHAFT_HZ)
    segmented = _batch(samples[:12], [0] * 8 + [1] * 4)
    assert len(SlidingSynchronousAverage(6, 1).push(segmented)) == 3  # ends 6, 7, 8 only


def test_window_means_of_the_cumulative_sum_are_exact_means():
    samples = np.arange(30.0).reshape(10, 3)
    np.testing.assert_allclose(window_means(samples, np.array([3, 10]), 3),
                               [samples[:3].mean(0), samples[7:].mean(0)])
