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
from agents.agent import env_id_of, load_config, shipped_agents
from agents.evaluation.evaluate import (
    DESCRIPTION,
    Job,
    add_optimality_gaps,
    episode_histories,
    progress_bar,
    suite_jobs,
)
from agents.evaluation.executor import EXECUTORS
from agents.evaluation.report import optimality_section, plot_costs, plot_episodes, summarize, write_csv
from agents.evaluation.rollout import IMPACTS, TASKS, EvalEntry
from agents.evaluation.statistics import agent_bases, plot_profiles, rliable_section
from agents.evaluation.suite_run import RowLog, SuiteRecord, read_rows, row_key, run_episodes, write_atomic
from agents.training.curves import plot_learning_curves
from sc_gym.apps.commands.parser import command_main
from sc_gym.physics.params import ConfigError

__all__ = ["add_arguments", "run", "main"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sc-gym evaluate``."""
    parser.add_argument("--quick", action="store_true", help="3 seeds and the shipped agents (minutes)")
    parser.add_argument("--out", default=None, help="output folder (default results/eval or results/eval_quick)")
    parser.add_argument("--seeds", type=int, default=None, help="randomized seeds per cell (default 10, quick 3)")
    parser.add_argument("--agents", nargs="*", default=None,
                        help="agent folders (runs/<name> or agents/pretrained/<name>); default the shipped agents")
    parser.add_argument("--controllers", nargs="*", default=None,
                        help="classical controllers to run (default: all of each task; none given: agents only)")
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
        cfg = load_config(Path(e.path) / "config.yaml")
        if env_id is not None and env_id_of(cfg) != env_id:
            raise ConfigError(f"--agents: {e.path} was trained on {env_id_of(cfg)}, the suite runs {env_id}; "
                              f"pass --env-id {env_id_of(cfg)} or leave the agent out")
        agents.setdefault(cfg["task"], []).append(e)
    return agents


def _check_controllers(controllers) -> None:
    import baselines

    unknown = sorted(set(controllers or ()) - set(baselines.names()))
    if unknown:
        raise ConfigError(f"--controllers: unknown {unknown}; known: {baselines.names()}")


def _key(job: Job, seed: int) -> tuple:
    """The metrics.csv key (:func:`agents.evaluation.suite_run.row_key`) of one episode of a job."""
    return (job.task, job.impact, int(job.randomized), job.entry.label, seed)


def _seeds(args) -> int:
    n_seeds = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    if n_seeds < 1:
        raise ConfigError(f"--seeds {n_seeds}: must be >= 1")
    return n_seeds


def run(args: argparse.Namespace) -> int:
    """``sc-gym evaluate``: run the suite and write its outputs; returns the exit code (130 when
    interrupted: the finished episodes stay in metrics.csv, ``--resume`` continues).

    Raises
    ------
    ConfigError
        A bad argument (seeds, agent folders, controller names, a --resume of another suite); nothing
        is written then.
    """
    n_seeds = _seeds(args)
    paths = [Path(p) for p in args.agents] if args.agents is not None else shipped_agents()
    agents = agent_entries(paths, args.env_id)
    _check_controllers(args.controllers)
    out = Path(args.out or ("results/eval_quick" if args.quick else "results/eval"))
    jobs = suite_jobs(args.tasks, args.impacts, n_seeds, agents, args.controllers, args.env_id)
    keys = [_key(j, s) for j in jobs for s in j.seeds]
    entries = {j.entry.label: j.entry for j in jobs}
    record = SuiteRecord(tasks=list(args.tasks), impacts=list(args.impacts), seeds=n_seeds, entries=sorted(entries),
                         env_id=args.env_id)
    kept = []
    if args.resume:
        record.check_resume(out)
        wanted = set(keys)
        kept = [dict(r, kind=entries[r["controller"]].kind) for r in read_rows(out / "metrics.csv")
                if row_key(r) in wanted]
    out.mkdir(parents=True, exist_ok=True)
    record.write(out)
    done = {row_key(r) for r in kept}
    todo = [j._replace(seeds=missing) for j in jobs if (missing := [s for s in j.seeds if _key(j, s) not in done])]
    rows = list(kept)
    log = RowLog(out / "metrics.csv", kept)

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
    write_atomic(out / "metrics.csv", lambda p: write_csv(rows, p))
    bases = agent_bases(entries.values())
    text = summarize(rows, n_seeds, env_id=args.env_id) + "\n".join(["", *optimality_section(rows), *rliable_section(rows, bases)])
    write_atomic(out / "summary.md", lambda p: p.write_text(text, encoding="utf-8"))
    write_atomic(out / "cost.png", lambda p: plot_costs(rows, p))
    write_atomic(out / "profiles.png", lambda p: plot_profiles(rows, bases, p))
    curves = [Path(e.path) for e in entries.values() if e.is_agent and (Path(e.path) / "validation" / "costs.csv").is_file()]
    if curves:  # the agents' training curves (validation cost against env steps), median and IQR over seeds
        write_atomic(out / "learning_curves.png", lambda p: plot_learning_curves(curves, p))
    histories = episode_histories({t: a for t, a in agents.items() if t in args.tasks}, env_id=args.env_id)
    write_atomic(out / "episodes.png", lambda p: plot_episodes(histories, p))
    resumed = f" ({len(kept)} kept from the interrupted run)" if args.resume else ""
    print(f"{len(rows)} episodes{resumed} in {time.perf_counter() - t0:.0f} s -> {out / 'metrics.csv'}, "
          f"{out / 'summary.md'}, {out / 'cost.png'}, {out / 'episodes.png'}")
    return 0


def main(argv: Optional[list] = None) -> int:
    """``python -m agents.evaluate ...``: a bad argument exits with the usage and one error line."""
    return command_main("sc-gym evaluate", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
