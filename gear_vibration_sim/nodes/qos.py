"""The rclpy profile of a recorded or declared QoS (``bag.qos.OfferedQos``)."""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

from gear_vibration_sim.bag.qos import OfferedQos


def rclpy_profile(qos: OfferedQos) -> QoSProfile:
    """The ``QoSProfile`` that offers ``qos`` on the graph."""
    return QoSProfile(
        history=HistoryPolicy[qos.history.upper()], depth=qos.depth,
        reliability=ReliabilityPolicy[qos.reliability.upper()],
        durability=DurabilityPolicy[qos.durability.upper()],
        deadline=Duration(nanoseconds=qos.deadline_ns), lifespan=Duration(nanoseconds=qos.lifespan_ns),
        liveliness=LivelinessPolicy[qos.liveliness.upper()],
        liveliness_lease_duration=Duration(nanoseconds=qos.liveliness_lease_duration_ns),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)
