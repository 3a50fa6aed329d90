"""``sc-gym sweep``: the command over :mod:`agents.training.sweep` (its options, ``run`` and ``main``).

Seed sweeps: train agent configs over many training seeds, in parallel.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional

from agents.agent import load_config
from agents.evaluation.executor import EXECUTORS
from agents.training.sweep import DESCRIPTION, sweep
from agents.training.train import check_seed
from sc_gym.apps.commands.parser import command_main, int_at_least, path_text
from sc_gym.apps.commands.train import check_run_folder

__all__ = ["add_arguments", "run", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``python -m agents.sweep``."""
    parser.add_argument("--configs", nargs="+", type=path_text, required=True, help="configs/agents/<file>.yaml ...")
    parser.add_argument("--seeds", nargs="+", type=int_at_least(0), default=[0, 1, 2, 3, 4])
    parser.add_argument("--out", type=path_text, default="runs", help="parent folder of the runs (default runs/)")
    parser.add_argument("--total-steps", type=int_at_least(1), default=None, help="override every config's total_timesteps")
    parser.add_argument("--workers", type=int_at_least(1), default=2, help="parallel runs (default 2)")
    parser.add_argument("--executor", choices=EXECUTORS, default=EXECUTORS[0])


def run(args: argparse.Namespace) -> int:
    """``python -m agents.sweep``: train the sweep; returns the exit code."""
    configs = [load_config(p) for p in args.configs]
    if args.total_steps is not None:
        configs = [{**c, "total_timesteps": int(args.total_steps)} for c in configs]
    for cfg in configs:  # every run's seed range, before any run starts
        for seed in args.seeds:
            check_seed(seed, cfg)
            check_run_folder(Path(args.out), f"{cfg['name']}_seed{seed}")
    sweep(configs, args.seeds, args.out, args.workers, args.executor,
          on_done=lambda f: print(f"finished {f}", flush=True))
    return 0


def main(argv: Optional[list] = None) -> int:
    """``python -m agents.sweep ...``: a bad argument exits with the usage and one error line."""
    return command_main("python -m agents.sweep", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
