name: ppo_speed_lqr_residual
algo: ppo
task: speed
env_id: SliderCrankImpact-v1
env_kwargs:
  task: speed
  impact: random
  scenario: lab
  randomize: true
wrapper:
  residual: true
  base: lqr_speed
  scale: 2.5
n_envs: 256
vectorization_mode: vector_entry_point
normalize_obs: true
total_timesteps: 1000000
fine_tune:
  value_warmup_rollouts: 8
  value_warmup_epochs: 10
policy: MlpPolicy
hyperparameters:
  learning_rate: lin_1.0e-4
  n_steps: 32
  batch_size: 4096
  n_epochs: 4
  gamma: 0.998
  gae_lambda: 0.95
  target_kl: 0.02
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -4.0
eval:
  freq: 50000
  episodes: 8
checkpoint_freq: 1000000
seed: 2
