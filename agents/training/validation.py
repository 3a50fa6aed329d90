"""Validation during training: the deterministic policy's mean episode cost on fixed validation
seeds (the same plants every time, below the evaluation range), once before training and every
``freq`` env steps; the best model so far is kept (``best_model.zip``, see :class:`BestValidation`
for "best"), so a run's model is its best validated checkpoint, never worse on validation than its
start (a zero-initialised residual agent starts as its base).  Costs go to ``validation/costs.csv`` (env steps, mean cost, per-seed costs),
the learning curve of the run.

SB3's ``EvalCallback`` resets its env from one RNG stream, so its evaluations meet different
plants each time and cannot rank checkpoints; this callback is the small replacement.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import numpy as np

from agents.evaluation.rollout import rollout, vector_rollout

__all__ = ["VALIDATION_SEED_OFFSET", "validation_seeds", "make_validation_env", "selection_key", "BestValidation",
           "episode_cost", "validation_episodes", "validation_costs", "new_curve", "validate_into_curve", "read_curve"]

VALIDATION_SEED_OFFSET = 500_000  # validation seeds: 500,000 + ..., below the evaluation range


def validation_seeds(cfg: dict) -> list:
    """A config's validation seeds: ``eval.episodes`` of them from :data:`VALIDATION_SEED_OFFSET`
    (default 2), the same plants for every run and every checkpoint."""
    return [VALIDATION_SEED_OFFSET + i for i in range(int((cfg.get("eval") or {}).get("episodes", 2)))]


def selection_key(mean: float, success: float) -> tuple:
    """The order in which validated models are kept (the lower key is better): success on every
    validation episode first (``success`` is the fraction of episodes that succeed), then the
    lower mean cost."""
    return (success != 1.0, mean)


def make_validation_env(cfg: dict, n_seeds: int):
    """The validation env: the config's native vector env of one sub-env per validation seed (all
    episodes at once, the same as on the single env), or its single env where the config has no
    vector face (a base without a compiled law)."""
    from agents.agent import make_env, make_native_vec_env

    venv = make_native_vec_env(cfg, n_seeds)
    return make_env(cfg) if venv is None else venv


def episode_cost(model, env, seed: int) -> float:
    """-return of one deterministic episode of ``model`` on the single env ``env`` from
    ``reset(seed=seed)`` (the evaluation's episode loop, :func:`agents.evaluation.rollout.rollout`)."""
    return validation_costs(model, env, [seed])[0]


def validation_episodes(model, env, seeds: Sequence[int], obs_filter=None) -> list:
    """Episodes of ``model``'s deterministic policy, one per seed: all at once on a native vector
    env of ``len(seeds)`` sub-envs (:func:`agents.evaluation.rollout.vector_rollout`, the same episodes as the
    single env's), or one by one on a single env.  ``obs_filter`` (e.g. an
    :class:`agents.agent.ObsNormalizer`) maps the env's observation to the policy's input."""
    f = obs_filter or (lambda obs: obs)
    policy = lambda obs: model.predict(f(obs), deterministic=True)[0]  # noqa: E731
    if hasattr(env, "num_envs"):
        return vector_rollout(env, policy, seeds)
    return [rollout(env, policy, int(s)) for s in seeds]


def validation_costs(model, env, seeds: Sequence[int], obs_filter=None) -> list:
    """The episode costs (-return) of :func:`validation_episodes`."""
    return [-ep.ret for ep in validation_episodes(model, env, seeds, obs_filter)]


def new_curve(folder: Path, seeds: Sequence[int]) -> None:
    """Start ``<folder>/validation/costs.csv``, the learning curve: its header (env steps, mean
    cost, success fraction, the cost of each seed)."""
    (Path(folder) / "validation").mkdir(parents=True, exist_ok=True)
    with open(Path(folder) / "validation" / "costs.csv", "w", newline="", encoding="utf-8") as fh:
        csv.writer(fh).writerow(["env_steps", "mean_cost", "success"] + [f"seed_{s}" for s in seeds])


def validate_into_curve(model, env, seeds: Sequence[int], obs_filter, folder: Path, env_steps: int) -> tuple:
    """Validate ``model`` (:func:`validation_episodes`) and append the row to the curve of
    :func:`new_curve` at ``env_steps``; returns the mean cost and the success fraction."""
    episodes = validation_episodes(model, env, seeds, obs_filter)
    costs = [-ep.ret for ep in episodes]
    mean, success = float(np.mean(costs)), float(np.mean([ep.success for ep in episodes]))
    with open(Path(folder) / "validation" / "costs.csv", "a", newline="", encoding="utf-8") as fh:
        csv.writer(fh).writerow([int(env_steps), repr(mean), repr(success)] + [repr(c) for c in costs])
    return mean, success


def read_curve(run: Path) -> np.ndarray:
    """A run's validation curve: rows (env steps, mean cost)."""
    with open(Path(run) / "validation" / "costs.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    return np.array([[float(r["env_steps"]), float(r["mean_cost"])] for r in rows]).reshape(-1, 2)


def _callback_base():
    from stable_baselines3.common.callbacks import BaseCallback

    return BaseCallback


class BestValidation(_callback_base()):
    """Validate before training and every ``freq`` env steps; keep the best model.

    The best model is the lowest mean validation cost among the checkpoints that meet the task's
    success criterion (docs/agents.md: final angle within tolerance, or the speed band over the last
    10 %) on every validation episode; until one does (e.g. pure RL at its start), the lowest cost
    of all.  A residual agent's start is its base, which succeeds, so a residual run never ships a
    model that fails on validation where its base does not.  ``validation/costs.csv`` has the
    success fraction of every validation.

    Parameters
    ----------
    env : gymnasium.Env or gymnasium.vector.VectorEnv
        The validation env (the training env's config): one env, or a native vector env of one
        sub-env per seed (all validation episodes at once).
    seeds : sequence of int
        Validation seeds (the same each time).
    freq : int
        Env steps between validations (all training envs together).
    folder : Path
        The run folder: writes ``best_model.zip`` and ``validation/costs.csv``.
    normalizer : callable, optional
        Returns the training env's current :class:`agents.agent.ObsNormalizer` (or None); the
        policy is validated on normalized observations and the best model's statistics are saved
        beside it (``best_obs_normalizer.npz``).
    """

    def __init__(self, env, seeds: Sequence[int], freq: int, folder: Path, normalizer=None):
        super().__init__(verbose=0)
        self.normalizer = normalizer or (lambda: None)
        self.env, self.seeds, self.freq, self.folder = env, [int(s) for s in seeds], int(freq), Path(folder)
        self.best = float("inf")
        self.best_succeeds = False  # the kept model met the success criterion on every episode
        self.last = -1

    def _on_training_start(self) -> None:
        new_curve(self.folder, self.seeds)
        self._validate()

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.freq:
            self._validate()
        return True

    def _validate(self) -> None:
        norm = self.normalizer()
        mean, success = validate_into_curve(self.model, self.env, self.seeds, norm, self.folder, self.num_timesteps)
        self.last = self.num_timesteps
        succeeds = success == 1.0
        if selection_key(mean, success) < selection_key(self.best, float(self.best_succeeds)):
            self.best, self.best_succeeds = mean, succeeds
            self.model.save(str(self.folder / "best_model.zip"))
            if norm is not None:
                norm.save(self.folder / f"best_{norm.FILE}")
