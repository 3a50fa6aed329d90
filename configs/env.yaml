# SliderCrankImpact-v0 (docs/env.md): observation scales, reward, divergence and plant-randomization settings.
# Every unbounded observation feature x enters as tanh(x / scale); units as stated.
observation_scales:
  e: 0.05             # rad, tracking error (speed task: the angle error of eq. 44)
  de: 0.05            # rad/tau, its rate
  z_s: 0.5            # rad tau, integral of e
  dtheta: 0.5         # rad/tau, crank speed
  ref: 3.141592653589793   # rad (position: theta_rm - theta*) or rad/tau (speed: omega_rm - theta'*)
  dref: 0.5           # rad/tau (position: theta_rm') or rad/tau^2 (speed: omega_rm')
  ddref: 0.5          # rad/tau^2 (position: theta_rm''); unused by the speed task
  g: 0.003            # m, modal co-ordinates (1 % of l)
  dg: 0.01            # m/tau, modal rates
  gap: 0.05           # m, distance from B to P (positive: apart)
  closing_speed: 0.05 # m/tau, speed at which B approaches P
reward:
  e_scale: 0.05       # rad
  G_scale: 0.003      # m (1 % of l)
  w_e: 1.0
  w_G: 1.0
  w_u: 0.01
reward_v1:          # SliderCrankImpact-v1 only (docs/env.md): added terms, see sc_gym/reward.py
  w_du: 1.0           # weight of ((U_k - U_{k-1}) / current_limit)^2 per step
  w_v: 1.0            # speed task: weight of int ((theta' - omega_rm) / v_scale)^2 dtau
  v_scale_rel: 0.1    # v_scale = v_scale_rel * theta'* (rad/tau)
  v_max_rel: 10.0     # the speed error is capped at v_max_rel * theta'* (rad/tau): c_max stays finite
divergence:
  g_max_over_l: 0.5   # ||G|| > g_max = 0.5 l ends the episode
  e_max: 6.283185307179586  # rad, |e| > e_max ends the episode
success:
  position_tol: 0.01  # rad, |theta(tau_end) - theta*|
  speed_rel_tol: 0.01 # relative, |theta' - theta'*| <= tol * theta'* over the last 10 % of the episode
randomize:           # plant ranges drawn at reset with randomize=True (a scenario's randomize_ranges overrides)
  slider_mass: 0.20          # +-20 % of m_B (relative spread)
  free_slider_mass: 0.20     # +-20 % of m_P
  crank_inertia: 0.20        # +-20 % of J
  EI: 0.10                   # +-10 % of EI (via the Young modulus)
  restitution: [0.4, 0.8]    # absolute range of r_e
  x_P0: 0.01                 # +-0.01 m (absolute)
  theta0: 0.05               # +-0.05 rad (absolute)
