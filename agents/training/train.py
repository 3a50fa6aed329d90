"""Train an SB3 agent on SliderCrankImpact-v0 from a YAML config (rl-baselines3-zoo style).

    sc-gym train --algo sac --config configs/agents/sac_position.yaml --seed 0
    python -m agents.train --algo sac --config configs/agents/sac_position.yaml --no-residual

A config with ``n_envs: N > 1`` trains on N envs stepped together: ``gymnasium.make_vec`` with the
config's ``vectorization_mode`` (default ``vector_entry_point``, the env's batched face; ``sync`` or
``async`` for Gymnasium's vectorizers) behind ``agents.training.vec_env.Sb3VecEnv``; env i is seeded
``seed * n_envs + i``, so runs of different seeds never share an env seed (a sweep's runs are
independent).  ``eval.freq`` and ``checkpoint_freq`` stay in env steps (all envs together).
Validation runs all its seeds at once on the native vector env
(:func:`agents.training.validation.make_validation_env`).

Writes ``runs/<name>_seed<seed>/``: ``model.zip`` (the checkpoint with the best validation cost,
the untrained start included: :mod:`agents.training.validation`), ``final_model.zip``, with
``normalize_obs: true`` their observation statistics (``obs_normalizer.npz``,
``final_obs_normalizer.npz``), the resolved
``config.yaml`` (with seed, algo and the total steps), TensorBoard logs (``tb/``), checkpoints
(``checkpoints/``) and the validation curve (``validation/costs.csv``).  Training and validation use seeds below 1,000,000 (evaluation uses seeds from 1,000,000
up, see ``agents.evaluation.evaluate``).
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from agents.agent import (
    CLIP_OBS,
    VECTORIZATION_MODES,
    ObsNormalizer,
    algorithm_classes,
    make_env,
    make_vec_env,
)
from agents.training.residual import zero_init_actor
from agents.training.validation import VALIDATION_SEED_OFFSET, BestValidation, make_validation_env, validation_seeds
from sc_gym.physics.params import ConfigError

#: one line for ``--help`` and the command tree
__all__ = ["CLIP_OBS", "VALIDATION_SEED_OFFSET", "check_seed", "schedule", "build_model", "make_training_env",
           "obs_normalizer_of", "make_validation_env", "train"]

DESCRIPTION = __doc__.splitlines()[0]


def schedule(value, name: str = "learning_rate"):
    """A hyperparameter that may be annealed, as rl-baselines3-zoo writes it: a number (constant) or
    ``"lin_<v0>"``, linear from v0 at the start of training to 0 at its end (SB3 calls it with the
    remaining progress, 1 -> 0).

    Raises
    ------
    ConfigError
        Neither a positive number nor ``lin_<positive number>``.
    """
    if isinstance(value, str) and value.startswith("lin_"):
        try:
            v0 = float(value[4:])
        except ValueError:
            v0 = float("nan")
        if not v0 > 0:
            raise ConfigError(f"{name} = {value!r}: lin_<v0> needs a positive number v0, e.g. lin_3e-4")
        return lambda progress_remaining: progress_remaining * v0
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(f"{name} = {value!r}: must be a positive number or lin_<v0> (linear to 0)")
    return float(value)


def check_seed(seed: int, cfg: dict) -> None:
    """The training seed of a config: its envs' seeds ``seed * n_envs .. (seed + 1) * n_envs - 1``
    stay below the validation seeds; and the config's ``total_timesteps`` is a whole number >= 1.

    Raises
    ------
    ConfigError
        Naming the seed (or the steps) and the allowed range.
    """
    n_envs = int(cfg.get("n_envs", 1))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not (
            0 <= seed and (seed + 1) * n_envs <= VALIDATION_SEED_OFFSET):
        raise ConfigError(f"seed = {seed!r} with n_envs = {n_envs}: training env seeds (seed * n_envs .. (seed + 1) * "
                          f"n_envs - 1) must be in [0, {VALIDATION_SEED_OFFSET}), so seed in "
                          f"[0, {VALIDATION_SEED_OFFSET // n_envs - 1}]")
    steps = cfg.get("total_timesteps")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ConfigError(f"config '{cfg.get('name')}': total_timesteps = {steps!r}: must be a whole number >= 1 "
                          "(or --total-steps N)")


def _check_hyperparameters(cfg: dict, cls) -> None:
    """Every hyperparameter of the config is an argument of the algorithm's constructor."""
    import inspect

    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env", "seed", "tensorboard_log",
                                                                   "verbose", "device", "_init_setup_model"}
    if "action_noise" in accepted:  # off-policy algorithms: action_noise_std builds it (build_model)
        accepted.add("action_noise_std")
    unknown = sorted(set(cfg.get("hyperparameters") or {}) - accepted)
    if unknown:
        raise ConfigError(f"config '{cfg['name']}': hyperparameter(s) {unknown} are not {cls.__name__}'s; "
                          f"allowed: {sorted(accepted)}")


def build_model(cfg: dict, env, seed: int, tb_dir: Path):
    """The SB3 model of a config (hyperparameters passed through; TD3's action noise built).  A
    residual agent's actor output layer is zero-initialised (``wrapper.zero_init``, default true),
    so it starts as its base controller."""
    from stable_baselines3.common.noise import NormalActionNoise

    hp = copy.deepcopy(cfg.get("hyperparameters") or {})
    for key in ("learning_rate", "clip_range"):
        if key in hp:
            hp[key] = schedule(hp[key], key)
    noise_std = hp.pop("action_noise_std", None)
    if noise_std is not None:
        n = env.action_space.shape[0]
        hp["action_noise"] = NormalActionNoise(np.zeros(n), float(noise_std) * np.ones(n))
    cls = algorithm_classes()[cfg["algo"]]
    _check_hyperparameters(cfg, cls)
    if (hp.get("policy_kwargs") or {}).get("features_extractor"):  # a named extractor (agents.features)
        from agents.features import resolve_policy_kwargs
        from sc_gym.env.single import env_config

        single = make_env(cfg)
        names = single.unwrapped.observation_names
        single.close()
        hp["policy_kwargs"] = resolve_policy_kwargs(hp["policy_kwargs"], names, env_config()["observation_scales"],
                                                    f"config '{cfg['name']}'")
    model = cls(cfg.get("policy", "MlpPolicy"), env, seed=seed, tensorboard_log=str(tb_dir), verbose=0, device="cpu",
                **hp)
    wrapper = cfg.get("wrapper") or {}
    if wrapper.get("residual") and wrapper.get("zero_init", True):
        zero_init_actor(model)  # the untrained policy is the base controller (agents.training.residual)
    return model


def make_training_env(cfg: dict, seed: int):
    """The training env of a config: a Monitor-ed env, or for ``n_envs > 1`` the SB3 vector env with
    episode statistics of :func:`agents.training.vec_env.make_sb3_vec_env` over ``make_vec_env`` (env i
    seeded ``seed * n_envs + i``)."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    n_envs = int(cfg.get("n_envs", 1))
    norm_obs, norm_reward = bool(cfg.get("normalize_obs", False)), bool(cfg.get("normalize_reward", False))
    if n_envs == 1:
        env = Monitor(make_env(cfg))
        env.reset(seed=seed)
        env.action_space.seed(seed)
        if not (norm_obs or norm_reward):
            return env
        env = DummyVecEnv([lambda: env])
    else:
        from agents.training.vec_env import make_sb3_vec_env

        mode = cfg.get("vectorization_mode", VECTORIZATION_MODES[0])
        # VecMonitor(Sb3VecEnv(...)); nothing in training reads the env's info (validation and the
        # evaluation run their own envs), so SB3's per-env infos carry only what SB3 reads
        env = make_sb3_vec_env(make_vec_env(cfg, n_envs, mode), info_keys=())
        env.seed(seed * n_envs)  # env i: seed * n_envs + i, used at the first reset (model.learn)
        env.action_space.seed(seed)
    if norm_obs or norm_reward:
        # observations: running mean / std per feature (the env's tanh features of the holding phase
        # are ~1e-4 wide; unscaled, the policy cannot see them); rewards: divided by a running std of
        # the discounted return.  The observation statistics are saved with every model
        # (agents.agent.ObsNormalizer), rewards need none at inference.
        gamma = float((cfg.get("hyperparameters") or {}).get("gamma", 0.99))
        env = VecNormalize(env, norm_obs=norm_obs, norm_reward=norm_reward, clip_obs=CLIP_OBS, gamma=gamma)
    return env


def obs_normalizer_of(env) -> Optional[ObsNormalizer]:
    """The current observation statistics of a training env (None without normalize_obs)."""
    from stable_baselines3.common.vec_env import VecNormalize

    return ObsNormalizer.of(env) if isinstance(env, VecNormalize) and env.norm_obs else None


def _check_distill(cfg: dict) -> bool:
    """Whether the config starts from a distilled expert (a ``distill`` section), its sections
    checked (ConfigError before any run folder is made)."""
    from agents.training.distill import DistillSettings
    from agents.training.fine_tune import fine_tune_settings
    from agents.contact_gate import gate_settings
    from agents.training.policy_search import search_settings

    if cfg.get("fine_tune") and cfg["algo"] != "ppo":
        raise ConfigError(f"config '{cfg['name']}': fine_tune (the value warm-up) needs algo: ppo, not {cfg['algo']!r}")
    fine_tune_settings(cfg)
    search = search_settings(cfg)
    if cfg.get("scenario_switch") is not None:
        raise ConfigError(f"config '{cfg['name']}': scenario_switch is composed after training, of two trained agents "
                          "(python -m agents.training.ship --switch ABSENT PRESENT NAME); train each policy's config")
    if gate_settings(cfg) is not None and not (search or {}).get("gated"):
        raise ConfigError(f"config '{cfg['name']}': contact_gate is put in place by the gated policy search: "
                          "it needs policy_search with gated: true")
    if not cfg.get("distill"):
        return False
    if cfg["algo"] != "ppo":
        raise ConfigError(f"config '{cfg['name']}': distill needs algo: ppo (the student is PPO's policy), not "
                          f"{cfg['algo']!r}")
    if not (cfg.get("wrapper") or {}).get("residual") or not cfg.get("normalize_obs", False):
        raise ConfigError(f"config '{cfg['name']}': distill needs a residual wrapper and normalize_obs: true")
    DistillSettings.of(cfg)
    return True


def train(cfg: dict, seed: int, out_root: Path = Path("runs"), progress: bool = True) -> Path:
    """Train one agent; returns its run folder."""
    import shutil

    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback

    torch.set_num_threads(1)
    check_seed(seed, cfg)
    n_envs = int(cfg.get("n_envs", 1))
    run = Path(out_root) / f"{cfg['name']}_seed{seed}"
    cfg = {**cfg, "seed": int(seed)}
    ev = cfg.get("eval") or {}
    seeds = validation_seeds(cfg)  # one validation set for all runs
    # the envs and the model first: a config they refuse leaves no run folder behind
    env = make_training_env(cfg, seed)
    eval_env = None
    try:
        eval_env = make_validation_env(cfg, len(seeds))
        model = build_model(cfg, env, seed, run / "tb")
        distilled = _check_distill(cfg)
    except ConfigError:
        env.close()
        if eval_env is not None:
            eval_env.close()
        raise
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    if distilled:  # the start is the MPC's distilled student (agents.training.fine_tune)
        from agents.training.fine_tune import start_from_distilled

        start_from_distilled(cfg, model, env, seed, run)
    if distilled or cfg.get("fine_tune"):  # the critic warmed up on the start before any policy update
        from agents.training.fine_tune import fine_tune_settings, warm_up_value

        ft = fine_tune_settings(cfg)
        warm = warm_up_value(model, ft["value_warmup_rollouts"], ft["value_warmup_epochs"], ft["value_warmup_lr"])
        print(f"{run.name}: value warm-up on {warm} env steps of the start", flush=True)
    per_call = lambda steps: max(int(steps) // n_envs, 1)  # noqa: E731  callbacks count vector steps
    callbacks = [
        CheckpointCallback(save_freq=per_call(cfg.get("checkpoint_freq", 10000)), save_path=str(run / "checkpoints"),
                           name_prefix="model", save_vecnormalize=True),
        BestValidation(eval_env, seeds, int(ev.get("freq", 10000)), run, normalizer=lambda: obs_normalizer_of(env)),
    ]
    model.learn(total_timesteps=int(cfg["total_timesteps"]), callback=callbacks, progress_bar=progress)
    model.save(str(run / "final_model.zip"))
    shutil.copyfile(run / "best_model.zip", run / "model.zip")  # the run's model: its best validated checkpoint
    final_norm = obs_normalizer_of(env)
    if final_norm is not None:
        final_norm.save(run / f"final_{ObsNormalizer.FILE}")
        shutil.copyfile(run / f"best_{ObsNormalizer.FILE}", run / ObsNormalizer.FILE)
    env.close()
    eval_env.close()
    if cfg.get("policy_search") is not None:  # CMA-ES on the output layer, from the run's model
        from agents.training.policy_search import search_run

        res = search_run(run, log=lambda s: print(f"{run.name}: {s}", flush=True))
        print(f"{run.name}: policy search, validation {res['start']:.5f} -> {res['best']:.5f}", flush=True)
    return run
