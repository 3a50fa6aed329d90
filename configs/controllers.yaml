# Default gains of the classical baselines (baselines.make, docs/controllers.md).
# Times and frequencies in the paper's tau = omega_1 t (rad/tau), angles rad, currents A, g in m.
# Any field is overridable by keyword: baselines.make("vsc", model, scenario=sc, k=5.0).
# Each controller reads the sections listed for it in baselines/__init__.py (REGISTRY) and the
# reference model's parameters in configs/reference.yaml; a keyword in none of them is an error.

vsc:                # paper eq. (24)-(27), (44)-(45): the paper's gains
  zeta: 0.707
  omega_n: 3.0        # rad/tau
  k: 3.0              # rad/tau^2, reaching gain
  eps: 0.5            # boundary-layer width of sat(s/eps)

stabilizer:         # paper eq. (28)-(43)
  poles: paper        # "paper": -k/eps, -zeta omega_n (1 +- j), mode_pole_real +- j omega_i per mode
                      #  (= -6, -2.121 +- 2.121j, -1 +- j, -1 +- 4j on this rig); or a list of 2n+3
                      #  poles as numbers, strings like "-1+4j" or [re, im] pairs
  mode_pole_real: -1.0
  tau_switch: null    # tau_t; null = the scenario's tau_switch (the paper's 10 if it has none)

shaper:             # vsc_shaped: the task's reference theta_rm convolved with a ZV/ZVD shaper (baselines/shaping.py)
  shaper: zv          # zv | zvd (ZVD's longer spread costs more tracking than it saves: docs/controllers.md)
  shaper_modes: 1     # shape for modes 1..shaper_modes at the rig's pinned-pinned frequencies
  shaper_zeta: 0.0    # design damping ratio (the rod is undamped)
  shaper_lead: mean   # tau the command leads the causal shaped reference by: mean = the shaper's mean
                      #  delay sum A_i t_i (centred); 0 = causal (lags theta_rm by that delay); or a time in tau

pid:                # PID on theta (designed on the rigid-crank approximation, see baselines/pid.py)
  bandwidth: 0.5      # rad/tau, closed-loop poles -w, w(-zeta +- j sqrt(1-zeta^2))
  zeta: 0.707
  kp: null            # A/rad; null = from the design
  ki: null            # A/(rad tau)
  kd: null            # A tau/rad

pid_speed:          # PI on theta'
  bandwidth: 3.0      # rad/tau, closed-loop poles w(-zeta +- j sqrt(1-zeta^2))
  zeta: 0.707
  kp: null            # A tau/rad
  ki: null            # A/rad

lqr:                # LQR on the plant linearized at rest (baselines/lqr.py)
  weights: bryson     # bryson: Q = 1/x_max^2, R = 1/u_max^2 from the scales below; reward: Q, R from the v1
                      #  reward's terms (configs/env.yaml) with an input-rate state for w_du (z keeps 1/z_max^2).
                      #  The shipped agents over lqr were trained on bryson
  theta_max: 0.02     # rad
  g_max: 1.0e-3       # m
  dtheta_max: 0.2     # rad/tau
  dg_max: 1.0e-2      # m/tau
  z_max: 0.2          # rad tau (integral of the angle error)
  u_max: 1.0          # A
  schedule: true      # K(theta) from frozen-theta linearizations (the crank-rod coupling changes sign
                      #  along the stroke); false = one LQR designed at theta*
  grid_deg: 2.0       # spacing of the design grid, degrees
  design_damping: 0.01  # modal damping ratio of the design model (makes every frozen theta stabilizable)

lqr_speed:          # LQR along the constant-speed motion (baselines/lqr.py), states e, g, theta' - omega_rm, g'
  impact_feedforward: auto  # the current pulse that gives back the speed an impact takes, in the step B reaches P
                      #  (rigid GMB estimate from P's state); auto: on unless the scenario's (env's) impact is none
  weights: reward     # reward: Q, R from the v1 reward's terms (configs/env.yaml), previous current for w_du;
                      #  bryson: 1/x_max^2, 1/u_max^2 from the scales below
  e_max: 0.05         # rad, the angle error e = int (theta' - omega_rm) dtau (Bryson scale)
  g_max: 1.0e-3       # m
  dtheta_max: 0.01    # rad/tau, the speed error
  dg_max: 1.0e-2      # m/tau
  u_max: 1.0          # A
  schedule: true      # K(theta) from frozen-theta linearizations along the motion; false = one design at theta = 0
  grid_deg: 2.0       # spacing of the design grid, degrees
  design_damping: 0.01  # modal damping ratio of the design model

mpc:                # mpc and mpc_speed: nonlinear real-time-iteration MPC (baselines/mpc.py, needs the oracle extra)
  n_fine: 10          # number of shooting intervals of fine_dt at the horizon's start
  fine_dt: 0.1        # tau, their length (the first one is the env's control step)
  n_coarse: 10        # number of blocked intervals after them (one current each)
  coarse_dt: 1.0      # tau, their length
  fine_substep: 0.025 # tau, longest RK4 sub-step of the prediction in the fine intervals
  substep: 0.2        # tau, longest RK4 sub-step in the blocked intervals
  contact_penetration_m: 1.0e-4   # m, smallest design penetration of the prediction's CFM contact (the rig's)
  contact_resolution: 0.8         # largest contact frequency x RK4 sub-step (dimensionless): softens the law per interval
  contact_smoothing_rel: 0.02     # softplus width of the penetration, relative to each interval's design penetration
  contact_tracking_rate: 1.0      # 1/tau, rate at which the held onset speed follows the closing speed
  predict_contact: auto           # predict the contact with P; auto: unless the scenario's (the env's) impact is none
  grid_deg: 5.0       # degrees, spacing of the terminal cost's table P(theta)
  design_damping: 0.01  # modal damping ratio of the terminal cost's design model
  sqp_iterations: 1   # Gauss-Newton steps per control step (1 = real-time iteration)
  regularization: 1.0e-6  # Levenberg-Marquardt term of the QP's Hessian (cost per A^2)
