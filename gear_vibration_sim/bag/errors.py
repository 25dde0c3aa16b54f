"""Typed errors of the recording format.
"""


from __future__ import annotations

from gear_vibration_sim.errors import GearSimError


class BagError(GearSimError):
    """Base class of the recording errors."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The recording (or the directory to write it in) does not exist."""


class BagExistsError(BagError, FileExistsError):
    """The file to write exists and ``overwrite`` was not given."""


class BagFormatError(BagError, ValueError):
    """The file is not an MCAP file (empty, random bytes, no header)."""


class BagProfileError(BagFormatError):
    """The MCAP file's profile is not ``ros2``."""


class BagSchemaError(BagFormatError):
    """A channel is not a ROS 2 one: no schema, schema encoding not ``ros2msg``, or not CDR."""


class BagTruncatedError(BagFormatError):
    """The file ends early or is damaged (a recorder was killed, a copy was cut short).

    Parameters
    ----------
    message : str
        What is wrong and what to do.
    readable_bytes : int or None
        Bytes at the start of the file that hold complete, valid records, if known.
    recoverable_messages : int or None
        Messages a read in recovery mode would give (``None``: recovery would not help). The
        message then ends with the advice to read them, in the Python API's words
        (``recover=True``); :meth:`on_command_line` gives the command line's (``--recover``).
    """

    def __init__(self, message: str, readable_bytes: int | None,
                 recoverable_messages: int | None = None):
        self.readable_bytes = readable_bytes
        self.recoverable_messages = recoverable_messages
        self.reason = message
        super().__init__(message + self._advice("open it with recover=True"))

    def _advice(self, how: str) -> str:
        if self.recoverable_messages is None:
            return ""
        return f"; {how} to read the {self.recoverable_messages} messages before that point"

    def on_command_line(self) -> BagTruncatedError:
        """The same error advising the command line's ``--recover`` (no advice when recovery
        would not help)."""
        error = BagTruncatedError(self.reason, self.readable_bytes)
        error.recoverable_messages = self.recoverable_messages
        error.args = (self.reason + self._advice("run again with --recover"),)
        return error


class MessageTypeError(BagError, LookupError):
    """A message type name is malformed, or the type or its ``.msg`` file is not installed."""


class BagWriteError(BagError):
    """A :class:`BagWriter` was used wrongly (unknown topic, wrong message type, closed...)."""
