"""Typed errors of the crack monitor.

All subclass :class:`gear_vibration_sim.errors.GearSimError`, so one ``except GearSimError`` in a
node or CLI catches every deliberate error of the project. Invalid parameters raise the project's
:class:`gear_vibration_sim.errors.ParameterError` (name, value and allowed range).
"""

from __future__ import annotations

from gear_vibration_sim.errors import GearSimError


class MonitorError(GearSimError):
    """Base class of the errors raised on purpose by ``gear_monitor``."""


class SignalShapeError(MonitorError, ValueError):
    """Input arrays have the wrong dimension or inconsistent lengths (a caller bug, not a stream
    discontinuity: discontinuities are reported as events)."""


class BaselineFileError(MonitorError):
    """A baseline file is missing, unreadable, corrupted, or not a baseline of this format.

    Parameters
    ----------
    path : str
        The file.
    reason : str
        What is wrong with it.
    """

    def __init__(self, path: str, reason: str):
        self.path = path
        self.reason = reason
        super().__init__(f"baseline file {path}: {reason}")


class BaselineMismatchError(MonitorError, ValueError):
    """A baseline does not fit the detector configuration it is used with.

    Parameters
    ----------
    field : str
        The quantity that differs (e.g. ``"points_per_revolution"``).
    baseline_value, expected_value : object
        The baseline's value and the configuration's value.
    """

    def __init__(self, field: str, baseline_value: object, expected_value: object):
        self.field = field
        self.baseline_value = baseline_value
        self.expected_value = expected_value
        super().__init__(f"baseline {field} = {baseline_value!r} does not match the "
                         f"configuration's {expected_value!r}")
