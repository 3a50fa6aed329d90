# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: lab_position
description: "Default env task: the paper's position task (pi -> 2 pi, P at half stroke) slowed to kappa = 0.1, 20 A limit"
task: position
theta0: 3.141592653589793
dtheta0: 0.0
theta_star: 6.283185307179586
reference_time_scale: 0.1
reference_form: printed
tau_end: 100.0
control_dt: 0.1
tau_switch: 60.0
impact: cfm
x_P0: 0.30
side: 1
# current_limit left out: the rig's rating (20 A)
integrator: rk4
hold: zoh
controller: vsc_stabilizer
