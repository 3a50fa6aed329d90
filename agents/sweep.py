"""Seed sweeps: train agent configs over many training seeds, in parallel.

    sc-gym sweep --configs configs/agents/ppo_position.yaml --seeds 0 1 2 3 4
    python -m agents.sweep --configs configs/agents/*.yaml --seeds 0 1 2 3 4 --executor ray

Each (config, seed) is a job that runs :func:`agents.train.train` into ``<out>/<name>_seed<N>/``
(the folder layout :mod:`agents.statistics` groups into a configuration).  Jobs run on
:func:`agents.executor.run_jobs`: a local process pool by default, or Ray tasks (``--executor ray``;
``ray.init(address=...)`` beforehand joins a cluster).  Each worker uses one thread for torch and
one for the compiled env core, so ``--workers`` processes fill as many cores without contention.

A run whose folder already has ``model.zip`` is finished and skipped, so re-running an interrupted
sweep resumes it (a run cut short is trained again from its start: training is seeded, so the
result is the same): the run folders are the sweep's record.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence

from sc_gym.params import ConfigError

from .agent import load_config
from .command import command_main
from .executor import EXECUTORS, run_jobs

__all__ = ["SweepJob", "sweep_jobs", "train_job", "sweep", "add_arguments", "run", "main"]

#: one line for ``--help`` and the command tree
DESCRIPTION = __doc__.splitlines()[0]


@dataclass(frozen=True)
class SweepJob:
    """One training run of a sweep: a resolved config, its seed and the parent folder."""

    cfg: dict
    seed: int
    out: str

    @property
    def folder(self) -> Path:
        """The run's folder, ``<out>/<name>_seed<seed>``."""
        return Path(self.out) / f"{self.cfg['name']}_seed{self.seed}"


def sweep_jobs(configs: Sequence[dict], seeds: Sequence[int], out) -> List[SweepJob]:
    """The jobs of a sweep, config-major; finished runs (``model.zip`` present) left out."""
    jobs = [SweepJob(cfg, int(s), str(out)) for cfg in configs for s in seeds]
    return [j for j in jobs if not (j.folder / "model.zip").exists()]


def train_job(job: SweepJob) -> str:
    """Worker: train one run with one torch and one core thread; returns its folder."""
    import numba

    from .train import train

    numba.set_num_threads(1)  # the env core's threads; the sweep's parallelism is its workers
    return str(train(job.cfg, job.seed, Path(job.out), progress=False))


def sweep(configs: Sequence[dict], seeds: Sequence[int], out="runs", workers: int = 2, executor: str = "process",
          on_done=None) -> List[Path]:
    """Train every config for every seed; returns the folders of the runs trained now.

    Raises
    ------
    ConfigError
        Duplicate seeds or config names, a bad executor or worker count.
    """
    seeds = [int(s) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds = {seeds}: each seed once")
    names = [c["name"] for c in configs]
    if len(set(names)) != len(names):
        raise ConfigError(f"config names {names}: two configs of one name would share run folders")
    done: List[Path] = []

    def finished(folder: str) -> None:
        done.append(Path(folder))
        if on_done is not None:
            on_done(Path(folder))

    run_jobs(train_job, sweep_jobs(configs, seeds, out), finished, workers, executor)
    return done


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``python -m agents.sweep``."""
    parser.add_argument("--configs", nargs="+", required=True, help="configs/agents/<file>.yaml ...")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--out", default="runs", help="parent folder of the runs (default runs/)")
    parser.add_argument("--total-steps", type=int, default=None, help="override every config's total_timesteps")
    parser.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    parser.add_argument("--executor", choices=EXECUTORS, default=EXECUTORS[0])


def run(args: argparse.Namespace) -> int:
    """``python -m agents.sweep``: train the sweep; returns the exit code."""
    configs = [load_config(p) for p in args.configs]
    if args.total_steps is not None:
        configs = [{**c, "total_timesteps": int(args.total_steps)} for c in configs]
    sweep(configs, args.seeds, args.out, args.workers, args.executor,
          on_done=lambda f: print(f"finished {f}", flush=True))
    return 0


def main(argv: Optional[list] = None) -> int:
    """``python -m agents.sweep ...``: a bad argument exits with the usage and one error line."""
    return command_main("python -m agents.sweep", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())
