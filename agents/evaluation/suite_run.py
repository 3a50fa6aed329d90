"""Running an evaluation suite so that a long one loses nothing (docs/agents.md).

* A job is one entry in one cell, all its seeds at once on the native vector env (an entry
  without a vector face, e.g. ``vsc_shaped``, runs them one by one on the single env); its rows
  are appended to ``metrics.csv`` and flushed as soon as it finishes (in completion order while
  the run lasts).
* ``--resume`` continues an interrupted run of the same suite (``suite.json`` in the folder says
  which) without redoing the episodes ``metrics.csv`` already holds (a job's rows are written
  together, so an interrupted job is run again whole).
* At the end ``metrics.csv`` is rewritten in the suite's order (so a finished run's file does not
  depend on the worker count or on interruptions) and the summary and plots are written, each
  atomically (a temporary file, then a rename).
* Ctrl-C stops the run and its worker processes within seconds (workers ignore SIGINT; the parent
  terminates them) and keeps every finished row.

Workers are :func:`agents.evaluation.executor.run_jobs`'s (a local process pool, this process, or Ray tasks);
a worker keeps the single envs it opened for the next job of the same entry and cell.
"""

from __future__ import annotations

import csv
import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Callable, List, Optional

from agents.evaluation.executor import run_jobs
from agents.evaluation.metrics import episode_metrics
from agents.evaluation.report import CSV_COLUMNS
from agents.evaluation.rollout import rollout, vector_rollout
from sc_gym.physics.params import ConfigError

__all__ = ["row_key", "read_rows", "RowLog", "SuiteRecord", "run_episodes", "write_atomic"]

_TEXT = ("task", "impact", "controller")


def row_key(row: dict) -> tuple:
    """An episode's identity in a suite: (task, impact, randomized, controller label, seed)."""
    return (row["task"], row["impact"], int(row["randomized"]), row["controller"], int(row["seed"]))


def _value(text: str):
    if text == "":  # an empty cell (no oracle solution for the optimality gap)
        return ""
    try:
        return int(text)
    except ValueError:
        return float(text)


def read_rows(path: Path) -> List[dict]:
    """The rows of a ``metrics.csv`` (numbers parsed back: ints stay ints, so a rewrite is
    byte-identical)."""
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        rows = []
        for r in csv.DictReader(fh):
            if None in r.values() or set(r) != set(CSV_COLUMNS):  # a row cut short by a hard kill
                continue
            rows.append({k: (v if k in _TEXT else _value(v)) for k, v in r.items()})
        return rows


def write_atomic(path: Path, write: Callable) -> None:
    """``write(tmp_path)`` then rename over ``path``: a reader never sees half a file (a writer
    that writes nothing, e.g. a plot with nothing to draw, leaves ``path`` alone)."""
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    write(tmp)
    if tmp.exists():
        os.replace(tmp, path)


class RowLog:
    """``metrics.csv`` opened for appending: each row written and flushed at once."""

    def __init__(self, path: Path, keep: List[dict]):
        self.path = path
        self.fh = open(path, "w", newline="", encoding="utf-8")
        self.writer = csv.DictWriter(self.fh, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        self.writer.writeheader()
        for r in keep:
            self.writer.writerow(r)
        self.fh.flush()

    def add(self, rows: List[dict]) -> None:
        for r in rows:
            self.writer.writerow(r)
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


class SuiteRecord:
    """``suite.json``: what a run evaluates (tasks, impacts, seeds, entries), so ``--resume``
    can refuse a different suite."""

    def __init__(self, **fields):
        self.fields = json.loads(json.dumps(fields))

    def check_resume(self, folder: Path) -> None:
        path = folder / "suite.json"
        if not path.is_file():
            raise ConfigError(f"--resume: {folder} has no suite.json (no run of sc-gym evaluate to resume there)")
        old = json.loads(path.read_text(encoding="utf-8"))
        if old != self.fields:
            diff = sorted(k for k in set(old) | set(self.fields) if old.get(k) != self.fields.get(k))
            raise ConfigError(f"--resume: {folder} holds another suite (differs in {diff}); resume with the same "
                              "arguments, or run without --resume to start over")

    def write(self, folder: Path) -> None:
        write_atomic(folder / "suite.json", lambda p: p.write_text(json.dumps(self.fields, indent=1), encoding="utf-8"))


# ---------------------------------------------------------------------------------------
# workers
# ---------------------------------------------------------------------------------------
@lru_cache(maxsize=8)
def _opened(entry, task: str, impact: str, randomized: bool, env_id: str):
    return entry.open(task, impact, randomized, env_id)


def job_episodes(job) -> list:
    """The episodes of a job (one per seed of ``job.seeds``): on the entry's native vector env, all
    seeds at once (:func:`agents.evaluation.rollout.vector_rollout`), or one by one on the single env for an
    entry without a vector face."""
    opened = job.entry.open_vector(job.task, job.impact, job.randomized, len(job.seeds), job.env_id)
    if opened is not None:
        venv, policy = opened
        try:
            return vector_rollout(venv, policy, job.seeds)
        finally:
            venv.close()
    env, policy = _opened(job.entry, job.task, job.impact, job.randomized, job.env_id)
    return [rollout(env, policy, seed) for seed in job.seeds]


def run_episode_job(job) -> List[dict]:
    """Worker: the episodes of one entry in one cell (``job.seeds``); their metrics rows.  One
    thread for the compiled core: the workers are the parallelism."""
    import numba

    numba.set_num_threads(1)
    return [{"task": job.task, "impact": job.impact, "randomized": int(job.randomized),
             "controller": job.entry.label, "kind": job.entry.kind, "seed": seed, **episode_metrics(ep)}
            for seed, ep in zip(job.seeds, job_episodes(job))]


def run_episodes(jobs: list, on_rows: Callable, workers: int = 2, executor: str = "process",
                 progress: Optional[Callable] = None) -> None:
    """Run the jobs, calling ``on_rows(rows)`` in this process as each finishes (completion
    order), on :func:`agents.evaluation.executor.run_jobs`.  KeyboardInterrupt terminates the workers and propagates."""
    run_jobs(run_episode_job, jobs, on_rows, workers, executor, progress)
