"""Baseline and the whole crack-detector pipeline on synthetic gear signals."""

import math
import zipfile

import numpy as np
import pytest

from gear_monitor.detection.alarms import AlarmConfig, AlarmLevel, AlarmTransition
from gear_monitor.detection.baseline import Baseline, OperatingPoint, build_baseline
from gear_monitor.detection.detector import CrackDetector, DetectorConfig, DetectorEvent, DetectorEventKind
from gear_monitor.detection.indicators import difference_signal, normalised_residual
from gear_monitor.detection.resampling import resample_revolutions
from gear_monitor.detection.stream_events import StreamEvent, StreamEventKind
from gear_monitor.errors import BaselineFileError, BaselineMismatchError
from gear_vibration_sim.errors import ParameterError

SAMPLE_RATE_HZ = 20_000.0
SHAFT_HZ = 40.0  # 2400 rpm
TEETH = 25
NOISE = 0.3  # per-sample noise standard deviation, in signal units
POINT = OperatingPoint(speed_rpm=2400.0, torque_Nm=50.0)
# Windows of 10 revolutions: 3 consecutive ones share none from first to last (3 x 5 > 10).
CONFIG = DetectorConfig(baseline_revolutions=100, settle_revolutions=2, window_revolutions=10,
                        hop_revolutions=5, alarm=AlarmConfig(raise_windows=3))
BLOCK = 1000


def gear_signal(start_revolution, revolutions, impulse_amplitude=None, seed=0):
    """Mesh harmonics at 25x the shaft order + white noise + an optional impact per revolution.

    ``impulse_amplitude(time_s)`` scales a narrow bump at pinion angle 1 rad (the cracked tooth).
    """
    per_revolution = SAMPLE_RATE_HZ / SHAFT_HZ
    index = np.arange(round(start_revolution * per_revolution),
                      round((start_revolution + revolutions) * per_revolution))
    time = index / SAMPLE_RATE_HZ
    angle = 2 * np.pi * SHAFT_HZ * time
    values = (np.cos(TEETH * angle) + 0.4 * np.sin(2 * TEETH * angle + 0.5)
              + 0.1 * np.cos(3 * TEETH * angle + 1.0)
              + NOISE * np.random.default_rng(seed).standard_normal(time.size))
    if impulse_amplitude is not None:
        offset = np.mod(angle, 2 * np.pi) - 1.0
        values += impulse_amplitude(time) * np.exp(-0.5 * (offset / 0.015) ** 2)
    return time, np.mod(angle, 2 * np.pi), values, index


def feed(detector, stream, point=POINT):
    time, angle, values, index = stream
    results, events = [], []
    for lo in range(0, time.size, BLOCK):
        hi = lo + BLOCK
        output = detector.feed(time[lo:hi], angle[lo:hi], values[lo:hi], operating_point=point,
                               sample_index=index[lo:hi])
        results += output.results
        events += output.events
    return results, events


def transitions(events):
    return [(e.previous, e.level) for e in events if isinstance(e, AlarmTransition)]


@pytest.fixture(scope="module")
def baseline():
    detector = CrackDetector(CONFIG)
    feed(detector, gear_signal(0, 105))
    assert detector.baseline is not None
    return detector.baseline


def test_healthy_gear_learns_a_baseline_and_raises_no_alarm():
    detector = CrackDetector(CONFIG)
    results, events = feed(detector, gear_signal(0, 302, seed=1))
    learned = [e for e in events if isinstance(e, DetectorEvent)]
    assert [e.kind for e in learned] == [DetectorEventKind.BASELINE_LEARNED]
    # Revolutions 1 .. 300 are complete (the interpolation kernel needs samples on both sides);
    # 1 .. 2 settle, 3 .. 102 learn, 103 .. 300 are monitored.
    assert learned[0].time_s == pytest.approx(103 / SHAFT_HZ)
    assert len(results) == (198 - 10) // 5 + 1
    assert transitions(events) == []
    assert all(r.level is AlarmLevel.OK and r.severity == 0 for r in results)
    assert max(r.score for r in results) < CONFIG.alarm.k_warn
    assert np.allclose([r.speed_rpm for r in results], 2400.0)


def test_growing_impact_once_per_revolution_gives_warn_then_error(baseline):
    start = 103 / SHAFT_HZ
    growth_per_s = 0.1  # impact amplitude per second, against a per-sample noise of 0.3
    detector = CrackDetector(CONFIG, baseline)
    results, events = feed(detector, gear_signal(
        103, 400, lambda t: growth_per_s * np.maximum(t - start, 0.0), seed=2))
    assert transitions(events) == [(AlarmLevel.OK, AlarmLevel.WARN),
                                   (AlarmLevel.WARN, AlarmLevel.ERROR)]
    warn, error = [e for e in events if isinstance(e, AlarmTransition)]
    assert warn.time_s < error.time_s
    # Raised while the impact is below twice the per-sample noise (about 5 sigma of the residual).
    assert growth_per_s * (warn.time_s - start) < 2 * NOISE
    assert warn.fired and warn.severity >= 1 and error.severity >= 1
    after_error = [r for r in results if r.end_time_s >= error.time_s]
    assert all(r.level is AlarmLevel.ERROR for r in after_error)
    last = after_error[-1]  # impact about 3 times the sample noise
    assert last.score > 3 * CONFIG.alarm.k_error
    assert last.z_scores.kurtosis > 10 and last.z_scores.fm4 > 10


def test_residual_of_a_healthy_gear_is_only_the_window_noise_outside_the_regular_orders():
    window, count = 10, 200
    time, angle, values, _ = gear_signal(0, 400, seed=4)
    noise = NOISE * np.random.default_rng(4).standard_normal(time.size)  # gear_signal's noise
    healthy, noise_only = (resample_revolutions(time, angle, signal).revolutions.samples
                           for signal in (values, noise))
    reference = build_baseline(healthy[:count], POINT, CONFIG.channel,
                               window_revolutions=window, hop_revolutions=5,
                               components=CONFIG.components)
    monitored = healthy[count:count + 190].reshape(19, window, -1).mean(axis=1)
    residual, regular_rms = normalised_residual(monitored, CONFIG.components)
    # The mesh harmonics are the window's own: what is left is the window's noise without the
    # regular orders, relative to the regular RMS (that of the three harmonics, 0.77) ...
    np.testing.assert_allclose(regular_rms, math.sqrt((1 + 0.4 ** 2 + 0.1 ** 2) / 2), rtol=0.02)
    noise_windows = noise_only[count:count + 190].reshape(19, window, -1).mean(axis=1)
    np.testing.assert_allclose(residual * regular_rms[:, None],
                               difference_signal(noise_windows, CONFIG.components), atol=1e-4)
    values, z_scores = reference.evaluate(monitored)
    # ... whose RMS is that of the window-averaged noise in the orders kept.
    removed = CONFIG.components.removed_orders(healthy.shape[1])
    kept = 1 - (2 * np.count_nonzero(removed) - 1) / healthy.shape[1]
    expected = np.std(noise_only) / math.sqrt(window) * math.sqrt(kept) / np.mean(regular_rms)
    assert np.mean(values[:, 3]) == pytest.approx(expected, rel=0.05)
    assert reference.indicator_mean[3] == pytest.approx(expected, rel=0.05)
    assert reference.regular_rms == pytest.approx(np.mean(regular_rms), rel=0.01)
    assert abs(np.mean(z_scores[:, 3])) < 1.0


def test_given_baseline_monitors_at_once_and_not_at_another_operating_point(baseline):
    detector = CrackDetector(CONFIG, baseline)
    results, events = feed(detector, gear_signal(0, 40, seed=5),
                           OperatingPoint(speed_rpm=2400.0, torque_Nm=80.0))
    assert len(results) == 6 and not any(isinstance(e, DetectorEvent) for e in events)
    assert all(r.level is AlarmLevel.NOT_APPLICABLE for r in results)
    assert transitions(events) == [(AlarmLevel.OK, AlarmLevel.NOT_APPLICABLE)]


def test_operating_point_change_while_learning_restarts_the_baseline():
    detector = CrackDetector(CONFIG)
    feed(detector, gear_signal(0, 50, seed=6))
    _, events = feed(detector, gear_signal(50, 60, seed=7), OperatingPoint(2400.0, 100.0))
    assert [e.kind for e in events if isinstance(e, DetectorEvent)] == \
        [DetectorEventKind.BASELINE_RESTARTED]
    assert detector.baseline is None and detector.learning_progress == (60, 100)


def test_looped_replay_is_reported_and_windows_restart(baseline):
    detector = CrackDetector(CONFIG, baseline)
    stream = gear_signal(0, 30, seed=8)
    first, _ = feed(detector, stream)
    replay, events = feed(detector, stream)
    (event,) = [e for e in events if isinstance(e, StreamEvent)]
    assert event.kind is StreamEventKind.RESTART
    assert len(replay) == len(first) == 4  # 1 .. 28 complete, 3 .. 28 used: 4 windows of 10
    assert replay[0].start_time_s == pytest.approx(3 / SHAFT_HZ)


def test_baseline_save_load_round_trip(baseline, tmp_path):
    path = baseline.save(tmp_path / "healthy.npz")
    loaded = Baseline.load(path)
    for name in ("average", "indicator_mean", "indicator_std", "indicator_spread"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(baseline, name))
    for name in ("na4_reference_variance", "regular_rms", "operating_point", "channel", "revolution_count",
                 "window_revolutions", "hop_revolutions", "components", "top_order"):
        assert getattr(loaded, name) == getattr(baseline, name)
    windows = np.random.default_rng(9).standard_normal((3, baseline.points_per_revolution))
    np.testing.assert_array_equal(loaded.evaluate(windows)[1], baseline.evaluate(windows)[1])
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_corrupted_or_foreign_baseline_files_are_rejected(baseline, tmp_path):
    good = baseline.save(tmp_path / "good.npz").read_bytes()
    flipped = bytearray(good)
    with zipfile.ZipFile(tmp_path / "good.npz") as archive:
        member = archive.getinfo("average.npy")
    middle = member.header_offset + 30 + len(member.filename) + 200
    flipped[middle:middle + 8] = bytes(b ^ 0xFF for b in flipped[middle:middle + 8])
    cases = {"flipped.npz": bytes(flipped), "truncated.npz": good[:len(good) // 2],
             "text.npz": b"not a baseline at all\n"}
    for name, content in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(BaselineFileError) as raised:
            Baseline.load(tmp_path / name)
        assert name in str(raised.value)
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(BaselineFileError, match="not an .npz"):
        Baseline.load(tmp_path / "array.npy")
    np.savez(tmp_path / "other.npz", format=np.array("something.else"))
    with pytest.raises(BaselineFileError, match="missing fields"):
        Baseline.load(tmp_path / "other.npz")
    with pytest.raises(BaselineFileError, match="no such file"):
        Baseline.load(tmp_path / "absent.npz")


@pytest.mark.parametrize("field, value, message", [
    ("average", np.zeros(40), "invalid content"),  # 40 points cannot resolve mesh order 25
    ("indicator_std", -np.ones(9), "invalid content"),
    ("format_version", np.array(1), "format version 1 .* learn the baseline again"),
    ("speed_rpm", np.array([2400.0, 2400.0]), "not a scalar"),
    ("indicator_names", np.array(["peak"]), "indicator names"),
])
def test_baseline_file_with_inconsistent_content_is_rejected(baseline, tmp_path, field, value,
                                                             message):
    baseline.save(tmp_path / "good.npz")
    with np.load(tmp_path / "good.npz") as archive:
        content = dict(archive)
    content[field] = value
    np.savez(tmp_path / "bad.npz", **content)
    with pytest.raises(BaselineFileError, match=message):
        Baseline.load(tmp_path / "bad.npz")


def test_baseline_of_another_configuration_is_refused(baseline):
    with pytest.raises(BaselineMismatchError) as raised:
        CrackDetector(DetectorConfig(baseline_revolutions=100, window_revolutions=5,
                                     hop_revolutions=5), baseline)
    assert raised.value.field == "window_revolutions"


@pytest.mark.parametrize("changes, name", [
    (dict(window_revolutions=1), "window_revolutions"),
    (dict(baseline_revolutions=50), "baseline_revolutions"),
    (dict(points_per_revolution=40), "points_per_revolution"),
    (dict(channel="pinion_speed"), "channel"),
    (dict(gap_tolerance=0.0), "gap_tolerance"),
    (dict(band_fraction=0.0), "band_fraction"),
    (dict(band_fraction=0.6), "band_fraction"),
])
def test_invalid_detector_parameters_name_parameter_value_and_range(changes, name):
    settings = dict(baseline_revolutions=100, window_revolutions=10, hop_revolutions=5)
    settings.update(changes)
    with pytest.raises(ParameterError) as raised:
        DetectorConfig(**settings)
    assert raised.value.name == name and raised.value.value == changes[name]
    assert "allowed" in str(raised.value)


def test_a_learned_baseline_analyses_the_usable_band_of_its_speed(baseline):
    """fs / 2.56 of 500 samples per revolution: orders up to 195.3 (the default band_fraction)."""
    assert baseline.top_order == pytest.approx(500 / 2.56, rel=1e-6)


def test_content_above_the_analysis_band_is_no_residual(baseline):
    """A strong non-mesh tone above the band (what an ADC's transition band folds in) changes
    nothing; the same tone inside the band is all of the residual."""
    points = baseline.points_per_revolution
    angle = 2 * np.pi * np.arange(points) / points
    regular = np.cos(TEETH * angle)
    for order, inside in ((int(baseline.top_order) + 3, False), (130, True)):
        tone = 0.2 * np.cos(order * angle + 0.3)
        residual, regular_rms = normalised_residual(regular + tone, baseline.components,
                                                    baseline.top_order)
        assert regular_rms == pytest.approx(np.std(regular))
        expected = tone / np.std(regular) if inside else np.zeros(points)
        np.testing.assert_allclose(residual, expected, atol=1e-12)


def test_baseline_file_of_version_2_is_read_without_a_band(baseline, tmp_path):
    baseline.save(tmp_path / "v3.npz")
    with np.load(tmp_path / "v3.npz") as archive:
        content = {key: archive[key] for key in archive.files if key != "top_order"}
    content["format_version"] = np.array(2)
    np.savez(tmp_path / "v2.npz", **content)
    old = Baseline.load(tmp_path / "v2.npz")
    assert old.top_order is None
    windows = np.random.default_rng(3).standard_normal((2, baseline.points_per_revolution))
    residual, _ = normalised_residual(windows, baseline.components)
    np.testing.assert_allclose(old.evaluate(windows)[0][:, 3],
                               np.sqrt(np.mean(residual ** 2, axis=-1)))


def test_the_band_ends_where_resampling_onto_fewer_points_folds():
    """500 samples per revolution onto 400 points: orders up to 0.55 x 500 survive the kernel and
    fold down to 400 - 275 = 125, below the 195 of the acquisition's band."""
    config = DetectorConfig(points_per_revolution=400, baseline_revolutions=100,
                            settle_revolutions=2, window_revolutions=10, hop_revolutions=5)
    detector = CrackDetector(config)
    feed(detector, gear_signal(0, 105))
    assert detector.baseline.top_order == pytest.approx(400 - 0.55 * 500, rel=1e-6)
