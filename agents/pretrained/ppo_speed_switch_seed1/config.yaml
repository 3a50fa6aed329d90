name: ppo_speed_switch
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
  scale: 1.0
distill:
  expert: mpc_speed
  rounds: 5
  episodes: 12
  epochs: 60
  batch_size: 1024
  learning_rate: 0.001
  beta: 0.5
  input_noise: 0.3
  hold_weight: 5.0
n_envs: 512
vectorization_mode: vector_entry_point
normalize_obs: true
observe_p_present: true
total_timesteps: 500000
fine_tune:
  value_warmup_rollouts: 8
  value_warmup_epochs: 10
policy: MlpPolicy
hyperparameters:
  learning_rate: lin_1.0e-5
  n_steps: 16
  batch_size: 4096
  n_epochs: 4
  gamma: 0.998
  gae_lambda: 0.95
  target_kl: 0.01
  policy_kwargs:
    net_arch:
      pi:
      - 128
      - 128
      vf:
      - 64
      - 64
    log_std_init: -4.0
eval:
  freq: 50000
  episodes: 32
checkpoint_freq: 500000
policy_search:
  generations: 30
  episodes: 12
  sigma: 0.0005
  validate_every: 5
  nominal: true
  reference: start
  parameters: output+bias
  impacts:
  - none
seed: 1
scenario_switch:
  p_present: p_present
