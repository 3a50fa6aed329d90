# The reference models (46)/(47) of the paper (docs/controllers.md), the one source of their parameters: the
# task's reference (the env's reward and tracking error) and every controller's reference model
# read them here.  kappa (reference_time_scale) and the form come from the scenario; a controller
# may override these for its own reference model: baselines.make("vsc", model, zeta_r=0.9).
zeta_r: 0.707
omega_nr: 2.828     # rad/tau (times kappa)
lambda_r: 2.0       # rad/tau (times kappa)
