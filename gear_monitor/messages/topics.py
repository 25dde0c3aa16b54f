"""The monitor's topics, relative to its namespace (``-r __ns:=/gearbox1`` moves them all):

* ``monitor/indicators`` (``diagnostic_msgs/DiagnosticArray``): one status per window, with every
  indicator, its z-score, the score, the severity and the indicators that fired as KeyValues;
* ``monitor/alarm`` (``DiagnosticArray``, transient local, depth 1): the alarm state, published
  when it changes; a late subscriber gets the state in force;
* ``monitor/levels/<indicator>`` (``geometry_msgs/Vector3Stamped``), one per indicator of
  :data:`~gear_monitor.detection.indicators.INDICATOR_NAMES`: per window, ``x`` = the
  indicator's value, ``y`` = its z-score against the baseline, ``z`` = 1 if it fired, else 0;
* ``monitor/score`` (``Vector3Stamped``): per window, ``x`` = the score (largest one-sided
  z-score of the monitored indicators), ``y`` = the severity grade 0-4, ``z`` = the level as
  ``DiagnosticStatus.level`` (0 OK, 1 WARN, 2 ERROR, 3 STALE: not applicable).

The numeric topics are for plots (Foxglove, PlotJuggler: ``DiagnosticArray`` values are
strings); the two status topics carry the same numbers with their names. Every per-window
message is stamped with the end of the window's last revolution.
"""

from __future__ import annotations

import numpy as np

from gear_monitor.detection.detector import WindowResult
from gear_monitor.detection.indicators import INDICATOR_NAMES
from gear_vibration_sim.messages.topics import Vector3StampedCdr

INDICATORS_TOPIC = "monitor/indicators"
ALARM_TOPIC = "monitor/alarm"
SCORE_TOPIC = "monitor/score"
INDICATOR_LEVELS_NAMESPACE = "monitor/levels"


def indicator_topic(indicator: str) -> str:
    """Topic of one indicator's per-window numbers: ``monitor/levels/<indicator>``."""
    return f"{INDICATOR_LEVELS_NAMESPACE}/{indicator}"


#: The indicator topics, in the order of ``INDICATOR_NAMES``.
INDICATOR_TOPICS: tuple[str, ...] = tuple(indicator_topic(name) for name in INDICATOR_NAMES)
#: The per-window ``Vector3Stamped`` topics, in the order :func:`window_levels` gives them.
WINDOW_LEVEL_TOPICS: tuple[str, ...] = (SCORE_TOPIC, *INDICATOR_TOPICS)
#: Every topic the monitor publishes in its namespace (``/diagnostics`` aside).
MONITOR_TOPICS: tuple[str, ...] = (INDICATORS_TOPIC, ALARM_TOPIC, *WINDOW_LEVEL_TOPICS)


def window_levels(result: WindowResult, level: int, encoder: Vector3StampedCdr,
                  stamp_ns: int) -> list[tuple[str, bytes]]:
    """The numeric messages of one window: ``(topic, serialized Vector3Stamped)`` for
    ``monitor/score`` and each ``monitor/levels/<indicator>``, in :data:`WINDOW_LEVEL_TOPICS` order.

    Parameters
    ----------
    result : WindowResult
        The window.
    level : int
        Its ``DiagnosticStatus.level`` (as the window's status on ``monitor/indicators``).
    encoder : Vector3StampedCdr
        Of the gearbox's ``frame_id``.
    stamp_ns : int
        Of every message: the end of the window's last revolution, ns.
    """
    fired = set(result.fired)
    values, z_scores = result.indicators.as_dict(), result.z_scores.as_dict()
    rows = [(result.score, result.severity, level)]
    rows += [(values[name], z_scores[name], 1.0 if name in fired else 0.0) for name in INDICATOR_NAMES]
    messages = encoder.encode([stamp_ns] * len(rows), np.array(rows, dtype=float))
    return list(zip(WINDOW_LEVEL_TOPICS, messages))
