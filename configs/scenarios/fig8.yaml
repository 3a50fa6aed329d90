# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: fig8
description: "Paper Fig. 8: position VSC + stabilizer pi -> 2 pi with a GMB impact at half stroke"
task: position
theta0: 3.141592653589793
dtheta0: 0.0
theta_star: 6.283185307179586
reference_time_scale: 1.0
reference_form: printed
tau_end: 40.0
control_dt: 0.02
tau_switch: 10.0
impact: gmb
x_P0: 0.30
side: 1
current_limit: null
integrator: reference
hold: continuous
controller: vsc_stabilizer
