# Residual PPO on top of VSC + stabilizer (the paper's controller), position task.
# Trained with: sc-gym sweep --configs configs/agents/ppo_position.yaml --seeds 0 1 2 3 4  (README "Agents and evaluation")
name: ppo_position_residual
algo: ppo
task: position
env_id: SliderCrankImpact-v1   # v1: current-rate and speed terms, integrated running costs (docs/env.md)
env_kwargs: {task: position, impact: random, scenario: lab, randomize: true}   # every impact model, randomized plants
wrapper: {residual: true, base: vsc_stabilizer, scale: 2.0}   # current = clip(base + scale [A] * action)
# 32 sub-envs of the native vector env (one compiled call per step); env i seeded seed * 32 + i
n_envs: 32
vectorization_mode: vector_entry_point
normalize_obs: true        # running mean/std per observation feature, saved with the model (agents.agent.ObsNormalizer)
total_timesteps: 800000
policy: MlpPolicy
hyperparameters:
  learning_rate: lin_3.0e-4   # linear to 0 over the run
  n_steps: 128              # per sub-env: a rollout is 4096 env steps (4 episodes)
  batch_size: 512
  n_epochs: 10
  gamma: 0.998              # horizon ~500 steps: damping pays over the rest of the episode
  gae_lambda: 0.95
  target_kl: 0.02            # stop an update's epochs early past this KL
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}   # initial exploration std 0.37 (x scale A)
eval: {freq: 25000, episodes: 8}   # validation seeds 500000..500007; model.zip = best validated checkpoint
checkpoint_freq: 500000
