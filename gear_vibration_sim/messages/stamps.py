"""``builtin_interfaces/Time`` from the integer nanoseconds the project counts in."""

from __future__ import annotations

from builtin_interfaces.msg import Time

from gear_vibration_sim.units import NS_PER_S


def time_msg(stamp_ns: int) -> Time:
    """``builtin_interfaces/Time`` of a non-negative nanosecond count."""
    seconds, nanoseconds = divmod(stamp_ns, NS_PER_S)
    return Time(sec=seconds, nanosec=nanoseconds)
