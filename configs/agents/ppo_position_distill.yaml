# MPC distilled into a residual PPO policy over lqr_reward (BC + DAgger), with a finer gap feature and the p_present bit, fine-tuned by PPO, then by CMA-ES on its output layer.
# Trained with: sc-gym sweep --configs configs/agents/ppo_position_distill.yaml --seeds 0 1 2 3 4  (docs/agents.md)
name: ppo_position_distill
algo: ppo
task: position
env_id: SliderCrankImpact-v1
env_kwargs: {task: position, impact: random, scenario: lab, randomize: true}   # every impact model, randomized plants
wrapper: {residual: true, base: lqr_reward, scale: 3.5}   # current = clip(base + scale [A] * action); 3.5 A covers max |u_mpc - u_base| (2.9 A)
distill: {expert: mpc, rounds: 5, episodes: 16, epochs: 60, batch_size: 256, learning_rate: 1.0e-3, input_noise: 0.3, hold_weight: 5.0}   # batch 256 (not 1024): held-out RMS error over the last 300 steps 0.053 A, not 0.082 A (seed 0); input noise and the holding phase weighted 5x: see docs/agents.md
n_envs: 512                # 512 x 16 steps: the same 8192-step rollout in half the Python round trips
vectorization_mode: vector_entry_point
normalize_obs: true        # statistics of the distillation's first round, frozen during fine-tuning
observe_p_present: true    # 1.0 when the episode's impact model has P, 0.0 for none: the bit the MPC is told (sc_gym.env.wrappers.PPresentObservation)
total_timesteps: 500000
fine_tune: {value_warmup_rollouts: 8, value_warmup_epochs: 10}   # critic fitted on 8 rollouts of the start before any policy update
policy: MlpPolicy
hyperparameters:
  learning_rate: lin_1.0e-5   # small steps: the start is near the optimum
  n_steps: 16               # per sub-env: a rollout is 8192 env steps
  batch_size: 4096
  n_epochs: 4
  gamma: 0.998
  gae_lambda: 0.95
  target_kl: 0.01
  policy_kwargs: {net_arch: {pi: [128, 128], vf: [64, 64]}, log_std_init: -4.0, features_extractor: fine_gap, features_extractor_kwargs: {scale: 0.003}}   # tanh(gap / 3 mm) added to the policy's input (agents/features.py, docs/agents.md); exploration std 0.018 x 3.5 A = 0.064 A; critic 64 x 64 (learn 28k env steps/s, not 18k, bench/train_speed.py)
eval: {freq: 50000, episodes: 32}   # 32 validation episodes (500 000-500 031): 8 ranked the DAgger rounds wrongly (docs/agents.md)
checkpoint_freq: 500000
policy_search: {generations: 30, episodes: 12, sigma: 5.0e-4, nominal: true}   # CMA-ES on the output layer after PPO, scored by the worst impact model and the rig, kept only if no costlier on the rig than the distilled start (agents/training/policy_search.py, docs/agents.md)
