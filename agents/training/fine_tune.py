"""Fine-tuning a distilled policy with PPO (docs/agents.md, "Distillation and fine-tuning").

A config with a ``distill`` section starts its PPO run from the distilled student
(:func:`agents.training.distill.distill`) instead of a fresh network:

* the training env's observation normalization is the distillation's, frozen (the student was
  fitted on it; running statistics would move its inputs);
* the value function is warmed up before the first policy update, on rollouts of the start
  policy (:func:`warm_up_value`): a fresh critic's advantages would otherwise push the actor
  off its start with noise;
* the distilled student, its normalizer and the labels live under ``<run>/distill/`` and are
  reused when the run is repeated (a resumed run does not label again).

The config's ``fine_tune`` section: ``value_warmup_rollouts`` (default 8) rollouts of
``n_steps x n_envs`` env steps, each followed by ``value_warmup_epochs`` (default 10) epochs of
value regression on Monte-Carlo returns (GAE with lambda = 1, bootstrapped at the rollout's end)
with Adam at ``value_warmup_lr`` (default 1e-3: a fine-tuning learning rate would barely move a
fresh critic).  Any PPO config may have the section (a residual's start is its base).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sc_gym.physics.params import ConfigError

__all__ = ["FINE_TUNE_DEFAULTS", "fine_tune_settings", "start_from_distilled", "warm_up_value"]

FINE_TUNE_DEFAULTS = {"value_warmup_rollouts": 8, "value_warmup_epochs": 10, "value_warmup_lr": 1e-3}


def fine_tune_settings(cfg: dict) -> dict:
    """The config's ``fine_tune`` section with its defaults (ConfigError naming a bad field)."""
    ft = dict(cfg.get("fine_tune") or {})
    unknown = sorted(set(ft) - set(FINE_TUNE_DEFAULTS))
    if unknown:
        raise ConfigError(f"config '{cfg.get('name')}': fine_tune field(s) {unknown} unknown; allowed: "
                          f"{sorted(FINE_TUNE_DEFAULTS)}")
    out = {**FINE_TUNE_DEFAULTS, **ft}
    for key, v in out.items():
        if key == "value_warmup_lr":
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ConfigError(f"config '{cfg.get('name')}': fine_tune.{key} = {v!r}: must be a number > 0")
        elif isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ConfigError(f"config '{cfg.get('name')}': fine_tune.{key} = {v!r}: must be a whole number >= 0")
    return out


def start_from_distilled(cfg: dict, model, env, seed: int, run: Path, workers: int = 1, log=print) -> None:
    """Make ``model`` (a fresh PPO of the config) the distilled student and freeze ``env``'s
    observation statistics (an SB3 ``VecNormalize``) to the distillation's.  Distils first unless
    ``<run>/distill/distilled.zip`` exists (from an earlier, interrupted run)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from agents.agent import ObsNormalizer
    from agents.training.distill import distill

    if not isinstance(env, VecNormalize) or not env.norm_obs:
        raise ConfigError(f"config '{cfg['name']}': a distilled start needs normalize_obs: true (the student is "
                          "fitted on normalized observations)")
    folder = Path(run) / "distill"
    done = folder / "distilled.zip"
    if done.is_file() and (folder / ObsNormalizer.FILE).is_file():
        student = PPO.load(str(done), device="cpu")
        model.policy.load_state_dict(student.policy.state_dict())
        norm = ObsNormalizer.load(folder)
        log(f"distill: reusing {done}")
    else:
        folder.mkdir(parents=True, exist_ok=True)
        norm = distill(cfg, model, seed, folder, workers=workers, log=log)
        model.save(str(done))
    env.obs_rms.mean = norm.mean.copy()
    env.obs_rms.var = norm.var.copy()
    env.clip_obs, env.epsilon = norm.clip, norm.eps
    env.training = False  # frozen: the student's inputs keep the distillation's scaling


def warm_up_value(model, rollouts: int, epochs: int, learning_rate: float = 1e-3) -> int:
    """Fit ``model``'s critic (an SB3 PPO) to the returns of ``rollouts`` rollouts of its current
    policy, ``epochs`` epochs each at Adam step ``learning_rate``, before any policy update; the
    actor is not changed (only the value loss is back-propagated).  Returns the env steps the warm-up took (not counted in the
    model's ``num_timesteps``)."""
    import torch
    import torch.nn.functional as F
    from stable_baselines3.common.callbacks import CallbackList

    if rollouts == 0:
        return 0
    actor = [p.detach().clone() for p in model.policy.action_net.parameters()]
    model._setup_learn(rollouts * model.n_steps * model.n_envs, callback=None, reset_num_timesteps=True)
    cb = CallbackList([])  # no callback: the rollouts always run to their end
    cb.init_callback(model)
    buffer = model.rollout_buffer
    lam = buffer.gae_lambda
    buffer.gae_lambda = 1.0  # Monte-Carlo returns: the fresh critic's values barely enter them
    opt = model.policy.optimizer
    lrs = [g["lr"] for g in opt.param_groups]
    for g in opt.param_groups:
        g["lr"] = float(learning_rate)
    steps = 0
    try:
        for _ in range(int(rollouts)):
            model.collect_rollouts(model.env, cb, buffer, n_rollout_steps=model.n_steps)
            steps += model.n_steps * model.n_envs
            for _ in range(int(epochs)):
                for batch in buffer.get(model.batch_size):
                    values = model.policy.predict_values(batch.observations).flatten()
                    loss = F.mse_loss(batch.returns, values)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    torch.nn.utils.clip_grad_norm_(model.policy.parameters(), model.max_grad_norm)
                    opt.step()
    finally:
        buffer.gae_lambda = lam
        for g, lr in zip(opt.param_groups, lrs):
            g["lr"] = lr
    for before, after in zip(actor, model.policy.action_net.parameters()):
        assert torch.equal(before, after.detach()), "the value warm-up changed the actor"
    return steps
