"""``sc-gym tune``: the command over :mod:`agents.training.tune` (its options, ``run`` and ``main``).

Hyperparameter search with Optuna over an agent config (rl-baselines3-zoo style).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.agent import load_config
from agents.training.train import check_seed
from agents.training.tune import DESCRIPTION, objective, study_summary
from sc_gym.apps.commands.parser import check_out_folder, command_main, int_at_least, path_text
from sc_gym.physics.params import ConfigError

__all__ = ["add_arguments", "run", "main"]


def add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--config", type=path_text, required=True, help="configs/agents/<file>.yaml")
    ap.add_argument("--trials", type=int_at_least(1), default=10)
    ap.add_argument("--steps", type=int_at_least(1), default=20000, help="env steps per trial")
    ap.add_argument("--storage", default=None, help="Optuna storage URL (default sqlite:///runs/tune/<name>.db)")
    ap.add_argument("--out", type=path_text, default="runs/tune")
    ap.add_argument("--seed", type=int_at_least(0), default=0, help="training seed of every trial and the sampler's seed")


def check_storage(url: str) -> None:
    """An Optuna storage URL that SQLAlchemy can parse and has a driver for (and, for an SQLite
    file, whose folder exists), checked before the out folder is created.

    Raises
    ------
    ConfigError
        ``--storage URL: ...`` naming what is wrong.
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError

    try:
        parsed = make_url(url)
        dialect = parsed.get_dialect()
    except NoSuchModuleError:  # (a subclass of ArgumentError)
        raise ConfigError(f"--storage {url!r}: unknown database kind {parsed.drivername!r}") from None
    except ArgumentError:
        raise ConfigError(f"--storage {url!r}: not a database URL (e.g. sqlite:///runs/tune/study.db)") from None
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        raise ConfigError(f"--storage {url!r}: its database driver is not installed ({exc})") from None
    if parsed.get_backend_name() == "sqlite" and parsed.database not in (None, "", ":memory:"):
        try:
            path_text(parsed.database)
        except argparse.ArgumentTypeError as exc:
            raise ConfigError(f"--storage {url!r}: the SQLite file {exc}") from None
        folder = Path(parsed.database).parent
        if not folder.is_dir():
            raise ConfigError(f"--storage {url!r}: the SQLite file's folder {folder} is not a folder")
        if Path(parsed.database).is_dir():
            raise ConfigError(f"--storage {url!r}: the SQLite file {parsed.database} is a folder")


def run(args: argparse.Namespace) -> int:
    """``python -m agents.tune``: the study; returns the exit code.

    Raises
    ------
    ConfigError
        A bad config, seed, ``--out`` or ``--storage`` (all checked before anything is written).
    """
    import optuna

    cfg = load_config(args.config)
    check_seed(args.seed, cfg)  # every trial trains with it: its env seeds' range, before any output
    args.out = Path(args.out)
    check_out_folder("--out", args.out, "the trials' runs and the study")
    if args.storage is not None:
        check_storage(args.storage)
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


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
