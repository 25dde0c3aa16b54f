"""A block of a run's samples as the engine produces it: every channel, then the velocities.

Its own module, light to import: a writer of the blocks in another process
(:mod:`gear_vibration_sim.messages.writer_process`) needs the block but not the engine.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .channels import CHANNEL_INDEX, CHANNEL_NAMES, VELOCITY_NAMES


@dataclass(frozen=True, eq=False)
class SimulationBlock:
    """Samples ``start_index .. start_index + n - 1`` of a run.

    Attributes
    ----------
    start_index : int
        Index of the first sample since the start of the run.
    sample_rate : float
        Samples per second.
    columns : ndarray, shape (n, len(CHANNELS))
        The channels of ``channels.CHANNELS``, in that order.
    velocities : ndarray, shape (n, 6)
        Velocities in the order of ``VELOCITY_NAMES``.
    """

    start_index: int
    sample_rate: float
    columns: np.ndarray
    velocities: np.ndarray = field(repr=False)

    def __len__(self) -> int:
        return self.columns.shape[0]

    def column(self, name: str) -> np.ndarray:
        """One channel by name (``channels.CHANNEL_NAMES`` or ``VELOCITY_NAMES``)."""
        if name in CHANNEL_INDEX:
            return self.columns[:, CHANNEL_INDEX[name]]
        if name in VELOCITY_NAMES:
            return self.velocities[:, VELOCITY_NAMES.index(name)]
        raise KeyError(f"unknown channel {name!r}; known: {', '.join(CHANNEL_NAMES + VELOCITY_NAMES)}")

    @staticmethod
    def concatenate(parts: Sequence[SimulationBlock]) -> SimulationBlock:
        """One block of consecutive parts."""
        if len(parts) == 1:
            return parts[0]
        return SimulationBlock(parts[0].start_index, parts[0].sample_rate,
                               np.concatenate([p.columns for p in parts]),
                               np.concatenate([p.velocities for p in parts]))
