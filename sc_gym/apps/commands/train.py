"""``sc-gym train``: the command over :mod:`agents.training.train` (its options, ``run`` and ``main``).

Train an SB3 agent on SliderCrankImpact-v0 from a YAML config (rl-baselines3-zoo style).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agents.agent import (
    ALGOS,
    load_config,
)
from agents.training.train import DESCRIPTION, check_seed, train
from sc_gym.apps.commands.parser import check_out_folder, command_main, int_at_least, path_text
from sc_gym.physics.params import ConfigError

__all__ = ["add_arguments", "check_run_folder", "run", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sc-gym train`` / ``python -m agents.train``."""
    parser.add_argument("--algo", choices=ALGOS, required=True)
    parser.add_argument("--config", type=path_text, required=True, help="configs/agents/<file>.yaml")
    parser.add_argument("--seed", type=int_at_least(0), default=0)
    parser.add_argument("--out", type=path_text, default="runs", help="parent folder of the run (default runs/)")
    parser.add_argument("--total-steps", type=int_at_least(1), default=None, help="override total_timesteps")
    residual = parser.add_mutually_exclusive_group()  # both at once: refused, not the last one winning
    residual.add_argument("--residual", dest="residual", action="store_true", default=None,
                          help="residual policy on top of the task's default controller (the config's default)")
    residual.add_argument("--no-residual", dest="residual", action="store_false", help="pure RL: the action is the current")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def resolve_config(args: argparse.Namespace) -> dict:
    """The config of ``args.config`` with the command line's overrides (steps, residual).

    Raises
    ------
    ConfigError
        A bad config, or ``--algo`` differs from the config's ``algo``.
    """
    cfg = load_config(args.config)
    if cfg["algo"] != args.algo:
        raise ConfigError(f"--algo {args.algo} but {args.config} configures {cfg['algo']!r} (its hyperparameters are "
                          f"{cfg['algo']}'s); pick the matching config, e.g. configs/agents/{args.algo}_{cfg['task']}.yaml")
    if args.total_steps is not None:
        cfg["total_timesteps"] = int(args.total_steps)
    if args.residual is not None:
        cfg["wrapper"] = {**(cfg.get("wrapper") or {}), "residual": bool(args.residual)}
        if not args.residual and not cfg["name"].endswith("_pure"):
            cfg["name"] = cfg["name"].replace("_residual", "") + "_pure"
    return cfg


def check_run_folder(out: Path, name: str) -> None:
    """``--out`` and its run folder ``<out>/<name>`` can be written (before the envs and the model are
    built, so a refused run costs nothing and writes nothing).

    Raises
    ------
    ConfigError
        ``--out`` is a file, under a file or not writable, or ``<out>/<name>`` is a file.
    """
    check_out_folder("--out", out, "the run folder <config name>_seed<N>/")
    if (out / name).exists() and not (out / name).is_dir():
        raise ConfigError(f"--out {out}: the run folder {out / name} is a file, not a folder")


def run(args: argparse.Namespace) -> int:
    """``sc-gym train``: train one agent; returns the exit code.

    Raises
    ------
    ConfigError
        A bad argument or config (:func:`resolve_config`, the seed range).
    """
    cfg = resolve_config(args)
    check_seed(args.seed, cfg)  # before torch, SB3 and the envs are loaded
    check_run_folder(Path(args.out), f"{cfg['name']}_seed{args.seed}")
    run_dir = train(cfg, args.seed, Path(args.out), progress=not args.no_progress)
    print(f"saved {run_dir / 'model.zip'}")
    return 0


def main(argv=None) -> int:
    """``python -m agents.train ...``: a bad argument exits with the usage and one error line."""
    return command_main("python -m agents.train", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
