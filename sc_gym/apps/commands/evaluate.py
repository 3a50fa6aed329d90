"""``sc-gym evaluate``: the command over :mod:`agents.evaluation.evaluate` (its options, ``run`` and ``main``).

The evaluation harness: every classical controller and every trained agent over one suite.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional

import sc_gym
from agents.agent import check_agent, env_id_of, shipped_agents
from agents.evaluation.evaluate import (
    DESCRIPTION,
    Job,
    add_optimality_gaps,
    episode_histories,
    progress_bar,
    skipped_controllers,
    suite_entries,
    suite_jobs,
)
from agents.evaluation.executor import EXECUTORS
from agents.evaluation.report import agents_ladder_section, ladder_section, optimality_section, start_section, plot_costs, plot_episodes, summarize, write_csv
from agents.evaluation.rollout import IMPACTS, TASKS, EvalEntry
from agents.evaluation.statistics import agent_bases, plot_profiles, rliable_section
from agents.evaluation.suite_run import RowLog, SuiteRecord, row_key, run_episodes, scan_rows, write_atomic
from agents.training.curves import plot_learning_curves
from sc_gym.env.sizes import available_memory, format_bytes, format_seconds
from sc_gym.apps.commands.parser import check_out_folder, command_main, path_text
from sc_gym.physics.params import ConfigError

__all__ = ["add_arguments", "run", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sc-gym evaluate``."""
    parser.add_argument("--quick", action="store_true", help="3 seeds and the shipped agents (minutes)")
    parser.add_argument("--out", type=path_text, default=None, help="output folder (default results/eval or results/eval_quick)")
    parser.add_argument("--seeds", type=int, default=None, help="randomized seeds per cell (default 10, quick 3)")
    parser.add_argument("--agents", nargs="*", type=path_text, default=None,
                        help="agent folders (runs/<name> or agents/pretrained/<name>); default the shipped agents")
    parser.add_argument("--controllers", nargs="*", default=None,
                        help="classical controllers to run (default: all of each task; none given: agents only)")
    parser.add_argument("--mpc-seeds", type=_mpc_seeds, default=MPC_SEEDS, metavar="N|all",
                        help=f"randomized seeds per cell of the MPC (mpc, mpc_speed: ~5 ms a step, on the single env); "
                             f"default {MPC_SEEDS}, the draws with an oracle solution; 'all': as --seeds")
    parser.add_argument("--tasks", nargs="*", default=list(TASKS), choices=TASKS)
    parser.add_argument("--impacts", nargs="*", default=list(IMPACTS), choices=IMPACTS)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--executor", choices=EXECUTORS, default=EXECUTORS[0])
    parser.add_argument("--env-id", default=sc_gym.ENV_ID_V1, choices=(sc_gym.ENV_ID_V1, sc_gym.ENV_ID),
                        help=f"the suite's env (default {sc_gym.ENV_ID_V1}; {sc_gym.ENV_ID} reproduces the v0 "
                             "baselines, results/eval_v0)")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted run of the same suite in --out (finished episodes are kept)")
    parser.add_argument("--no-progress", action="store_true")


#: the main job's randomized seeds per cell of the MPC (the first ones: those the oracle has solved)
MPC_SEEDS = 3


def _mpc_seeds(text: str):
    """``--mpc-seeds``: a whole number >= 0, or ``all`` (None: every seed of the suite)."""
    if text == "all":
        return None
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text}: must be a whole number >= 0 or 'all'")
    return value


def agent_entries(paths, env_id: Optional[str] = None) -> Dict[str, List[EvalEntry]]:
    """task -> agent entries of the folders ``paths``; refuses two folders of the same name (an
    agent is reported as ``agent:<folder name>``) and, given ``env_id``, an agent trained on
    another env (its costs would not compare with the suite's)."""
    entries = [EvalEntry.agent(p) for p in paths]
    names = [e.name for e in entries]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"--agents: several folders share the name(s) {dup}; each agent is reported as "
                          "agent:<folder name>")
    agents: Dict[str, List[EvalEntry]] = {}
    for e in entries:
        if not (Path(e.path) / "config.yaml").is_file():
            raise ConfigError(f"--agents: {e.path} is not an agent folder (no config.yaml; a runs/<name>_seed<N>/ "
                              "folder of agents.training.train or agents/pretrained/<name>/)")
        cfg, _ = check_agent(e.path)  # the archive, its spaces and normalizer, before any output is touched
        if env_id is not None and env_id_of(cfg) != env_id:
            raise ConfigError(f"--agents: {e.path} was trained on {env_id_of(cfg)}, the suite runs {env_id}; "
                              f"pass --env-id {env_id_of(cfg)} or leave the agent out")
        agents.setdefault(cfg["task"], []).append(e)
    return agents


def _check_controllers(controllers, tasks) -> None:
    """Known controller names, each of one of the suite's tasks (a named controller that would not
    run is refused, not dropped)."""
    import baselines

    unknown = sorted(set(controllers or ()) - set(baselines.names()))
    if unknown:
        raise ConfigError(f"--controllers: unknown {unknown}; known: {baselines.names()}")
    task_of = {c: t for t in TASKS for c in baselines.names(t)}
    idle = [c for c in controllers or () if task_of[c] not in tasks]
    if idle and tasks:
        raise ConfigError("--controllers: " + ", ".join(f"{c} is a {task_of[c]}-task controller" for c in idle)
                          + f", and --tasks is {' '.join(tasks)}: it would not run (add its task or leave it out)")
    missing = {c: baselines.extra_missing(c) for c in controllers or ()}
    missing = {c: why for c, why in missing.items() if why}
    if missing:
        raise ConfigError("--controllers: " + "; ".join(f"{c} {why}" for c, why in missing.items())
                          + " (or leave it out)")


def _key(job: Job, seed: int) -> tuple:
    """The metrics.csv key (:func:`agents.evaluation.suite_run.row_key`) of one episode of a job."""
    return (job.task, job.impact, int(job.randomized), job.entry.label, seed)


def _seeds(args) -> int:
    n_seeds = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    if n_seeds < 1:
        raise ConfigError(f"--seeds {n_seeds}: must be >= 1")
    return n_seeds


def _check_workers(args) -> None:
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: must be >= 1 (1 runs the jobs in this process)")
    if args.executor == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise ConfigError("--executor ray: Ray is not installed (pip install 'ray[default]'), or use --executor process")


def _check_unique(option: str, values) -> None:
    twice = sorted({v for v in values if list(values).count(v) > 1})
    if twice:
        raise ConfigError(f"{option}: {twice} given more than once (each runs once)")


#: the files a run writes into --out (docs/agents.md), and its lock
OUTPUTS = ("metrics.csv", "suite.json", "summary.md", "cost.png", "profiles.png", "learning_curves.png", "episodes.png")
#: the outputs that describe a finished run: a run that starts removes the previous run's
REPORTS = OUTPUTS[2:]
LOCK = ".evaluate.lock"


def _check_out(out: Path) -> None:
    """--out must be a folder this process can create or write into, with no folder where the run
    writes a file (checked before anything is written)."""
    check_out_folder("--out", out, f"{', '.join(OUTPUTS[:3])} and plots")
    if out.is_dir():
        for name in OUTPUTS + (LOCK,):
            if (out / name).is_dir():
                raise ConfigError(f"--out {out}: {out / name} is a folder; the run writes a file there")


def _nothing_to_run(args, entries: dict) -> None:
    """One line naming why the suite has no job."""
    if not args.tasks:
        raise ConfigError("nothing to run: --tasks is empty (choose from position, speed)")
    if not args.impacts:
        raise ConfigError("nothing to run: --impacts is empty (choose from none, gmb, cfm, cfm_emc)")
    if any(entries.values()):
        return
    # here --controllers is given empty (every task has controllers, and a named one runs: _check_controllers)
    why = "no controller (--controllers given empty)"
    if args.agents is not None:  # a named agent runs (run checks it)
        agents = "no agent (--agents given empty)"
    else:
        agents = "no shipped agent of them" if shipped_agents() else "no agent (none shipped)"
    raise ConfigError(f"nothing to run: --tasks {' '.join(args.tasks)} has {why} and {agents}; name a controller of "
                      "the tasks (sc-gym evaluate --help, baselines.names(task)) or an agent folder")


#: the estimate of a run's size (measured on the lab scenario, 1000 steps an episode, docs/agents.md):
#: a seed of a running job (its vector sub-env and the history lists of its episode), a finished
#: episode's metrics row (with its key and the summary's copies), a worker process, and the time of
#: an episode on the vector face on one core
SEED_BYTES = 300 * 1024
ROW_BYTES = 4 * 1024
WORKER_BYTES = 200 * 1024 ** 2
EPISODE_SECONDS = 0.1


def _need(cells: int, n_seeds: int, workers: int) -> int:
    """Estimated peak bytes of a suite of ``cells`` (entry, impact) pairs (2 jobs each: the nominal
    plant, 1 episode, and the randomized one, ``n_seeds`` episodes at once) on ``workers`` workers."""
    running = min(workers, cells)  # randomized jobs running at once
    pool = min(workers, 2 * cells) if workers > 1 else 0  # worker processes (1: this process)
    return running * n_seeds * SEED_BYTES + cells * (1 + n_seeds) * ROW_BYTES + pool * WORKER_BYTES


def _check_size(args, n_seeds: int, entries: dict) -> None:
    """Refuse a suite whose estimated memory exceeds what this machine has available (before the
    jobs and their seeds are allocated), saying the estimate and what fits."""
    cells = sum(len(e) for e in entries.values()) * len(args.impacts)
    need, room = _need(cells, n_seeds, args.workers), available_memory()
    if need <= room:
        return
    episodes = cells * (1 + n_seeds)
    running, pool = min(args.workers, cells), (min(args.workers, 2 * cells) if args.workers > 1 else 0)
    cores = min(args.workers, os.cpu_count() or 1)
    fit_w = max((w for w in range(1, min(args.workers, 2 * cells) + 1) if _need(cells, n_seeds, w) <= room), default=0)
    lo, hi = 0, n_seeds  # the largest --seeds that fits at these workers (need grows with the seeds)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if _need(cells, mid, args.workers) <= room else (lo, mid - 1)
    if fit_w:
        hint = f"at most --workers {fit_w} fits (or at most --seeds {lo})" if lo else f"at most --workers {fit_w} fits"
    else:
        hint = f"at most --seeds {lo} fits" if lo else "nothing of this size fits"
    procs = f", {pool} worker processes at ~{format_bytes(WORKER_BYTES)}" if pool else ""
    raise ConfigError(f"--seeds {n_seeds} --workers {args.workers}: the suite would need ~{format_bytes(need)} of memory "
                      f"({episodes} episodes: {running} job(s) at once of {n_seeds} seeds at ~{format_bytes(SEED_BYTES)} a "
                      f"seed, ~{format_bytes(ROW_BYTES)} a row{procs}) and ~{format_seconds(episodes * EPISODE_SECONDS / cores)} on "
                      f"{cores} core(s); {format_bytes(room)} is available: {hint}")


class _Lock:
    """The out folder's lock: ``fcntl.flock`` on ``<out>/.evaluate.lock`` (held while the run's
    process lives, released by the OS when it dies); a second run of the same folder is refused."""

    def __init__(self, out: Path):
        self.path = out / LOCK
        self.fd = None

    def acquire(self) -> None:
        try:
            import fcntl
        except ImportError:  # no flock (Windows): runs are not serialised
            return
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigError(f"--out {self.path.parent}: cannot open its lock {self.path} ({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.read(fd, 64).decode("ascii", "replace").strip()
            os.close(fd)
            who = f" (pid {holder})" if holder.isdigit() else ""
            raise ConfigError(f"--out {self.path.parent}: another sc-gym evaluate run{who} is writing there; wait for "
                              "it to end or choose another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def _make_folder(out: Path) -> None:
    """Create --out (and its missing parents); an OS error is one line and leaves none of them."""
    missing = []
    p = Path(os.path.abspath(out))
    while not p.exists():
        missing.append(p)
        p = p.parent
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        for d in missing:
            try:
                d.rmdir()
            except OSError:
                pass
        raise ConfigError(f"--out {out}: cannot create the folder ({exc.strerror})") from None


def _resume_rows(out: Path, wanted: set, entries: dict) -> tuple:
    """The rows of ``out/metrics.csv`` a --resume keeps (complete, valid, of this suite) and a
    line saying what it drops, or None."""
    rows, dropped = scan_rows(out / "metrics.csv")
    kept = []
    for r in rows:
        if row_key(r) in wanted:
            kept.append(dict(r, kind=entries[r["controller"]].kind))
        else:
            dropped.append((None, "an episode not of this suite"))
    if not dropped:
        return kept, None
    why: Dict[str, int] = {}
    for _, reason in dropped:
        why[reason] = why.get(reason, 0) + 1
    lines = sorted({n for n, _ in dropped if n is not None})
    at = f" (line{'s' if len(lines) > 1 else ''} {', '.join(map(str, lines[:10]))}{', ...' if len(lines) > 10 else ''})" \
        if lines else ""
    return kept, (f"--resume: {out / 'metrics.csv'}: kept {len(kept)} rows, dropped {len(dropped)} to run again{at}: "
                  + "; ".join(f"{n} x {reason}" if n > 1 else reason for reason, n in why.items()))


def run(args: argparse.Namespace) -> int:
    """``sc-gym evaluate``: run the suite and write its outputs; returns the exit code (130 when
    interrupted: the finished episodes stay in metrics.csv, ``--resume`` continues).

    Every argument is checked before anything is written (docs/architecture.md, "Bad input"); the
    run then locks the folder, replaces ``metrics.csv`` and ``suite.json`` (atomically) and removes
    the previous run's summary and plots (a started run owns the folder), and writes the new ones
    atomically at the end.

    Raises
    ------
    ConfigError
        A bad argument (seeds, workers, agent folders, controller names, --out, a suite with nothing
        to run or too big for the memory, a --resume of another suite, a folder another run holds);
        nothing is written then.
    """
    n_seeds = _seeds(args)
    _check_workers(args)
    _check_unique("--tasks", args.tasks)
    _check_unique("--impacts", args.impacts)
    if not args.tasks:
        raise ConfigError("nothing to run: --tasks is empty (choose from position, speed)")
    _check_controllers(args.controllers, args.tasks)
    out = Path(args.out or ("results/eval_quick" if args.quick else "results/eval"))
    _check_out(out)
    paths = [Path(p) for p in args.agents] if args.agents is not None else shipped_agents()
    agents = agent_entries(paths, args.env_id)
    idle = [e for t, es in agents.items() if t not in args.tasks for e in es]
    if idle and args.agents is not None:
        raise ConfigError("--agents: " + ", ".join(f"{e.path} is a {t}-task agent" for t, es in agents.items()
                                                     if t not in args.tasks for e in es)
                          + f", and --tasks is {' '.join(args.tasks)}: it would not run (add its task or leave it out)")
    suite = suite_entries(args.tasks, agents, args.controllers)
    _nothing_to_run(args, suite)
    _check_size(args, n_seeds, suite)
    jobs = suite_jobs(args.tasks, args.impacts, n_seeds, agents, args.controllers, args.env_id, args.mpc_seeds)
    keys = [_key(j, s) for j in jobs for s in j.seeds]
    entries = {j.entry.label: j.entry for j in jobs}
    record = SuiteRecord(tasks=list(args.tasks), impacts=list(args.impacts), seeds=n_seeds, mpc_seeds=args.mpc_seeds,
                         entries=sorted(entries),
                         env_id=args.env_id)
    if args.resume:
        record.check_resume(out)
        _resume_rows(out, set(keys), entries)  # a damaged file is read without error before anything is written
    skipped = skipped_controllers(args.tasks, args.controllers)
    if skipped:  # the default suite without the optional extra: one line, then the rest runs
        print("sc-gym evaluate: " + "; ".join(f"{n} skipped ({why})" for n, why in skipped.items()), flush=True)
    _make_folder(out)
    lock = _Lock(out)
    lock.acquire()
    try:
        return _run_locked(args, out, n_seeds, agents, jobs, keys, entries, record)
    finally:
        lock.release()


def _run_locked(args, out: Path, n_seeds: int, agents: dict, jobs: list, keys: list, entries: dict,
                record: SuiteRecord) -> int:
    kept = []
    if args.resume:  # again under the lock: the folder is this run's now
        record.check_resume(out)
        kept, dropped = _resume_rows(out, set(keys), entries)
        if dropped:
            print(dropped, flush=True)
    # the run starts: metrics.csv first (so a suite.json never describes another suite's rows), then
    # suite.json; the previous run's summary and plots no longer describe metrics.csv
    log = RowLog(out / "metrics.csv", kept)
    record.write(out)
    for name in REPORTS:
        (out / name).unlink(missing_ok=True)
    done = {row_key(r) for r in kept}
    todo = [j._replace(seeds=missing) for j in jobs if (missing := [s for s in j.seeds if _key(j, s) not in done])]
    rows = list(kept)

    def finished(new_rows):
        log.add(new_rows)
        rows.extend(new_rows)

    t0 = time.perf_counter()
    tick, bar = progress_bar(len(todo), not args.no_progress)
    try:
        run_episodes(todo, finished, workers=args.workers, executor=args.executor, progress=tick)
    except KeyboardInterrupt:
        print(f"\ninterrupted: {len(rows)} of {len(keys)} episodes are in {out / 'metrics.csv'}; the same "
              "command with --resume continues", file=sys.stderr)
        return 130
    finally:
        log.close()
        if bar is not None:
            bar.close()
    order = {k: i for i, k in enumerate(keys)}
    rows.sort(key=lambda r: order[row_key(r)])
    add_optimality_gaps(rows, args.env_id)
    written = [out / "suite.json"]

    def output(name: str, write) -> None:
        if write_atomic(out / name, write):
            written.append(out / name)

    output("metrics.csv", lambda p: write_csv(rows, p))
    bases = agent_bases(entries.values())
    text = summarize(rows, n_seeds, env_id=args.env_id) + "\n".join(["", *ladder_section(rows), *agents_ladder_section(rows),
                                                                    *start_section(rows), *optimality_section(rows),
                                                                    *rliable_section(rows, bases, workers=args.workers)])
    output("summary.md", lambda p: p.write_text(text, encoding="utf-8"))
    output("cost.png", lambda p: plot_costs(rows, p))
    output("profiles.png", lambda p: plot_profiles(rows, bases, p))
    curves = [Path(e.path) for e in entries.values() if e.is_agent and (Path(e.path) / "validation" / "costs.csv").is_file()]
    if curves:  # the agents' training curves (validation cost against env steps), median and IQR over seeds
        output("learning_curves.png", lambda p: plot_learning_curves(curves, p))
    histories = episode_histories({t: a for t, a in agents.items() if t in args.tasks}, env_id=args.env_id)
    output("episodes.png", lambda p: plot_episodes(histories, p))
    resumed = f" ({len(kept)} kept from the interrupted run)" if args.resume else ""
    print(f"{len(rows)} episodes{resumed} in {time.perf_counter() - t0:.0f} s -> "
          + ", ".join(str(p) for p in sorted(written, key=lambda p: OUTPUTS.index(p.name))))
    return 0


def main(argv: Optional[list] = None) -> int:
    """``python -m agents.evaluate ...``: a bad argument exits with the usage and one error line."""
    return command_main("sc-gym evaluate", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
