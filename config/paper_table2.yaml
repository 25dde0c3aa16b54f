# Spur-gear pair of Ren, Wang, Shi & Wu, Machines 2022, 10, 664, Table 2.
# Units are SI (m, kg, Pa, N/m, N s/m) unless the key says otherwise (_deg = degrees).
# Values marked "not in the paper" are the project's choices; the README explains each.

module: 2.0e-3                 # m, Table 2 (2 mm)
pressure_angle_deg: 20.0       # deg, Table 2
face_width: 20.0e-3            # m, Table 2 (20 mm)
youngs_modulus: 2.0e11         # Pa, Table 2 (2e5 N/mm^2)
poisson_ratio: 0.3             # -, Table 2

addendum_coefficient: 1.0      # h_a*, -, not in the paper: ISO 53 basic rack
clearance_coefficient: 0.25    # c*, -, not in the paper: ISO 53 basic rack
cutter_tip_radius_coefficient: 0.37995  # R_rho / m, -, not in the paper: eq. (2) full-round tip, c* / (1 - sin 20 deg)

friction_coefficient: 0.03     # f, -, section 4.1
mesh_damping_ratio: 0.07       # xi, -, section 4.1 gives 0.03-0.1; 0.07 as in the issue
mesh_damping_law: constant     # c_m of eq. (30), not in the paper as a choice: constant (at the healthy mean TVMS) or proportional (to the TVMS); model/dynamics.py
friction_pairs: each           # which pairs carry the friction of eq. (28), not in the paper as a choice: each (its share f F_i) or dominant (the stiffest pair carries f F); model/dynamics.py
crack_zone: tip_level          # sections a crack weakens, not in the paper as a choice: tip_level (from the crack tip's level up to d_v) or literal (eqs. 19-20 for every x <= d_v); model/crack.py gives the reason

pinion:
  teeth: 25                    # Table 2
  mass: 0.31                   # kg, Table 2
  bore_radius: 9.0e-3          # m, not in the paper: shaft bore for the fillet-foundation term (h_f = r_f / r_int)
  support_stiffness_x: 6.7e8   # N/m, Table 2
  support_stiffness_y: 6.7e8   # N/m, Table 2
  support_damping_x: 1.8e3     # N s/m, Table 2
  support_damping_y: 1.8e3     # N s/m, Table 2
  inertia: null                # kg m^2, not in the paper: null = solid disc of the pitch radius

gear:
  teeth: 30                    # Table 2
  mass: 0.44                   # kg, Table 2
  bore_radius: 9.0e-3          # m, not in the paper (as for the pinion)
  support_stiffness_x: 6.7e8   # N/m, Table 2
  support_stiffness_y: 6.7e8   # N/m, Table 2
  support_damping_x: 1.8e3     # N s/m, Table 2
  support_damping_y: 1.8e3     # N s/m, Table 2
  inertia: null                # kg m^2, not in the paper: null = solid disc of the pitch radius
