"""Benchmark: this tree's env step against another revision's, timed in interleaved rounds.

The other revision (``--against REV``, default ``7fb4965``) is exported with ``git archive`` into a
temporary directory.  One worker process per tree (``PYTHONPATH`` = that tree, so its ``sc_gym``
is imported) builds the workloads of ``bench/env_speed.py`` and ``bench/vector_speed.py`` once
(compiling or loading its numba cache, about 60 s a tree when cold) and then times one figure
at a time when asked.  A round asks both workers for every figure in turn, the two trees
alternating which goes first; each figure is the best of ``--rounds`` rounds (as ``timeit``
takes the best of its repeats: a shared machine's speed drifts by up to 2-3x over minutes, so the
two trees are measured next to each other), and the table gives new/old per figure.  Beside it,
``paired`` is the median over rounds of new/old within a round, where the two timings of a figure
are back to back (a drift of the machine's speed slower than that cancels), and its interquartile
range; on this machine a run of a tree against itself gives paired medians of 0.96-1.05 per
figure, the best-of ratios 0.86-1.19.

The rounds are run in ``--processes`` blocks, each with a fresh pair of workers (their start
order alternating): one process can run 10-20 % slower than another of the same code for its
whole life on this 2-vCPU machine (measured: the same tree, best of 40 rounds, 44 k against
55 k steps/s in two processes 5 min apart), so the best of one process per tree compares the
processes as much as the code.

Figures:

* ``env raw`` / ``env residual`` / ``env python-base``: steps/s of ``gymnasium.make(ENV_ID)``
  (default wrappers) with seeded random actions, raw, under ``ResidualWrapper(base=
  "vsc_stabilizer")`` (compiled base law) and under ``ResidualWrapper(base="vsc_shaped")`` (the
  Python base, record mode), reset at each episode end (``bench/env_speed.py``);
* ``vec N=<n> raw|res t=<1|2>``: env-steps/s of the native vector face (``make_vec(...,
  vectorization_mode="vector_entry_point")``, zero action, envs staggered over the episode), raw
  and under ``ResidualVectorWrapper(base="vsc_stabilizer")``, on 1 and 2 numba threads
  (``bench/vector_speed.py``).

``--clock cpu`` times by each worker's CPU time instead of the wall clock: on a machine that
other jobs load, the time they hold the cores is then left out (a 2-thread figure counts both
threads' time, spinning included, so it reads as throughput per CPU second).

Run: ``python bench/compare_revisions.py [--against REV] [--rounds 7] [--processes 1] [--budget 0.3]
[--clock wall|cpu] [--only TEXT] [--out results/bench/compare_revisions.txt]``.
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import sys
import tarfile
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SIZES = (1, 16, 64, 256)
EPISODE_STEPS = 1000


# ------------------------------------------------------------------------------------------
# the worker: runs inside one tree
# ------------------------------------------------------------------------------------------
def _workloads():
    """name -> a function that times that figure once (per second figures), built and warmed."""
    import gymnasium as gym
    import numba
    import numpy as np

    import sc_gym
    from sc_gym.wrappers import ResidualVectorWrapper, ResidualWrapper

    budget = float(os.environ.get("SC_BENCH_BUDGET", "0.3"))
    # "cpu": this process's CPU time (time.process_time), not the wall clock: the time other
    # processes hold the cores is left out (on a loaded machine); a 2-thread figure then counts
    # both threads' time, spinning included
    clock = time.process_time if os.environ.get("SC_BENCH_CLOCK") == "cpu" else time.perf_counter
    out = {}

    def single(env, act, steps_min):
        env.reset(seed=0)

        def run():
            n, t0, c0 = 0, time.perf_counter(), clock()
            while time.perf_counter() - t0 < budget or n < steps_min:
                _, _, term, trunc, _ = env.step(act())
                n += 1
                if term or trunc:
                    env.reset()
            return n / (clock() - c0)

        run()  # warm-up (compiles or loads the cache)
        return run

    rng = np.random.default_rng(0)
    out["env raw"] = single(gym.make(sc_gym.ENV_ID), lambda: rng.uniform(-0.05, 0.05, 1).astype(np.float32), 50)
    out["env residual"] = single(ResidualWrapper(gym.make(sc_gym.ENV_ID), base="vsc_stabilizer"),
                                 lambda: rng.uniform(-0.5, 0.5, 1).astype(np.float32), 50)
    out["env python-base"] = single(ResidualWrapper(gym.make(sc_gym.ENV_ID), base="vsc_shaped"),
                                    lambda: rng.uniform(-0.5, 0.5, 1).astype(np.float32), 5)

    def vector(N, residual, threads):
        venv = gym.make_vec(sc_gym.ENV_ID, num_envs=N, vectorization_mode="vector_entry_point")
        if residual:
            venv = ResidualVectorWrapper(venv, base="vsc_stabilizer")
        a = np.zeros((N, 1), np.float32)
        venv.reset(seed=0)
        offsets = (np.arange(N) * EPISODE_STEPS) // N  # staggered over the episode (bench/vector_speed.py)
        for j in range(1, EPISODE_STEPS):
            mask = offsets == j
            if mask.any():
                venv.reset(options={"reset_mask": mask})
            venv.step(a)

        def run():
            numba.set_num_threads(threads)
            steps, t0, c0 = 0, time.perf_counter(), clock()
            while time.perf_counter() - t0 < budget or steps < 5:
                venv.step(a)
                steps += 1
            r = N * steps / (clock() - c0)
            numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
            return r

        return run

    for N in SIZES:
        for residual in (False, True):
            tag = "res" if residual else "raw"
            for threads in (1, 2):
                if threads > numba.config.NUMBA_NUM_THREADS:
                    continue
                out[f"vec N={N} {tag} t={threads}"] = vector(N, residual, threads)
    return out


def worker() -> int:
    """Line protocol on stdin/stdout: ``names`` -> the figure names (tab-separated), ``<name>`` ->
    one timing of it, ``quit``."""
    work = _workloads()
    print("ready", flush=True)
    for line in sys.stdin:
        cmd = line.strip()
        if cmd == "quit":
            break
        if cmd == "names":
            print("\t".join(work), flush=True)
        else:
            print(repr(work[cmd]()), flush=True)
    return 0


# ------------------------------------------------------------------------------------------
# the driver
# ------------------------------------------------------------------------------------------
class Tree:
    """A worker process running in ``path``."""

    def __init__(self, label: str, path: str, budget: float, clock: str = "wall"):
        env = dict(os.environ, PYTHONPATH=path, SC_BENCH_BUDGET=str(budget), SC_BENCH_CLOCK=clock)
        self.label = label
        self.proc = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--worker"], cwd=path, env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def ready(self) -> None:
        line = self.proc.stdout.readline().strip()
        if line != "ready":
            raise RuntimeError(f"{self.label} worker failed to start: {line!r}")

    def ask(self, cmd: str) -> str:
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"{self.label} worker died on {cmd!r}")
        return line.strip()

    def close(self) -> None:
        try:
            self.proc.stdin.write("quit\n")
            self.proc.stdin.close()
        except OSError:
            pass
        self.proc.wait(timeout=60)


def export(rev: str, into: str) -> str:
    """``git archive rev`` of this repository unpacked into ``into``; returns the tree's path."""
    data = subprocess.run(["git", "-C", ROOT, "archive", "--format=tar", rev], check=True, capture_output=True).stdout
    path = os.path.join(into, "tree")
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(path)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default="7fb4965", help="the old revision (git rev)")
    ap.add_argument("--old-tree", default=None, help="an exported old tree to reuse (its numba cache stays warm)")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--processes", type=int, default=1,
                    help="blocks of rounds, each with a fresh worker pair (a process's own speed averages out)")
    ap.add_argument("--budget", type=float, default=0.3, help="seconds of stepping per timing")
    ap.add_argument("--only", default=None, help="only figures whose name contains this (comma-separated: any of them)")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="time steps by the wall clock or by the worker's CPU time (robust to other load)")
    ap.add_argument("--out", default=None, help="append the table to this file")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker()
    tmp = None
    old_path = args.old_tree
    if old_path is None:
        tmp = tempfile.TemporaryDirectory(prefix="sc_gym_old_")
        old_path = export(args.against, tmp.name)
    head = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout
    dirty = subprocess.run(["git", "-C", ROOT, "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                           text=True).stdout.strip()
    new_label = head.strip() + ("+dirty" if dirty else "")
    t_start = time.time()
    best = {"old": {}, "new": {}}
    paired = {}  # name -> new/old of each round's back-to-back pair
    names = None
    blocks = max(1, min(args.processes, args.rounds))
    done = 0
    try:
        for blk in range(blocks):
            rounds = (args.rounds - done) // (blocks - blk)  # the rounds spread over the blocks
            done += rounds
            trees = [Tree("old", old_path, args.budget, args.clock), Tree("new", ROOT, args.budget, args.clock)]
            try:
                for t in (trees if blk % 2 == 0 else trees[::-1]):  # one at a time: compiles do not fight
                    t.ready()
                if names is None:
                    names = trees[1].ask("names").split("\t")
                    if args.only:
                        names = [n for n in names if any(part in n for part in args.only.split(","))]
                for r in range(rounds):
                    order = trees if r % 2 == 0 else trees[::-1]
                    for name in names:
                        got = {}
                        for t in order:
                            got[t.label] = v = float(t.ask(name))
                            best[t.label][name] = max(best[t.label].get(name, 0.0), v)
                        paired.setdefault(name, []).append(got["new"] / got["old"])
            finally:
                for t in trees:
                    t.close()
    finally:
        if tmp is not None:
            tmp.cleanup()
    load = os.getloadavg()
    lines = [f"# compare_revisions: new = {new_label} vs old = {args.against}; {args.rounds} interleaved rounds in "
             f"{blocks} worker pair(s), best of each, {args.budget:g} s a timing, {args.clock} clock; {time.strftime('%Y-%m-%d %H:%M')}, "
             f"{time.time() - t_start:.0f} s, load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}",
             f"{'figure':28s} {'old /s':>11s} {'new /s':>11s} {'new/old':>8s} {'paired':>8s} {'IQR':>13s}"]
    ratios, medians = [], []
    for name in names:
        o, n = best["old"][name], best["new"][name]
        q1, med, q3 = np.percentile(paired[name], [25, 50, 75])
        ratios.append(n / o)
        medians.append(med)
        lines.append(f"{name:28s} {o:11.0f} {n:11.0f} {n / o:8.3f} {med:8.3f}   {q1:.3f}-{q3:.3f}")
    lines.append(f"{'lowest new/old':28s} {'':11s} {'':11s} {min(ratios):8.3f} {min(medians):8.3f}")
    text = "\n".join(lines)
    print(text)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "a") as f:
            f.write(text + "\n\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
