"""Alarm thresholds, persistence, hysteresis, severity and applicability (gear_monitor.detection.alarms)."""

import numpy as np
import pytest

from gear_monitor.detection.alarms import AlarmConfig, AlarmLevel, AlarmMonitor
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.indicators import INDICATOR_NAMES
from gear_vibration_sim.errors import ParameterError

BASELINE_POINT = OperatingPoint(speed_rpm=2400.0, torque_Nm=50.0)
CONFIG = AlarmConfig(k_warn=4.0, k_error=8.0, clear_ratio=0.75, raise_windows=3,
                     clear_windows=5, severity_z_edges=(4.0, 8.0, 16.0, 32.0),
                     indicators=INDICATOR_NAMES)


def z_with(score, name="peak"):
    """z-scores that are all 0.1 except ``name``."""
    z = np.full(len(INDICATOR_NAMES), 0.1)
    z[INDICATOR_NAMES.index(name)] = score
    return z


def run(monitor, scores, point=BASELINE_POINT):
    return [monitor.update(float(i), z_with(s), point) for i, s in enumerate(scores)]


def levels(decisions):
    return [d.level for d in decisions]


OK, WARN, ERROR = AlarmLevel.OK, AlarmLevel.WARN, AlarmLevel.ERROR


def test_one_exceeding_window_does_not_raise_three_consecutive_do():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    decisions = run(monitor, [5.0, 1.0, 5.0, 5.0, 1.0, 5.0, 5.0, 5.0])
    assert levels(decisions) == [OK] * 7 + [WARN]
    assert decisions[0].fired == ("peak",) and decisions[0].severity == 0
    transitions = [d.transition for d in decisions if d.transition is not None]
    assert len(transitions) == 1
    assert (transitions[0].time_s, transitions[0].previous, transitions[0].level) == (7.0, OK, WARN)
    assert transitions[0].fired == ("peak",)


def test_warn_clears_only_after_five_windows_below_the_lower_threshold():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    # Raised, then between the clear (3) and warn (4) thresholds, then below 3 with one relapse.
    decisions = run(monitor, [5.0] * 3 + [3.5] * 10 + [2.0] * 4 + [3.2] + [2.0] * 5)
    assert levels(decisions) == [OK] * 2 + [WARN] * 20 + [OK]


def test_error_is_raised_directly_and_steps_down_through_warn():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    # Below the WARN threshold (4) but above its clear threshold (3): down to WARN, then OK.
    decisions = run(monitor, [9.0] * 3 + [3.5] * 5 + [1.0] * 5)
    assert levels(decisions) == [OK] * 2 + [ERROR] * 5 + [WARN] * 5 + [OK]
    transitions = [(d.transition.previous, d.transition.level) for d in decisions if d.transition]
    assert transitions == [(OK, ERROR), (ERROR, WARN), (WARN, OK)]


def test_overwhelming_evidence_raises_error_at_once():
    monitor = AlarmMonitor(AlarmConfig(k_warn=4.0, k_error=8.0, k_immediate=40.0,
                                       indicators=INDICATOR_NAMES), BASELINE_POINT)
    decisions = run(monitor, [1.0, 39.0, 1.0, 41.0])
    assert levels(decisions) == [OK, OK, OK, ERROR]
    assert "k_immediate" in decisions[-1].transition.reason


def test_error_clears_straight_to_ok_when_far_below_both_thresholds():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    assert levels(run(monitor, [9.0] * 3 + [1.0] * 5))[-2:] == [ERROR, OK]


def test_warn_escalates_to_error_with_persistence():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    assert levels(run(monitor, [5.0] * 3 + [9.0] * 2 + [5.0] + [9.0] * 3)) == \
        [OK] * 2 + [WARN] * 6 + [ERROR]


def test_severity_is_a_grade_from_the_score_and_zero_without_alarm():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    decisions = run(monitor, [40.0, 40.0, 40.0, 20.0, 10.0, 5.0, 3.5])
    assert [d.severity for d in decisions] == [0, 0, 4, 3, 2, 1, 1]
    assert [CONFIG.severity(s) for s in (0.0, 3.9, 4.0, 7.9, 8.0, 16.0, 32.0, 1e9)] == \
        [0, 0, 1, 1, 2, 3, 4, 4]


def test_negative_z_scores_count_and_nan_is_no_evidence():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    z = z_with(-6.0, "min_value")
    z[INDICATOR_NAMES.index("kurtosis")] = np.nan
    decision = monitor.update(0.0, z, BASELINE_POINT)
    assert decision.score == 6.0 and decision.fired == ("min_value",)


def test_only_the_configured_indicators_are_monitored():
    monitor = AlarmMonitor(AlarmConfig(indicators=("fm4", "na4")), BASELINE_POINT)
    assert all(d.level is OK and d.score < 1 for d in run(monitor, [50.0] * 5))


def test_operating_point_outside_the_baseline_is_not_applicable_not_an_alarm():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    run(monitor, [9.0] * 3)
    assert monitor.level is ERROR
    heavier = OperatingPoint(speed_rpm=2400.0, torque_Nm=60.0)  # +20 % > 10 % tolerance
    decision = monitor.update(3.0, z_with(9.0), heavier)
    assert decision.level is AlarmLevel.NOT_APPLICABLE and not decision.level.is_alarm
    assert decision.severity == 0 and "torque" in decision.transition.reason
    faster = OperatingPoint(speed_rpm=2600.0, torque_Nm=50.0)  # +8 % > 3 % tolerance
    assert monitor.update(4.0, z_with(9.0), faster).level is AlarmLevel.NOT_APPLICABLE
    back = run(monitor, [9.0] * 3, OperatingPoint(2470.0, 50.0))  # +2.9 %: applicable again
    assert levels(back) == [OK, OK, ERROR]  # persistence counts again from zero
    assert "back within" in back[0].transition.reason
    assert monitor.update(9.0, z_with(0.0), BASELINE_POINT, measured_speed_rpm=2000.0).level \
        is AlarmLevel.NOT_APPLICABLE


def test_diagnostic_levels_match_ros_diagnostic_status():
    assert [level.diagnostic_level for level in AlarmLevel] == [0, 1, 2, 3]


@pytest.mark.parametrize("changes, name", [
    (dict(k_error=3.0), "k_error"),
    (dict(k_immediate=5.0), "k_immediate"),
    (dict(clear_ratio=1.0), "clear_ratio"),
    (dict(raise_windows=0), "raise_windows"),
    (dict(severity_z_edges=(4.0, 8.0, 8.0, 16.0)), "severity_z_edges"),
    (dict(indicators=("peak", "spikiness")), "indicators"),
    (dict(speed_tolerance_fraction=-0.1), "speed_tolerance_fraction"),
])
def test_invalid_alarm_parameters_name_the_parameter(changes, name):
    with pytest.raises(ParameterError) as raised:
        AlarmConfig(**changes)
    assert raised.value.name == name


def test_only_the_crack_direction_is_evidence():
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    # A far quieter residual (every z very negative) and a Min that rises are no evidence ...
    quiet = np.full(len(INDICATOR_NAMES), -100.0)
    quiet[INDICATOR_NAMES.index("min_value")] = 100.0
    decisions = [monitor.update(float(i), quiet, BASELINE_POINT) for i in range(5)]
    assert levels(decisions) == [OK] * 5 and all(d.score == 0.0 for d in decisions)
    # ... a Min that falls is.
    falling = z_with(-9.0, "min_value")
    decision = monitor.update(5.0, falling, BASELINE_POINT)
    assert decision.score == 9.0 and decision.fired == ("min_value",)


def test_window_checks_from_the_data():
    config = AlarmConfig()
    steady = np.full(20, 2400.0), np.full(20, 1.0)
    assert config.window_inapplicability(*steady, 1.0, 1.0) is None
    assert config.window_inapplicability(*steady, 1.1, 1.0) is None  # within 15 %
    assert "regular amplitude 120 %" in config.window_inapplicability(*steady, 1.2, 1.0)
    ramp = np.linspace(2400.0, 2430.0, 20)
    assert "transient: speed" in config.window_inapplicability(ramp, steady[1], 1.0, 1.0)
    step = np.r_[np.ones(19), 1.05]
    assert "transient: regular amplitude" in config.window_inapplicability(steady[0], step,
                                                                          1.0, 1.0)
    # Heavy noise: 6 times the healthy revolution-to-revolution scatter is still steady.
    assert config.window_inapplicability(steady[0], step, 1.0, 1.0, 0.01) is None


def test_declared_steps_and_a_caller_reason_make_a_window_not_applicable():
    config = AlarmConfig()
    assert not config.is_step(OperatingPoint(2400.0, 0.68), OperatingPoint(2410.0, 0.69))
    assert config.is_step(OperatingPoint(2400.0, 0.68), OperatingPoint(2430.0, 0.68))
    assert config.is_step(OperatingPoint(2400.0, 0.68), OperatingPoint(2400.0, 0.72))
    monitor = AlarmMonitor(CONFIG, BASELINE_POINT)
    run(monitor, [9.0, 9.0])
    decision = monitor.update(2.0, z_with(9.0), BASELINE_POINT, 2400.0, "transient: test")
    assert decision.level is AlarmLevel.NOT_APPLICABLE and decision.transition.reason == \
        "transient: test"
    # The persistence restarted: two more windows above k_warn do not raise yet.
    assert levels(run(monitor, [9.0, 9.0])) == [OK, OK]


def test_extreme_values_are_reported_but_not_monitored_by_default():
    monitor = AlarmMonitor(AlarmConfig(), BASELINE_POINT)
    decisions = [monitor.update(float(i), z_with(60.0, "peak"), BASELINE_POINT) for i in range(5)]
    assert levels(decisions) == [OK] * 5
    assert monitor.update(5.0, z_with(60.0, "na4"), BASELINE_POINT).level is ERROR
