"""Hyperparameter search with Optuna over an agent config (rl-baselines3-zoo style).

    python -m agents.tune --config configs/agents/sac_position.yaml --trials 20 --steps 20000
    python -m agents.tune ... --storage postgresql://user@host/db   # many machines, one study

Each trial trains the config (``agents.train.train``) with hyperparameters drawn from the
algorithm's search space below, for ``--steps`` env steps, and returns its best validation cost
(``agents.validation``: fixed validation seeds, the start included), which the study minimises.
The study lives in SQLite by default (``runs/tune/<config name>.db``; resumable: the same command
adds trials) and its summary (best parameters, every trial's value) is written as
``runs/tune/<config name>_study.md``.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

from .agent import load_config
from .command import command_main
from .train import train

__all__ = ["SPACES", "suggest", "objective", "study_summary", "add_arguments", "run", "main"]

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

    from .validation import read_curve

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


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--config", required=True, help="configs/agents/<file>.yaml")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--steps", type=int, default=20000, help="env steps per trial")
    ap.add_argument("--storage", default=None, help="Optuna storage URL (default sqlite:///runs/tune/<name>.db)")
    ap.add_argument("--out", type=Path, default=Path("runs/tune"))
    ap.add_argument("--seed", type=int, default=0, help="training seed of every trial and the sampler's seed")


def run(args: argparse.Namespace) -> int:
    import optuna

    cfg = load_config(args.config)
    args.out.mkdir(parents=True, exist_ok=True)
    storage = args.storage or f"sqlite:///{args.out / (cfg['name'] + '.db')}"
    study = optuna.create_study(study_name=cfg["name"], storage=storage, direction="minimize", load_if_exists=True,
                                sampler=optuna.samplers.TPESampler(seed=args.seed))
    study.optimize(lambda t: objective(t, cfg, args.steps, args.out, args.seed), n_trials=args.trials)
    path = args.out / f"{cfg['name']}_study.md"
    path.write_text(study_summary(study), encoding="utf-8")
    print(f"best validation cost {study.best_value:.5g}: {study.best_params} -> {path}")
    return 0


def main(argv=None) -> int:
    return command_main("python -m agents.tune", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
