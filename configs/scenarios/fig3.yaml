# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: fig3
description: "Paper Fig. 3: free motion with theta'(0) = 1 and U = 0 (motion-induced vibration)"
task: free
theta0: 0.0
dtheta0: 1.0
tau_end: 20.0
control_dt: 0.02
impact: none
current_limit: null
integrator: reference
hold: continuous
controller: null
