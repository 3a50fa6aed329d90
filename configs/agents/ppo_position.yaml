# Residual PPO on top of VSC + stabilizer (agents.train --algo ppo).
name: ppo_position_residual
algo: ppo
task: position
env_id: SliderCrankImpact-v1   # v1: current-rate and speed terms, integrated running costs (SPEC §7)
env_kwargs: {task: position, impact: random, scenario: lab, randomize: true}
wrapper: {residual: true, base: default, scale: 2.0}
total_timesteps: 100000
policy: MlpPolicy
hyperparameters:
  learning_rate: 3.0e-4
  n_steps: 2048
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: {net_arch: [64, 64]}
eval: {freq: 20000, episodes: 2}
checkpoint_freq: 20000
