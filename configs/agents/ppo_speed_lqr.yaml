# Residual PPO over lqr_speed (the sampled-data speed LQR), its critic warmed up on the base before the first update.
# Trained with: sc-gym sweep --configs configs/agents/ppo_speed_lqr.yaml --seeds 0 1 2 3 4  (docs/agents.md)
name: ppo_speed_lqr_residual
algo: ppo
task: speed
env_id: SliderCrankImpact-v1
env_kwargs: {task: speed, impact: random, scenario: lab, randomize: true}   # every impact model, randomized plants
wrapper: {residual: true, base: lqr_speed, scale: 2.5}   # current = clip(base + scale [A] * action); 2.5 A covers max |u_mpc_speed - u_base| (2.0 A)
n_envs: 256
vectorization_mode: vector_entry_point
normalize_obs: true
total_timesteps: 1000000
fine_tune: {value_warmup_rollouts: 8, value_warmup_epochs: 10}   # critic fitted on 8 rollouts of the base before any policy update
policy: MlpPolicy
hyperparameters:
  learning_rate: lin_1.0e-4
  n_steps: 32               # per sub-env: a rollout is 8192 env steps
  batch_size: 4096
  n_epochs: 4
  gamma: 0.998
  gae_lambda: 0.95
  target_kl: 0.02
  policy_kwargs: {net_arch: [64, 64], log_std_init: -4.0}   # exploration std 0.018 x 2.5 A = 0.046 A
eval: {freq: 50000, episodes: 8}
checkpoint_freq: 1000000
