"""ERROR holds while a crack's evidence still reaches WARN (issue 17: ERROR -> WARN -> ERROR
flapping while a crack stays); it steps down only below ``k_warn``."""

import numpy as np

from gear_monitor.detection.alarms import AlarmConfig, AlarmLevel, AlarmMonitor
from gear_monitor.detection.baseline import OperatingPoint
from gear_monitor.detection.indicators import INDICATOR_NAMES

POINT = OperatingPoint(speed_rpm=2400.0, torque_Nm=0.68)
CONFIG = AlarmConfig(raise_windows=3)     # k_warn 5, k_error 10, clear ratio 0.75, M 3, N 5


def transitions(scores):
    monitor = AlarmMonitor(CONFIG, POINT)
    found = []
    for i, score in enumerate(scores):
        z = np.zeros(len(INDICATOR_NAMES))
        z[INDICATOR_NAMES.index("rms")] = score
        decision = monitor.update(float(i), z, POINT)
        if decision.transition is not None:
            found.append((decision.transition.previous, decision.transition.level))
    return found


def test_a_score_hovering_between_the_warn_and_error_thresholds_keeps_error():
    # Below the ERROR clear threshold (7.5) for 5 windows, then above k_error again, three times:
    # before, ERROR -> WARN -> ERROR each time.
    hovering = [12.0] * 3 + ([6.0] * 5 + [12.0] * 3) * 3
    assert transitions(hovering) == [(AlarmLevel.OK, AlarmLevel.ERROR)]


def test_error_steps_down_once_the_evidence_is_below_warn():
    scores = [12.0] * 3 + [6.0] * 10 + [4.0] * 5 + [1.0] * 5
    assert transitions(scores) == [(AlarmLevel.OK, AlarmLevel.ERROR), (AlarmLevel.ERROR, AlarmLevel.WARN),
                                   (AlarmLevel.WARN, AlarmLevel.OK)]
