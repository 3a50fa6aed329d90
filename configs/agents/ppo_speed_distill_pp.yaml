# ppo_speed_distill with the p_present bit observed, nothing else changed: the policy the shipped ppo_speed_switch
# agents act with when P is absent (agents/scenario_switch.py; docs/agents.md, "The scenario switch").
# Trained with: sc-gym sweep --configs configs/agents/ppo_speed_distill_pp.yaml --seeds 0 1 2 3 4, then composed with
# the ppo_speed_distill runs by python -m agents.training.ship --switch (docs/agents.md).
# The shipped policies were trained under the name ppo_speed_distill (the name sets only the run folder's name).
name: ppo_speed_distill_pp
algo: ppo
task: speed
env_id: SliderCrankImpact-v1
env_kwargs: {task: speed, impact: random, scenario: lab, randomize: true}   # every impact model, randomized plants
wrapper: {residual: true, base: lqr_speed, scale: 1.0}   # current = clip(base + scale [A] * action); 1.0 A covers 99.93 % of |u_mpc_speed - u_base| (2.5 A, the max, left a 0.056 A RMS fit error: the speed rippled past the 1 % success band)
distill: {expert: mpc_speed, rounds: 5, episodes: 12, epochs: 60, batch_size: 1024, learning_rate: 1.0e-3, beta: 0.5, input_noise: 0.3, hold_weight: 5.0}   # round r mixes in the expert by 0.5^r; input noise and the holding phase weighted 5x: see docs/agents.md
n_envs: 512                # 512 x 16 steps: the same 8192-step rollout in half the Python round trips
vectorization_mode: vector_entry_point
normalize_obs: true        # statistics of the distillation's first round, frozen during fine-tuning
observe_p_present: true    # 1.0 when the episode's impact model has P, 0.0 for none: the bit the MPC is told (sc_gym.env.wrappers.PPresentObservation)
total_timesteps: 500000
fine_tune: {value_warmup_rollouts: 8, value_warmup_epochs: 10}   # critic fitted on 8 rollouts of the start before any policy update
policy: MlpPolicy
hyperparameters:
  learning_rate: lin_1.0e-5   # small steps: the start is near the optimum
  n_steps: 16               # per sub-env: a rollout is 8192 env steps
  batch_size: 4096
  n_epochs: 4
  gamma: 0.998
  gae_lambda: 0.95
  target_kl: 0.01
  policy_kwargs: {net_arch: {pi: [128, 128], vf: [64, 64]}, log_std_init: -4.0}   # exploration std 0.018 x 1.0 A = 0.018 A; critic 64 x 64 (as the position config, for learn()'s speed)
eval: {freq: 50000, episodes: 32}   # 32 validation episodes (500 000-500 031): 8 ranked the DAgger rounds wrongly (docs/agents.md)
checkpoint_freq: 500000
policy_search: {generations: 30, episodes: 12, sigma: 5.0e-4}   # CMA-ES on the output layer after PPO, scored by the worst impact model (agents/training/policy_search.py, docs/agents.md)
