"""Running an evaluation suite so that a long one loses nothing (SPEC §8).

* Every episode is a job of its own; its row is appended to ``metrics.csv`` and flushed as soon as
  it finishes (in completion order while the run lasts).
* ``--resume`` continues an interrupted run of the same suite (``suite.json`` in the folder says
  which) without redoing the episodes ``metrics.csv`` already holds.
* At the end ``metrics.csv`` is rewritten in the suite's order (so a finished run's file does not
  depend on the worker count or on interruptions) and the summary and plots are written, each
  atomically (a temporary file, then a rename).
* Ctrl-C stops the run and its worker processes within seconds (workers ignore SIGINT; the parent
  terminates them) and keeps every finished row.

Workers are a local ``multiprocessing`` pool (or this process for one worker, or Ray tasks);
each keeps the envs it opened for the next episode of the same entry and cell.
"""

from __future__ import annotations

import csv
import json
import os
import signal
from functools import lru_cache
from pathlib import Path
from typing import Callable, List, Optional

from sc_gym.params import ConfigError

from .metrics import episode_metrics
from .report import CSV_COLUMNS
from .rollout import rollout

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
def _opened(entry, task: str, impact: str, randomized: bool):
    return entry.open(task, impact, randomized)


def run_episode_job(job) -> List[dict]:
    """Worker: one episode (``job.seeds`` holds one seed); its metrics row."""
    env, policy = _opened(job.entry, job.task, job.impact, job.randomized)
    rows = []
    for seed in job.seeds:
        m = episode_metrics(rollout(env, policy, seed))
        rows.append({"task": job.task, "impact": job.impact, "randomized": int(job.randomized),
                     "controller": job.entry.label, "kind": job.entry.kind, "seed": seed, **m})
    return rows


def _quiet_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the pool on Ctrl-C


def run_episodes(jobs: list, on_rows: Callable, workers: int = 2, executor: str = "process",
                 progress: Optional[Callable] = None) -> None:
    """Run the jobs, calling ``on_rows(rows)`` in this process as each finishes (completion
    order).  KeyboardInterrupt terminates the workers and propagates."""
    if not jobs:
        return
    tick = progress or (lambda: None)
    if executor == "ray":
        _run_ray(jobs, on_rows, workers, tick)
        return
    if workers <= 1:
        for j in jobs:
            on_rows(run_episode_job(j))
            tick()
        return
    import multiprocessing as mp

    pool = mp.get_context("spawn" if os.name == "nt" else "fork").Pool(workers, initializer=_quiet_worker)
    try:
        for rows in pool.imap_unordered(run_episode_job, jobs, chunksize=1):
            on_rows(rows)
            tick()
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _run_ray(jobs, on_rows, workers, tick) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor ray needs Ray (pip install ray); the default is a local process pool") from None
    ray.init(num_cpus=workers, ignore_reinit_error=True, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(run_episode_job)
    pending = [remote.remote(j) for j in jobs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            on_rows(ray.get(done[0]))
            tick()
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
