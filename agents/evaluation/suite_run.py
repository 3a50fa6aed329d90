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
from typing import Callable, List, Optional, Tuple

from agents.evaluation.executor import run_jobs
from agents.evaluation.metrics import episode_metrics
from agents.evaluation.report import CSV_COLUMNS
from agents.evaluation.rollout import rollout, vector_rollout
from sc_gym.physics.params import ConfigError

__all__ = ["row_key", "read_rows", "scan_rows", "RowLog", "SuiteRecord", "run_episodes", "write_atomic"]

_TEXT = ("task", "impact", "controller")
#: the columns that hold integers (a cell of another form is damage)
_INTS = ("randomized", "seed", "steps")
#: the columns that may be empty (no oracle solution for the cell)
_MAY_BE_EMPTY = ("optimality_gap",)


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


def _parse_row(fields: List[str]):
    """(row, None) for a complete, valid metrics.csv row, or (None, why) for a damaged one."""
    if len(fields) != len(CSV_COLUMNS):
        return None, f"{len(fields)} fields, not {len(CSV_COLUMNS)}"
    row = {}
    for k, v in zip(CSV_COLUMNS, fields):
        if k in _TEXT:
            if not v:
                return None, f"{k!r} is empty"
            row[k] = v
            continue
        if v == "" and k not in _MAY_BE_EMPTY:
            return None, f"{k!r} is empty"
        try:
            row[k] = int(v) if k in _INTS else _value(v)
        except ValueError:
            what = "an integer" if k in _INTS else "a number"
            return None, f"{k!r} = {v[:20]!r} is not {what}"
    if row["randomized"] not in (0, 1):
        return None, f"'randomized' = {row['randomized']}: must be 0 or 1"
    return row, None


def scan_rows(path: Path) -> Tuple[List[dict], List[Tuple[int, str]]]:
    """The complete, valid rows of a ``metrics.csv`` and the damaged ones it skipped.

    Returns
    -------
    rows : list of dict
        Numbers parsed back (ints stay ints, so a rewrite is byte-identical); an episode's first
        row only.
    dropped : list of (int, str)
        (line number, what is wrong) of every row left out: cut short (the file ends inside it,
        without its line end: a hard kill while it was written), a missing or extra field, an
        empty or non-numeric cell, a second row of the same episode; or every row when the header
        is not metrics.csv's.
    """
    if not path.is_file():
        return [], []
    # undecodable bytes and NULs become U+FFFD: they then fail the checks of their row only
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
    text = data.decode("utf-8", errors="replace").replace("\0", "\ufffd")
    lines = text.splitlines(keepends=True)
    cut_last = bool(text) and not text.endswith(("\n", "\r"))
    reader = csv.reader(lines)
    rows, dropped, seen = [], [], set()
    try:
        header = next(reader, None)
    except csv.Error:
        header = []
    if header is None:
        return [], []
    bad_header = header != CSV_COLUMNS
    while True:
        start = reader.line_num + 1
        try:
            fields = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:  # e.g. a quoted field that never closes
            dropped.append((start, f"not CSV ({exc})"))
            break
        if not fields:  # a blank line
            continue
        if bad_header:
            dropped.append((start, "the header is not metrics.csv's columns"))
            continue
        if cut_last and reader.line_num == len(lines):
            dropped.append((start, "cut short (the file ends inside it)"))
            continue
        row, why = _parse_row(fields)
        if row is None:
            dropped.append((start, why))
            continue
        key = row_key(row)
        if key in seen:
            dropped.append((start, "a second row of the same episode"))
            continue
        seen.add(key)
        rows.append(row)
    return rows, dropped


def read_rows(path: Path) -> List[dict]:
    """The complete, valid rows of a ``metrics.csv`` (:func:`scan_rows`; damaged rows are left
    out, never raised on)."""
    return scan_rows(path)[0]


def write_atomic(path: Path, write: Callable) -> bool:
    """``write(tmp_path)`` then rename over ``path``: a reader never sees half a file (a writer
    that writes nothing, e.g. a plot with nothing to draw, leaves ``path`` alone).  Returns
    whether ``path`` was written; a writer that raises leaves no temporary file."""
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    try:
        write(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if not tmp.exists():
        return False
    os.replace(tmp, path)
    return True


class RowLog:
    """``metrics.csv`` opened for appending: each row written and flushed at once.

    The file is replaced atomically by the header and ``keep`` (the rows a ``--resume`` kept), so
    an interruption at any moment leaves either the old file or the new one, never a truncated one.
    """

    def __init__(self, path: Path, keep: List[dict]):
        self.path = path

        def start(tmp):
            with open(tmp, "w", newline="", encoding="utf-8") as fh:
                writer = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, extrasaction="ignore")
                writer.writeheader()
                for r in keep:
                    writer.writerow(r)

        write_atomic(path, start)
        self.fh = open(path, "a", newline="", encoding="utf-8")
        self.writer = csv.DictWriter(self.fh, fieldnames=CSV_COLUMNS, extrasaction="ignore")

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
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"--resume: {path} is damaged (not JSON: {exc}); run without --resume to start "
                              "over") from None
        if not isinstance(old, dict):
            raise ConfigError(f"--resume: {path} is damaged (not a suite record); run without --resume to start over")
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
