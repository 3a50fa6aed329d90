"""Benchmark: the cold first use of the env, ``gymnasium.make("SliderCrankImpact-v1")`` + ``reset`` +
one ``step`` in a fresh Python process with an empty numba cache (a fresh temporary
``NUMBA_CACHE_DIR`` for every run), so that every compiled function of the env core compiles.

Prints each run's wall time and CPU time (user + sys of the child process: less sensitive than the
wall time to other processes sharing the cores), the machine's load average before and after
(``os.getloadavg``), and the median wall time of the runs.

Target (issue 17): median of 3 <= 60 s on 2 cores.

Run: ``python bench/cold_start.py [--runs 3] [--env-id SliderCrankImpact-v1] [--src DIR]``
(``--src``: time the checkout at DIR instead of this one, e.g. an older commit's tree).
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FIRST_USE = ("import gymnasium as gym, sc_gym\n"
             "e = gym.make({env_id!r})\n"
             "e.reset(seed=0)\n"
             "e.step(e.action_space.sample())\n")


def cold_run(env_id: str, src: Path) -> tuple[float, float]:
    """(wall s, CPU s) of one first make + reset + step in a new process on an empty numba cache."""
    with tempfile.TemporaryDirectory(prefix="sc_gym-cold-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": os.pathsep.join(
            [str(src)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else []))}
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", FIRST_USE.format(env_id=env_id)], env=env, cwd=src, check=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main(argv=None) -> float:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--env-id", default="SliderCrankImpact-v1")
    p.add_argument("--src", type=Path, default=ROOT, help="the checkout to time (default: this one)")
    args = p.parse_args(argv)
    walls = []
    for r in range(args.runs):
        load0 = os.getloadavg()[0]
        wall, cpu = cold_run(args.env_id, args.src.resolve())
        walls.append(wall)
        print(f"run {r + 1}: wall {wall:6.1f} s  cpu {cpu:6.1f} s  load {load0:.2f} -> {os.getloadavg()[0]:.2f}",
              flush=True)
    med = statistics.median(walls)
    print(f"cold first make + reset + step of {args.env_id} (empty NUMBA_CACHE_DIR), median of {args.runs}: "
          f"{med:.1f} s on {os.cpu_count()} cores")
    return med


if __name__ == "__main__":
    main()
