# Residual PPO over lqr_reward (the v1 reward's LQR), its critic warmed up on the base before the first update.
# Trained with: sc-gym sweep --configs configs/agents/ppo_position_lqr_reward.yaml --seeds 0 1 2 3 4  (docs/agents.md)
name: ppo_position_lqr_reward_residual
algo: ppo
task: position
env_id: SliderCrankImpact-v1
env_kwargs: {task: position, impact: random, scenario: lab, randomize: true}   # every impact model, randomized plants
wrapper: {residual: true, base: lqr_reward, scale: 3.5}   # current = clip(base + scale [A] * action); 3.5 A covers max |u_mpc - u_base| (2.9 A)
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
  policy_kwargs: {net_arch: [64, 64], log_std_init: -4.0}   # exploration std 0.018 x 3.5 A = 0.064 A
eval: {freq: 50000, episodes: 8}
checkpoint_freq: 1000000
