"""Seed sweeps: train agent configs over many training seeds, in parallel.

    sc-gym sweep --configs configs/agents/ppo_position.yaml --seeds 0 1 2 3 4
    python -m agents.sweep --configs configs/agents/*.yaml --seeds 0 1 2 3 4 --executor ray

Each (config, seed) is a job that runs :func:`agents.training.train.train` into ``<out>/<name>_seed<N>/``
(the folder layout :mod:`agents.evaluation.statistics` groups into a configuration).  Jobs run on
:func:`agents.evaluation.executor.run_jobs`: a local process pool by default, or Ray tasks (``--executor ray``;
``ray.init(address=...)`` beforehand joins a cluster).  Each worker uses one thread for torch and
one for the compiled env core, so ``--workers`` processes fill as many cores without contention.

A run whose folder already has ``model.zip`` is finished and skipped, so re-running an interrupted
sweep resumes it (a run cut short is trained again from its start: training is seeded, so the
result is the same): the run folders are the sweep's record.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import List, Sequence

from agents.evaluation.executor import run_jobs
from sc_gym.physics.params import ConfigError

__all__ = ["SweepJob", "sweep_jobs", "train_job", "sweep"]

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

    from agents.training.train import train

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
