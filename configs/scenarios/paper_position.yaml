# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: paper_position
description: "The paper's position task at its own timing (kappa = 1) under the rig's 20 A limit"
task: position
theta0: 3.141592653589793
dtheta0: 0.0
theta_star: 6.283185307179586
reference_time_scale: 1.0
reference_form: printed
tau_end: 20.0
control_dt: 0.02
tau_switch: 10.0
impact: cfm
x_P0: 0.30
side: 1
integrator: rk4
hold: zoh
controller: vsc_stabilizer
