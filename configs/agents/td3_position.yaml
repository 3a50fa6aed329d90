# Residual TD3 on top of VSC + stabilizer (agents.train --algo td3).
name: td3_position_residual
algo: td3
task: position
env_id: SliderCrankImpact-v1   # v1: current-rate and speed terms, integrated running costs (docs/env.md)
env_kwargs: {task: position, impact: random, scenario: lab, randomize: true}
wrapper: {residual: true, base: default, scale: 2.0}
total_timesteps: 30000
policy: MlpPolicy
hyperparameters:
  learning_rate: 1.0e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  action_noise_std: 0.1     # Gaussian exploration noise (agents.train builds NormalActionNoise)
  policy_kwargs: {net_arch: [64, 64]}
eval: {freq: 10000, episodes: 2}
checkpoint_freq: 10000
