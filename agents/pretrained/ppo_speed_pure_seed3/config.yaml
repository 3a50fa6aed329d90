name: ppo_speed_pure
algo: ppo
task: speed
env_id: SliderCrankImpact-v1
env_kwargs:
  task: speed
  impact: random
  scenario: lab
  randomize: true
wrapper:
  residual: false
  base: null
  scale: null
n_envs: 32
vectorization_mode: vector_entry_point
normalize_obs: true
total_timesteps: 400000
policy: MlpPolicy
hyperparameters:
  learning_rate: lin_3.0e-4
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.95
  target_kl: 0.02
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -1.0
eval:
  freq: 25000
  episodes: 8
checkpoint_freq: 500000
seed: 3
