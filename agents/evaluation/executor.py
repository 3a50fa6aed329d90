"""Where independent jobs run: a local process pool (the default), this process, or Ray tasks.

One function, :func:`run_jobs`, serves the evaluation suite (an episode a job,
:mod:`agents.evaluation.suite_run`) and the training sweep (a training run a job, :mod:`agents.training.sweep`).
Results come back to the calling process in completion order, through a callback, so a caller
can write each one as soon as it exists.  Ctrl-C stops every worker within seconds: pool workers
ignore SIGINT and the parent terminates them; Ray tasks are cancelled with ``force=True``.

Ray (``executor="ray"``) starts a local cluster with ``ray.init(num_cpus=workers)`` unless one is
running (``ray.init(address=...)`` before the call joins a cluster of many machines).
"""

from __future__ import annotations

import os
import signal
from typing import Callable, Optional, Sequence

from sc_gym.physics.params import ConfigError

__all__ = ["EXECUTORS", "run_jobs"]

#: the executors :func:`run_jobs` accepts
EXECUTORS = ("process", "ray")


def _quiet_worker() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the pool on Ctrl-C


def run_jobs(fn: Callable, jobs: Sequence, on_result: Callable, workers: int = 2, executor: str = "process",
             progress: Optional[Callable] = None) -> None:
    """Call ``fn(job)`` for every job, and ``on_result(result)`` in this process as each finishes.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers).
    jobs : sequence
        Picklable arguments, one per call.
    on_result : callable
        Called with each result, in completion order.
    workers : int
        Parallel workers; 1 runs the jobs in this process (with ``executor="process"``).
    executor : {"process", "ray"}
        A local ``multiprocessing`` pool, or Ray tasks.
    progress : callable, optional
        Called once per finished job.

    Raises
    ------
    ConfigError
        An unknown executor, a worker count below 1, or Ray asked for but not installed.
    KeyboardInterrupt
        After the workers are stopped.
    """
    if executor not in EXECUTORS:
        raise ConfigError(f"executor = {executor!r}: must be one of {list(EXECUTORS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"workers = {workers!r}: must be an integer >= 1")
    if not jobs:
        return
    tick = progress or (lambda: None)
    if executor == "ray":
        _run_ray(fn, jobs, on_result, workers, tick)
        return
    if workers == 1:
        for j in jobs:
            on_result(fn(j))
            tick()
        return
    import multiprocessing as mp

    pool = mp.get_context("spawn" if os.name == "nt" else "fork").Pool(min(workers, len(jobs)), initializer=_quiet_worker)
    try:
        for result in pool.imap_unordered(fn, jobs, chunksize=1):
            on_result(result)
            tick()
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _run_ray(fn, jobs, on_result, workers, tick) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("executor 'ray' needs Ray (pip install ray, in the rl extra); the default is a local "
                          "process pool") from None
    if not ray.is_initialized():
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    remote = ray.remote(fn)
    pending = [remote.remote(j) for j in jobs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            on_result(ray.get(done[0]))
            tick()
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
