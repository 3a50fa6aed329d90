"""Hyperparameter search with Optuna over an agent config (rl-baselines3-zoo style).

    python -m agents.tune --config configs/agents/sac_position.yaml --trials 20 --steps 20000
    python -m agents.tune ... --storage postgresql://user@host/db   # many machines, one study

Each trial trains the config (``agents.training.train.train``) with hyperparameters drawn from the
algorithm's search space below, for ``--steps`` env steps, and returns its best validation cost
(``agents.training.validation``: fixed validation seeds, the start included), which the study minimises.
The study lives in SQLite by default (``runs/tune/<config name>.db``; resumable: the same command
adds trials) and its summary (best parameters, every trial's value) is written as
``runs/tune/<config name>_study.md``.
"""

from __future__ import annotations

import copy
from pathlib import Path

from agents.training.train import train

__all__ = ["SPACES", "suggest", "objective", "study_summary"]

DESCRIPTION = __doc__.splitlines()[0]

#: search spaces per algorithm: name -> (kind, low, high) or (categorical, choices)
SPACES = {
    "sac": {"learning_rate": ("log", 1e-4, 1e-3), "batch_size": ("cat", [64, 128, 256]),
            "gamma": ("cat", [0.98, 0.99, 0.995]), "tau": ("log", 1e-3, 2e-2), "train_freq": ("cat", [1, 4]),
            "scale": ("cat", [1.0, 2.0, 4.0])},
    "td3": {"learning_rate": ("log", 1e-4, 1e-3), "batch_size": ("cat", [64, 128, 256]),
            "gamma": ("cat", [0.98, 0.99, 0.995]), "action_noise_std": ("log", 0.02, 0.3), "scale": ("cat", [1.0, 2.0, 4.0])},
    # PPO on the native vector env (n_steps per sub-env; 32 sub-envs in the shipped configs)
    "ppo": {"learning_rate": ("log", 1e-4, 1e-3), "n_steps": ("cat", [64, 128, 256]),
            "gamma": ("cat", [0.99, 0.995, 0.998, 0.999]), "target_kl": ("cat", [0.01, 0.02, 0.05]),
            "scale": ("cat", [1.0, 2.0, 4.0])},
}


def suggest(trial, cfg: dict) -> dict:
    """The config of one trial: hyperparameters (and the residual's scale, A per unit action)
    drawn from :data:`SPACES` of the config's algorithm."""
    cfg = copy.deepcopy(cfg)
    hp = cfg.setdefault("hyperparameters", {})
    for name, spec in SPACES[cfg["algo"]].items():
        if spec[0] == "log":
            value = trial.suggest_float(name, spec[1], spec[2], log=True)
        else:
            value = trial.suggest_categorical(name, spec[1])
        if name == "scale":
            if (cfg.get("wrapper") or {}).get("residual"):
                cfg["wrapper"]["scale"] = float(value)
        else:
            hp[name] = value
    return cfg


def objective(trial, cfg: dict, steps: int, out: Path, seed: int = 0) -> float:
    """Train one trial's config for ``steps`` env steps; its best validation cost."""
    import numpy as np

    from agents.training.validation import read_curve

    tcfg = suggest(trial, cfg)
    tcfg["total_timesteps"] = int(steps)
    tcfg["name"] = f"{cfg['name']}_trial{trial.number}"
    run = train(tcfg, seed, out, progress=False)
    return float(np.min(read_curve(run)[:, 1]))


def study_summary(study) -> str:
    """Markdown: the best trial's value and parameters, then every finished trial."""
    done = [t for t in study.trials if t.value is not None]
    lines = [f"# Optuna study `{study.study_name}`", "", f"{len(done)} finished trials (minimising the best "
             "validation cost).", ""]
    if done:
        b = study.best_trial
        lines += [f"Best: trial {b.number}, validation cost {b.value:.5g}", "",
                  "| parameter | value |", "|---|---|"] + [f"| {k} | {v} |" for k, v in sorted(b.params.items())]
        lines += ["", "| trial | validation cost | parameters |", "|---|---|---|"]
        lines += [f"| {t.number} | {t.value:.5g} | {t.params} |" for t in done]
    return "\n".join(lines) + "\n"
