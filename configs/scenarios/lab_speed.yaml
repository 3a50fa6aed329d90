# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: lab_speed
description: "Default env speed task: the paper's speed task slowed to kappa = 0.1 (theta'* = 0.1), 20 A limit"
task: speed
theta0: 0.0
dtheta0: 0.0
dtheta_star: 0.1
reference_time_scale: 0.1
reference_form: printed
tau_end: 100.0
control_dt: 0.1
tau_switch: 60.0
impact: cfm
x_P0: 0.30
side: -1
integrator: rk4
hold: zoh
controller: vsc_speed
