"""A node that collects a detector node's verdicts from its alarm topic, for scoring over ROS.

The contract a detector node (in any language) keeps to be scored by ``gear-monitor score
--ros-detector``: it subscribes to ``<ns>/vibration/block`` and publishes
``diagnostic_msgs/DiagnosticArray`` on ``<ns>/monitor/alarm`` (the built-in monitor's topic), one
message per verdict or per change of verdict, with

* ``header.stamp``: the stream time the verdict was made at (the block stamps' clock);
* ``status[0].level``: OK, WARN or ERROR (STALE, or no status: no verdict);
* optionally a key ``score`` in ``status[0].values``: the detector's measure of how far from
  healthy, for the ROC curve.
"""

from __future__ import annotations

import math
import threading

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from gear_monitor.scoring.detectors import LEVELS as DECISION_LEVELS
from gear_monitor.scoring.detectors import Decision
from gear_vibration_sim.messages.diagnostics import LEVELS
from gear_vibration_sim.units import NS_PER_S

#: A status level as a decision's level: the project's diagnostic levels 0-2 are ok, warn, error.
_LEVEL_NAMES = {LEVELS[rank]: name for rank, name in enumerate(DECISION_LEVELS)}


def decision_of(msg: DiagnosticArray) -> Decision | None:
    """The verdict an alarm message states, or ``None`` (STALE, no status, unknown level)."""
    if not msg.status:
        return None
    status = msg.status[0]
    level = _LEVEL_NAMES.get(status.level)
    if level is None:
        return None
    values = {kv.key: kv.value for kv in status.values}
    try:
        score = float(values.get("score", "nan"))
    except ValueError:
        score = math.nan
    stamp = msg.header.stamp
    return Decision((stamp.sec * NS_PER_S + stamp.nanosec) / NS_PER_S, level, score)


class AlarmListener(Node):
    """Subscribes to one alarm topic (reliable, volatile: it matches volatile and latched
    publishers alike) and keeps every verdict received, in arrival order."""

    def __init__(self, topic: str, *, node_name: str = "score_alarm_listener"):
        super().__init__(node_name)
        self._lock = threading.Lock()
        self._decisions: list[Decision] = []
        qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        self._subscription = self.create_subscription(DiagnosticArray, topic, self._on_alarm, qos)

    def _on_alarm(self, msg: DiagnosticArray) -> None:
        decision = decision_of(msg)
        if decision is not None:
            with self._lock:
                self._decisions.append(decision)

    @property
    def publishers(self) -> int:
        """Publishers matched on the alarm topic."""
        return self.count_publishers(self._subscription.topic_name)

    def take(self) -> list[Decision]:
        """The verdicts received so far (and forget them)."""
        with self._lock:
            decisions, self._decisions = self._decisions, []
        return decisions
