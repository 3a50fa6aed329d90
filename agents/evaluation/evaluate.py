"""The evaluation harness: every classical controller and every trained agent over one suite.

    sc-gym evaluate [--quick] [--out DIR] [--seeds N] [--agents PATH ...] [--workers W] [--resume]
    python -m agents.evaluate ...

The suite (docs/agents.md) is impact model none / gmb / cfm / cfm_emc x nominal / randomized plant x both
tasks on the ``lab`` scenario.  A nominal plant is deterministic, so it is run once (seed
1,000,000); randomized plants are run for N seeds 1,000,000 .. 1,000,000 + N - 1 (evaluation
seeds never overlap training/validation seeds, which are below 1,000,000), and every controller and
agent meets the same plants (the env draws them from its seeded RNG).

This module is the orchestration (the suite's jobs, running them, the command); the parts are
:mod:`agents.evaluation.rollout` (the evaluated entries and the episode loop), :mod:`agents.evaluation.metrics` and
:mod:`agents.evaluation.report` (metrics.csv, summary.md, plots).  The episode cost is -return with the
docs/env.md defaults, the same for everybody.

Writes ``DIR/metrics.csv`` (one row per episode, appended as each finishes), ``DIR/summary.md``
(mean +- 95 % CI per metric, a paired comparison of each agent with its task's default
controller, rliable's IQM / CIs / probability of improvement, the optimality gaps), plots (costs,
episodes, performance profiles, the agents' learning curves) and ``DIR/suite.json``; an interrupted run continues with ``--resume``
(:mod:`agents.evaluation.suite_run`).
"""

from __future__ import annotations

from typing import Dict, List, NamedTuple, Optional

import sc_gym
from agents.evaluation.rollout import EVAL_SEED0, IMPACTS, TASKS, EvalEntry, rollout

__all__ = ["EVAL_SEED0", "IMPACTS", "TASKS", "Job", "suite_controllers", "skipped_controllers", "is_online", "suite_entries",
           "suite_jobs", "episode_histories"]

#: one line for ``--help`` and the command tree
DESCRIPTION = __doc__.splitlines()[0]


class Job(NamedTuple):
    """All seeds of one entry in one cell of the suite, on the env ``env_id`` (controllers; an
    agent runs on the env of its config, which must be the same)."""

    task: str
    impact: str
    randomized: bool
    entry: EvalEntry
    seeds: List[int]
    env_id: str = sc_gym.ENV_ID_V1


# ---------------------------------------------------------------------------------------
# the suite
# ---------------------------------------------------------------------------------------
def suite_controllers(task: str, controllers=None) -> List[str]:
    """The classical controllers of a task the suite runs: all (or those in ``controllers``), less
    those whose optional extra is not installed (the MPC without CasADi; :func:`skipped_controllers`)."""
    import baselines

    names = baselines.names(task)
    if controllers is not None:
        names = [c for c in names if c in controllers]
    return [n for n in names if baselines.extra_missing(n) is None]


def skipped_controllers(tasks, controllers=None) -> Dict[str, str]:
    """name -> why the suite leaves it out (its optional extra is not installed)."""
    import baselines

    out = {}
    for task in tasks:
        for n in baselines.names(task):
            why = baselines.extra_missing(n)
            if why and (controllers is None or n in controllers):
                out[n] = why
    return out


def is_online(entry: EvalEntry) -> bool:
    """True for a controller that optimizes online at every step (the MPC: ~5 ms a step, on the
    single env), whose randomized cells the main job runs on fewer seeds (``--mpc-seeds``)."""
    import baselines

    return not entry.is_agent and baselines.needs_extra(entry.name) == "oracle"


def suite_entries(tasks, agents: Dict[str, List[EvalEntry]], controllers=None) -> Dict[str, List[EvalEntry]]:
    """task -> the entries the suite runs on it (its classical controllers, limited to
    ``controllers`` when given, then its agents), as :func:`suite_jobs` (which this sizes without
    allocating the seeds)."""
    return {task: [EvalEntry.controller(n) for n in suite_controllers(task, controllers)] + list(agents.get(task, []))
            for task in tasks}


def suite_jobs(tasks, impacts, n_seeds: int, agents: Dict[str, List[EvalEntry]], controllers=None,
               env_id: str = sc_gym.ENV_ID_V1, online_seeds: Optional[int] = None) -> List[Job]:
    """Jobs of the suite.

    Parameters
    ----------
    tasks, impacts : sequence of str
        The suite's tasks and impact models.
    n_seeds : int
        Seeds of each randomized cell (a nominal cell runs once).
    agents : dict
        task -> the agent entries of that task.
    controllers : collection of str, optional
        Limits the classical controllers (None: all of each task).
    env_id : str
        The env of the suite (``SliderCrankImpact-v1`` by default).
    online_seeds : int, optional
        Randomized seeds of the online-optimizing controllers (:func:`is_online`): the first
        ``min(online_seeds, n_seeds)`` of the cell's; None: all ``n_seeds``.
    """
    jobs = []
    for task, entries in suite_entries(tasks, agents, controllers).items():
        for impact in impacts:
            for randomized in (False, True):
                seeds = list(range(EVAL_SEED0, EVAL_SEED0 + (n_seeds if randomized else 1)))
                for entry in entries:
                    mine = seeds[:online_seeds] if randomized and online_seeds is not None and is_online(entry) else seeds
                    if mine:
                        jobs.append(Job(task, impact, randomized, entry, mine, env_id))
    return jobs


def add_optimality_gaps(rows, env_id: str = sc_gym.ENV_ID_V1) -> None:
    """Each row's ``optimality_gap`` = cost / the oracle's cost of its cell (nominal plant, or the
    randomized draw of its seed) under the suite's reward (v1 or v0), "" where ``results/oracle/``
    holds no solution (docs/oracle.md)."""
    from agents.oracle import ENV_IDS, oracle_cost

    version = {eid: v for v, eid in ENV_IDS.items()}[env_id]
    costs: dict = {}
    for r in rows:
        cell = (r["task"], r["impact"], int(r["seed"]) if int(r["randomized"]) else None)
        if cell not in costs:
            costs[cell] = oracle_cost(*cell, version=version)
        o = costs[cell]
        r["optimality_gap"] = float(r["cost"]) / o if o else ""


def progress_bar(total: int, on: bool):
    """A callable that advances a progress bar of ``total`` jobs, an entry's cell each (and the bar, or None)."""
    if not on or not total:
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="evaluate", unit="cell")
    return (lambda: bar.update(1)), bar


def episode_histories(agents: Dict[str, List[EvalEntry]], impact: str = "cfm", env_id: str = sc_gym.ENV_ID_V1) -> dict:
    """One nominal-plant episode (seed :data:`EVAL_SEED0`) of each task's default controller and of
    one agent per configuration (its lowest training seed's): task -> [(label, Episode)], for the
    tasks with agents."""
    import baselines

    from agents.evaluation.statistics import configuration

    def first_of_each(entries):
        kept = {}
        for e in sorted(entries, key=lambda e: (configuration(e.label), len(e.label), e.label)):
            kept.setdefault(configuration(e.label), e)
        return list(kept.values())

    out = {}
    for task in TASKS:
        if not agents.get(task):
            continue
        out[task] = []
        for entry in [EvalEntry.controller(baselines.default_for(task))] + first_of_each(agents[task]):
            env, policy = entry.open(task, impact, randomized=False, env_id=env_id)
            out[task].append((entry.label, rollout(env, policy, EVAL_SEED0)))
            env.close()
    return out
