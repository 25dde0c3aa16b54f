"""Typed errors of the gear vibration simulator.

Every error about a user-supplied value names the parameter, the value and the allowed range, so
that a CLI, a YAML loader or a ROS parameter callback can hand the message straight to the user.
"""

from __future__ import annotations


class GearSimError(Exception):
    """Base class of every error raised on purpose by this project."""


class ParameterError(GearSimError, ValueError):
    """A parameter is outside its allowed range or of the wrong kind.

    Parameters
    ----------
    name : str
        Parameter name as the user spells it (YAML key, CLI flag or ROS parameter).
    value : object
        The offending value.
    allowed : str
        Human-readable description of the allowed values, e.g. ``"> 0"`` or ``"[0, 1.53e-3] m"``.
    """

    def __init__(self, name: str, value: object, allowed: str):
        self.name = name
        self.value = value
        self.allowed = allowed
        super().__init__(f"{name} = {value!r} is out of range: allowed {allowed}")


class ConfigFileError(GearSimError):
    """A configuration file cannot be read or has keys the model does not know."""
