"""Six-degree-of-freedom lumped-parameter model of the gear pair (paper section 4.1, eqs. 26-30).

Coordinates ``q = [x_p, y_p, theta_p, x_g, y_g, theta_g]``: ``y`` along the line of action, ``x``
normal to it (the direction of the tooth friction), ``theta`` the torsional vibration of each
wheel, positive in its sense of rotation. The equations are written so that they derive from the
mesh potential ``k_m delta^2 / 2`` (energy-consistent signs); the extracted eqs. (26), (29) and
(30) contradict each other in signs and units, and we follow the standard form of the
literature they cite (Howard, Jia & Wang 2001; He, Gunda & Singh 2007; Chaari et al. 2009):

* Relative mesh displacement along the line of action (eq. 27)::

      delta = y_p - y_g + r_bp theta_p - r_bg theta_g = v . q,   v = [0, 1, r_bp, 0, -1, -r_bg]

  with the *base* radii: the mesh force acts along the line of action, tangent to the base circles,
  so its lever arm is the base radius (the extracted text says pitch radii).
* Mesh force (eq. 29): ``F = k_m(phi) delta + c_m d(delta)/dt``, with ``k_m`` the TVMS at the
  nominal pinion angle ``phi``.
* Mesh damping (eq. 30, dimensionally corrected): ``c_m = 2 xi sqrt(k_mean m_e)`` with the
  equivalent mass ``m_e = I_p I_g / (I_p r_bg^2 + I_g r_bp^2)``; ``k_mean`` is the healthy mean
  TVMS, so a crack does not change the damping. ``GearPair.mesh_damping_law = "proportional"``
  makes it follow the TVMS instead, ``c_m(phi) = 2 xi sqrt(k_mean m_e) k_m(phi) / k_mean``
  (stiffness-proportional damping, the paper's "proportional damping", equal to the constant one
  at the healthy mean). Eq. (30) with the TVMS under the root, ``2 xi sqrt(k_m(phi) m_e)``, lies
  between the two: to first order in ``k_m / k_mean - 1`` it is their average.
* Friction (eq. 28): each pair ``i`` in contact carries ``F_i = LSR_i F`` and a friction force
  ``f F_i`` normal to the line of action whose sign ``lambda_i = sign(s_i - s_pitch)`` flips at the
  pitch point (``s_i``: contact position along the line of action from the pinion's tangent
  point). On the pinion it acts with the arm ``s_i``, on the gear with ``L_T - s_i``; the sliding
  power ``f F_i lambda_i omega_p (s_i - s_pitch)`` is always dissipated. The paper's eq. (28),
  one friction force ``f F``, read as acting at the stiffest pair in contact (with its sign and
  arms) is the option ``GearPair.friction_pairs = "dominant"``; there the force moves between
  the pairs where their stiffnesses cross, an instant that is not an event of the integrator
  (it falls on its phase grid).

Together::

    M q'' + C_s q' + K_s q + F u(phi) = Q,     u = [f L, 1, r_bp + f L_p, -f L, -1, -(r_bg + f L_g)]

with ``L = sum lambda_i LSR_i``, ``L_p = sum lambda_i LSR_i s_i``, ``L_g = sum lambda_i LSR_i
(L_T - s_i)``, diagonal ``M, C_s, K_s`` (masses and inertias, bearings in x and y) and
``Q = [0, 0, T_p, 0, 0, -T_g]``, ``T_g = T_p r_bg / r_bp``. Without friction ``u = v`` and the
mesh terms are the symmetric ``k_m v v^T``.

Rigid rotation: ``phi_rb = [0, 0, 1/r_bp, 0, 0, 1/r_bg]`` does not strain the mesh
(``v . phi_rb = 0``) and is absent from ``K`` and ``C``, so the elastic motion does not depend on
it. The friction losses would make it drift; the integrator keeps every step's acceleration
M-orthogonal to it, which is the model of an ideal speed-governed drive holding the nominal speed.
The outputs ``theta_p``, ``theta_g`` are therefore vibration about the nominal rotation.
"""

from __future__ import annotations

import math

import numpy as np

from .stiffness import MeshStiffnessModel

DOF = 6
DOF_NAMES = ("pinion_x", "pinion_y", "pinion_theta", "gear_x", "gear_y", "gear_theta")

class GearDynamics:
    """Matrices and mesh geometry of the 6-DOF model for one gear pair.

    Parameters
    ----------
    model : MeshStiffnessModel
        Mesh stiffness of the pair (its crack, if any, sets the cracked tooth's table).
    """

    def __init__(self, model: MeshStiffnessModel):
        pair = model.pair
        self.stiffness_model = model
        self.pair = pair
        self.r_bp = model.pinion_profile.base_radius
        self.r_bg = model.gear_profile.base_radius
        self.inertia_p = pair.inertia(pair.pinion)
        self.inertia_g = pair.inertia(pair.gear)
        self.mass = np.array([pair.pinion.mass, pair.pinion.mass, self.inertia_p,
                              pair.gear.mass, pair.gear.mass, self.inertia_g])
        self.support_stiffness = np.array([pair.pinion.support_stiffness_x, pair.pinion.support_stiffness_y, 0.0,
                                           pair.gear.support_stiffness_x, pair.gear.support_stiffness_y, 0.0])
        self.support_damping = np.array([pair.pinion.support_damping_x, pair.pinion.support_damping_y, 0.0,
                                         pair.gear.support_damping_x, pair.gear.support_damping_y, 0.0])
        self.mesh_vector = np.array([0.0, 1.0, self.r_bp, 0.0, -1.0, -self.r_bg])
        self.rigid_mode = np.array([0.0, 0.0, 1.0 / self.r_bp, 0.0, 0.0, 1.0 / self.r_bg])
        self.equivalent_mass = self.inertia_p * self.inertia_g / (
            self.inertia_p * self.r_bg ** 2 + self.inertia_g * self.r_bp ** 2)
        healthy = model.healthy()
        self.mean_stiffness = float(healthy.revolution(100).stiffness.mean())
        damping = 2.0 * pair.mesh_damping_ratio * math.sqrt(self.mean_stiffness * self.equivalent_mass)
        # c_m = mesh_damping + mesh_damping_per_stiffness k_m: constant, or proportional to the TVMS
        # with the same value at its healthy mean.
        proportional = pair.mesh_damping_law == "proportional"
        self.mesh_damping = 0.0 if proportional else damping
        self.mesh_damping_per_stiffness = damping / self.mean_stiffness if proportional else 0.0
        self.friction = pair.friction_coefficient
        self.friction_on_dominant_pair = pair.friction_pairs == "dominant"
        self.pinion_teeth = pair.pinion.teeth
        self.mesh_period_angle = 2.0 * math.pi / pair.pinion.teeth
        self.contact_start = model.contact_start
        self.contact_end = model.contact_end
        self.pitch_point = model.pitch_point
        self.tangent_length = model.tangent_length
        self.slots = model.slots

    def event_phases(self) -> np.ndarray:
        """Phases within a mesh period (rad of pinion rotation, sorted, in ``[0, 2 pi / z)``) at
        which the mesh force is discontinuous: a pair enters (0), a pair leaves, a pair crosses
        the pitch point (friction reverses)."""
        step = self.mesh_period_angle
        leave = (self.contact_end - self.contact_start) / self.r_bp
        pitch = (self.pitch_point - self.contact_start) / self.r_bp
        phases = {0.0, math.fmod(leave, step), math.fmod(pitch, step)}
        return np.array(sorted(p for p in phases if 0.0 <= p < step))

    def gear_torque(self, pinion_torque: float) -> float:
        """Load torque of the gear that balances ``pinion_torque`` without friction, N m."""
        return pinion_torque * self.r_bg / self.r_bp

    def static_deflection(self, k: float, u: np.ndarray, pinion_torque: float) -> np.ndarray:
        """Static equilibrium ``q`` under the mesh state ``k`` (TVMS, N/m) and ``u`` (force
        distribution) of one pinion angle (the start-up state).

        Solves ``K q + M phi_rb alpha = Q`` with ``phi_rb^T M q = 0``: the friction torques that
        the ideal drive absorbs appear as the rigid-body acceleration ``alpha``, not as strain.
        """
        system = np.zeros((DOF + 1, DOF + 1))
        system[:DOF, :DOF] = np.diag(self.support_stiffness) + k * np.outer(u, self.mesh_vector)
        weight = self.mass * self.rigid_mode
        system[:DOF, DOF] = weight
        system[DOF, :DOF] = weight
        load = np.zeros(DOF + 1)
        load[2], load[5] = pinion_torque, -self.gear_torque(pinion_torque)
        return np.linalg.solve(system, load)[:DOF]
