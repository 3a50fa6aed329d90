# One run (docs/env.md). Angles rad, speeds rad/tau, times tau = omega_1 t, x_P0 m, current_limit A.
name: fig6
description: "Paper Fig. 6: free motion with theta'(0) = 2 striking P at half stroke (none / cfm / cfm_emc)"
task: free
theta0: 0.0
dtheta0: 2.0
tau_end: 20.0
control_dt: 0.02
impact: cfm
x_P0: 0.30
side: -1
current_limit: null
integrator: reference
hold: continuous
controller: null
