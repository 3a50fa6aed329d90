# rl-zoo-style training config (agents.train). Residual SAC on top of VSC + stabilizer.
name: sac_position_residual
algo: sac
task: position
env_id: SliderCrankImpact-v1   # v1: current-rate and speed terms, integrated running costs (docs/env.md)
env_kwargs:                 # gymnasium.make("SliderCrankImpact-v0", **env_kwargs)
  task: position
  impact: random            # none | gmb | cfm | cfm_emc drawn per episode (train on every model)
  scenario: lab
  randomize: true           # train on randomized plants (mass/stiffness/restitution mismatch)
wrapper:
  residual: true            # ResidualWrapper: current = clip(base + scale * a)
  base: default             # baselines.default_for(task) = vsc_stabilizer
  scale: 2.0                # A per unit action
total_timesteps: 30000
policy: MlpPolicy
hyperparameters:
  learning_rate: 3.0e-4
  buffer_size: 100000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
eval:
  freq: 10000               # env steps between validation runs (seeds below 1,000,000)
  episodes: 2
checkpoint_freq: 10000
