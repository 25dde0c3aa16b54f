"""The statuses the monitor reads and writes on ``/diagnostics``."""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray

from gear_monitor.detection.baseline import OperatingPoint
from gear_vibration_sim.errors import ParameterError
from gear_vibration_sim.messages.diagnostics import diagnostic_name, status_values


def status_name(gearbox: str) -> str:
    """``DiagnosticStatus.name`` of the monitor of ``gearbox``."""
    return f"gear_monitor: {gearbox}"


def reported_operating_point(msg: DiagnosticArray, gearbox: str) -> OperatingPoint | None:
    """The operating point in the simulator's status for ``gearbox``, if ``msg`` holds one.

    The simulator's status is the one named
    :func:`gear_vibration_sim.messages.diagnostics.diagnostic_name` with ``hardware_id`` = the
    gearbox, with KeyValues ``speed_rpm`` and ``torque_Nm``; the monitor's own status (same
    ``hardware_id``) is not it.

    Raises
    ------
    ParameterError
        If the status has the keys but their values are not a valid operating point.
    """
    values = status_values(msg, diagnostic_name(gearbox), gearbox)
    if values is None or "speed_rpm" not in values or "torque_Nm" not in values:
        return None
    try:
        speed, torque = float(values["speed_rpm"]), float(values["torque_Nm"])
    except ValueError:
        raise ParameterError("speed_rpm/torque_Nm", (values["speed_rpm"], values["torque_Nm"]),
                             f"numbers in the status {diagnostic_name(gearbox)!r}") from None
    return OperatingPoint(speed, torque)
