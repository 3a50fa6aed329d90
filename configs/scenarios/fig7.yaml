# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: fig7
description: "Paper Fig. 7: speed VSC to theta'* = 2 with a GMB impact at half stroke"
task: speed
theta0: 0.0
dtheta0: 0.0
dtheta_star: 2.0
reference_time_scale: 1.0
reference_form: printed
tau_end: 20.0
control_dt: 0.02
impact: gmb
x_P0: 0.30
side: -1
current_limit: null
integrator: reference
hold: continuous
controller: vsc_speed
