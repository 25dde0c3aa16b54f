"""The ground truth of a recording: the simulator's true state on ``<ns>/sim/truth``.

Each message states the crack (depth, angle, tooth), speed, torque, noise and seed in force from
its stamp on (see docs/ros_interface.md); a crack depth counts as the nearest of the grades of
Ren et al. (0.5, 1.0, 1.5, 2.0 mm).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message

from gear_monitor.errors import MonitorError
from gear_vibration_sim.bag.indexed import recorded_messages
from gear_vibration_sim.bag.reader import BagReader
from gear_vibration_sim.messages.topics import TRUTH_TOPIC
from gear_vibration_sim.units import NS_PER_S

#: Crack grades, mm: a depth counts as the nearest of them.
GRADES_MM = (0.5, 1.0, 1.5, 2.0)


class TruthError(MonitorError):
    """A recording has no ground truth to score against."""


def grade_mm(depth_mm: float) -> float:
    """The grade of a crack depth: 0 when healthy, else the nearest of :data:`GRADES_MM`."""
    if depth_mm <= 0.0:
        return 0.0
    return min(GRADES_MM, key=lambda grade: (abs(grade - depth_mm), grade))


@dataclass(frozen=True)
class TruthChange:
    """The state in force from ``time_s`` (stream time, s) on."""

    time_s: float
    values: dict[str, str]

    @property
    def depth_mm(self) -> float:
        return float(self.values["crack_depth_mm"])


def read_truth(path: str | os.PathLike) -> tuple[str, list[TruthChange]]:
    """The truth topic of a recording and its changes in time order (repeats dropped).

    Raises
    ------
    TruthError
        If the recording has no (single) ``.../sim/truth`` topic or it is empty.
    """
    with BagReader(path) as reader:
        topics = sorted(name for name in reader.topics if name.rstrip("/").endswith(TRUTH_TOPIC))
    if len(topics) != 1:
        raise TruthError(f"{path}: {'no' if not topics else 'several'} {TRUTH_TOPIC} topic"
                         f"{'' if not topics else 's (' + ', '.join(topics) + ')'}: record with "
                         f"gear-sim simulate --out, which writes the ground truth")
    changes: dict[int, TruthChange] = {}
    for _, payload in recorded_messages(path, topics):
        status = deserialize_message(payload, DiagnosticArray)
        stamp_ns = status.header.stamp.sec * NS_PER_S + status.header.stamp.nanosec
        changes[stamp_ns] = TruthChange(stamp_ns / NS_PER_S, {kv.key: kv.value for kv in status.status[0].values})
    if not changes:
        raise TruthError(f"{path}: {topics[0]} holds no messages")
    return topics[0], [changes[stamp] for stamp in sorted(changes)]
