# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: fig4
description: "Paper Fig. 4: speed VSC to theta'* = 1 from rest (flexible vs rigid design in sc_gym.apps.paper)"
task: speed
theta0: 0.0
dtheta0: 0.0
dtheta_star: 1.0
reference_time_scale: 1.0
reference_form: printed
tau_end: 20.0
control_dt: 0.02
impact: none
current_limit: null
integrator: reference
hold: continuous
controller: vsc_speed
