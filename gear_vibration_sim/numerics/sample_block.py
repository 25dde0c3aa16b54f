"""A decoded sample block: a table of named channels with the acquisition time of its first row.

What a consumer of the block stream works with, whatever carried it (a ROS message, a
recording): :mod:`gear_vibration_sim.messages.block_msg` encodes and decodes it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.errors import GearSimError


class BlockFormatError(GearSimError, ValueError):
    """A PointCloud2 is not a sample table, or the data given cannot be made into one."""


@dataclass(frozen=True, eq=False)
class SampleBlock:
    """A decoded sample block.

    Parameters
    ----------
    channel_names : tuple of str
        Field names in column order (unit suffix included).
    samples : numpy.ndarray
        ``(n_samples, n_channels)`` float64 table. When decoded from a message it is a read-only
        view of the message's ``data`` (no copy), so it stays valid as long as the block lives.
    stamp_ns : int
        Acquisition time of the first sample, nanoseconds (``header.stamp``).
    frame_id : str
        Frame / gearbox name (``header.frame_id``).
    """

    channel_names: tuple[str, ...]
    samples: np.ndarray
    stamp_ns: int
    frame_id: str

    def __post_init__(self) -> None:
        if self.samples.ndim != 2 or self.samples.shape[1] != len(self.channel_names):
            raise BlockFormatError(
                f"samples of shape {self.samples.shape} do not match "
                f"{len(self.channel_names)} channel names")

    @property
    def n_samples(self) -> int:
        """Number of samples (rows)."""
        return self.samples.shape[0]

    def column(self, name: str) -> np.ndarray:
        """One channel's samples as a 1-D view.

        Parameters
        ----------
        name : str
            Channel (field) name, e.g. ``"mesh_force_N"``.

        Raises
        ------
        KeyError
            If the block has no such channel; the message lists the channels it has.
        """
        try:
            index = self.channel_names.index(name)
        except ValueError:
            raise KeyError(f"block has no channel {name!r}; it has: "
                           f"{', '.join(self.channel_names)}") from None
        return self.samples[:, index]
