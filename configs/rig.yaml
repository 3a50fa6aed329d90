# sc-gym laboratory rig (docs/model.md). SI units throughout; each field's comment gives its unit.
# The paper's own parameters (its refs [7], [21], [22]) are not printed, so this documented rig is used.
crank_length: 0.06             # m, r: crank OA
rod_length: 0.30               # m, l: connecting rod AB, pinned at A and B
rod_width: 0.020               # m, spring-steel strip, bending in the plane of motion
rod_thickness: 0.0005          # m
rod_youngs_modulus: 200.0e+9   # Pa, E
rod_density: 7850.0            # kg/m^3  -> rho*A = 0.0785 kg/m, EI = 0.0416667 N m^2
slider_mass: 0.03              # kg, m_B: slider B at the rod's end
crank_inertia: 5.0e-5          # kg m^2, J: motor rotor + crank hub about O (rod and slider excluded)
torque_constant: 0.2           # N m/A, K_t: PMSM with ideal field-oriented current loop, torque = K_t I_q*
viscous_friction: 1.0e-5       # N m s/rad, B_m: on the crank
n_modes: 2                     # assumed modes of the rod (integer >= 0; 0 = rigid rod)
structural_damping: 0.0        # modal damping ratio zeta_s (dimensionless; paper: undamped)
current_limit: 20.0            # A, the drive's rating; used by the env's scenarios
gravity: 0.0                   # m/s^2, horizontal mechanism; > 0 adds gravity along -y
free_slider_mass: 0.05         # kg, m_P: the free slider P that B strikes
restitution: 0.6               # r_e = alpha (dimensionless, 0 < r_e <= 1)
max_penetration: 1.0e-4        # m, xi_m: CFM design penetration (eq. 13)
cfm_damping: exact             # CFM damping law: exact | lankarani_nikravesh | hunt_crossley
axial_stiffening: false        # add the rod's axial-force geometric stiffness (docs/fidelity.md); false = the paper's model
