# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: paper_speed
description: "The paper's speed task at its own timing (theta'* = 1) under the rig's 20 A limit"
task: speed
theta0: 0.0
dtheta0: 0.0
dtheta_star: 1.0
reference_time_scale: 1.0
reference_form: printed
tau_end: 20.0
control_dt: 0.02
tau_switch: 10.0
impact: cfm
x_P0: 0.30
side: -1
integrator: rk4
hold: zoh
controller: vsc_speed
