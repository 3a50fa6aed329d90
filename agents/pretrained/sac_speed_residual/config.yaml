name: sac_speed_residual
algo: sac
task: speed
env_kwargs:
  task: speed
  impact: cfm
  scenario: lab
  randomize: true
wrapper:
  residual: true
  base: default
  scale: 2.0
total_timesteps: 30000
policy: MlpPolicy
hyperparameters:
  learning_rate: 0.0003
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch:
    - 64
    - 64
eval:
  freq: 10000
  episodes: 2
checkpoint_freq: 10000
seed: 0
