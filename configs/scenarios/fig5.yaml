# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: fig5
description: "Paper Fig. 5: position VSC pi -> 2 pi with / without the stabilizer (switch at tau_t = 10)"
task: position
theta0: 3.141592653589793
dtheta0: 0.0
theta_star: 6.283185307179586
reference_time_scale: 1.0
reference_form: printed
tau_end: 40.0
control_dt: 0.02
tau_switch: 10.0
impact: none
current_limit: null
integrator: reference
hold: continuous
controller: vsc_stabilizer
