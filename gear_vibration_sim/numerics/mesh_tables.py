"""The mesh as the compiled integrator evaluates it: tabulated pair stiffness and its lookups."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gear_vibration_sim.model.dynamics import DOF, GearDynamics
from gear_vibration_sim.model.stiffness import MeshStiffnessModel

from . import kernel

#: Contact-position samples of the pair-stiffness tables the integrator interpolates linearly.
#: With 2001 points over the ~9.6 mm path of contact the interpolation error is below 1e-7.
TABLE_POINTS = 2001


@dataclass(frozen=True, eq=False)
class MeshTables:
    """Everything the integrator needs to evaluate the mesh at a pinion angle.

    Attributes
    ----------
    positions : ndarray
        Uniform contact positions along the line of action, m, from the start to the end of
        contact.
    healthy, cracked : ndarray
        Stiffness of one tooth pair at ``positions`` (N/m), for a healthy pinion tooth and for
        the cracked one (equal when there is no crack).
    cracked_tooth : int
        Index of the cracked pinion tooth, -1 for none.
    """

    positions: np.ndarray
    healthy: np.ndarray
    cracked: np.ndarray
    cracked_tooth: int

    @classmethod
    def from_model(cls, model: MeshStiffnessModel) -> "MeshTables":
        positions = np.linspace(model.contact_start, model.contact_end, TABLE_POINTS)
        healthy = model.pair_stiffness(positions)
        if model.crack is None:
            return cls(positions, healthy, healthy, -1)
        return cls(positions, healthy, model.pair_stiffness(positions, cracked=True), model.crack.tooth)

    def state(self, dynamics: GearDynamics, angle: float) -> tuple[float, np.ndarray]:
        """TVMS and force-distribution vector ``u`` at pinion angle ``angle`` (for checks and the
        start-up state; the same compiled lookup as the integrator)."""
        u = np.empty(DOF)
        k = kernel.mesh_state(angle % (2 * math.pi), kernel.pack_geometry(dynamics), self.positions,
                              self.healthy, self.cracked, self.cracked_tooth, u)
        return k, u

    def phase_table(self, dynamics: GearDynamics) -> tuple[np.ndarray, np.ndarray]:
        """The mesh state on the integrator's grid of each segment between events
        (:func:`~gear_vibration_sim.numerics.kernel.phase_table`)."""
        return kernel.phase_table(kernel.pack_geometry(dynamics), dynamics.event_phases(),
                                  self.positions, self.healthy, self.cracked, self.cracked_tooth)
