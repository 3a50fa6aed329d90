# Residual PPO on top of VSC + stabilizer, trained on the native vector env (agents.train --algo ppo):
# 16 sub-envs stepped by one compiled call (n_envs > 1 -> agents.vec_env.Sb3VecEnv over
# gymnasium.make_vec(..., vectorization_mode="vector_entry_point") with ResidualVectorWrapper).
# n_steps is per sub-env (a rollout is n_steps x n_envs = 2048 env steps, as ppo_position.yaml's).
name: ppo_position_residual_vec
algo: ppo
task: position
env_id: SliderCrankImpact-v1   # v1: current-rate and speed terms, integrated running costs (SPEC §7)
env_kwargs: {task: position, impact: random, scenario: lab, randomize: true}
wrapper: {residual: true, base: default, scale: 2.0}
n_envs: 16
vectorization_mode: vector_entry_point
total_timesteps: 100000
policy: MlpPolicy
hyperparameters:
  learning_rate: 3.0e-4
  n_steps: 128
  batch_size: 128
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: {net_arch: [64, 64]}
eval: {freq: 20000, episodes: 2}
checkpoint_freq: 20000
