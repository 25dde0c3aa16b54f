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
    """

    def __init__(self, message: str, readable_bytes: int | None):
        self.readable_bytes = readable_bytes
        super().__init__(message)


class MessageTypeError(BagError, LookupError):
    """A message type name is malformed, or the type or its ``.msg`` file is not installed."""


class BagWriteError(BagError):
    """A :class:`BagWriter` was used wrongly (unknown topic, wrong message type, closed...)."""
