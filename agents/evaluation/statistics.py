"""RL statistics of an evaluation as Agarwal et al. (2021) recommend, with the ``rliable`` package.

A *configuration* is an agent config trained with several seeds: the folders ``<config>_seed<N>``
are its runs (a folder without the suffix is a configuration of one run); a classical controller
is a configuration of one run.  Per cell (task, impact model, plant) the scores of a configuration
are the matrix runs x evaluation episodes of the episode cost (lower is better):

* the interquartile mean (IQM) of the cost with a 95 % stratified-bootstrap confidence interval
  (``rliable.library.get_interval_estimates``, ``rliable.metrics.aggregate_iqm``);
* the probability of improvement of each agent configuration over its base controller, P(cost of
  the agent < cost of the base), with its 95 % CI (``rliable.metrics.probability_of_improvement``
  on negated costs);
* performance profiles (``rliable.library.create_performance_profile``) of the score
  ``cost(base) / cost`` (1: as good as the task's default controller, higher is better), pooled
  over the task's cells, with 95 % bootstrap bands, as a PNG.
"""

from __future__ import annotations

import re
from typing import Dict, List, Optional

import numpy as np

from agents.evaluation.rollout import IMPACTS

__all__ = ["configuration", "score_matrix", "best_classical", "rliable_section", "plot_profiles", "agent_bases"]

_SEED = re.compile(r"_seed\d+$")
REPS = 2000  # bootstrap replications (IQM, relative IQM change)
#: bootstrap replications of P(improvement): rliable's estimator is a Mann-Whitney statistic per
#: episode, ~15 ms a replication on a 10-seed cell here, so 2000 would cost most of the main job
POI_REPS = 500


def configuration(label: str) -> str:
    """The configuration of a metrics.csv ``controller`` label (an agent's ``_seed<N>`` dropped)."""
    return _SEED.sub("", label)


def _cells(rows, task):
    return [(impact, randomized) for impact in IMPACTS for randomized in (0, 1)
            if any(r["task"] == task and r["impact"] == impact and int(r["randomized"]) == randomized for r in rows)]


def score_matrix(rows, task: str, impact: str, randomized: int, config: str) -> np.ndarray:
    """Costs of a configuration in one cell: runs (sorted by label) x episodes (sorted by seed);
    runs that lack an episode of the others are dropped."""
    sel = [r for r in rows if r["task"] == task and r["impact"] == impact and int(r["randomized"]) == randomized
           and configuration(r["controller"]) == config]
    runs = sorted({r["controller"] for r in sel})
    seeds = sorted({int(r["seed"]) for r in sel})
    by = {(r["controller"], int(r["seed"])): float(r["cost"]) for r in sel}
    full = [run for run in runs if all((run, s) in by for s in seeds)]
    return np.array([[by[(run, s)] for s in seeds] for run in full]).reshape(len(full), len(seeds))


def best_classical(rows, task: str, bases: Dict[str, str]) -> Optional[str]:
    """The classical controller of the task with the lowest mean episode cost over the rows (None
    when the rows hold no classical controller of the task: a run of agents only)."""
    costs: Dict[str, list] = {}
    for r in rows:
        if r["task"] == task and configuration(r["controller"]) not in bases:
            costs.setdefault(r["controller"], []).append(float(r["cost"]))
    return min(costs, key=lambda c: np.mean(costs[c])) if costs else None


def _iqm(x):
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(x)])


def _interval(scores: dict, fn, seed: int, reps: int = REPS):
    """rliable's point estimates and stratified-bootstrap 95 % CIs of ``fn``; a configuration of one
    run has no run-to-run spread to resample, so its CI is its point (no bootstrap)."""
    from rliable import library as rly

    def runs(v):  # a pair is bootstrapped independently, each by its own runs (a 1-run base stays fixed)
        return max(x.shape[0] for x in v) if isinstance(v, tuple) else v.shape[0]

    many = {k: v for k, v in scores.items() if runs(v) > 1}
    point, ci = {}, {}
    if many:
        np.random.seed(seed)  # rliable's bootstrap draws from NumPy's global RNG
        point, ci = rly.get_interval_estimates(many, fn, reps=reps)
    for k, v in scores.items():
        if k not in many:
            point[k] = fn(*v) if isinstance(v, tuple) else fn(v)
            ci[k] = np.array([point[k], point[k]])
    return point, ci


def _relative(x, y):
    """IQM(cost x) / IQM(cost y) - 1: the agent's relative change of the IQM cost over its base."""
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(x) / metrics.aggregate_iqm(y) - 1.0])


def _poi(x, y):
    from rliable import metrics

    return np.array([metrics.probability_of_improvement(-x, -y)])  # P(cost x < cost y)


def _cell_lines(job) -> List[str]:
    """The rliable table rows of one cell (``job``: its rows, task, impact, randomized, the
    configurations, the bases and the bootstrap seed); a top-level function, so a process pool can
    run the cells."""
    rows, task, impact, randomized, configs, bases, seed = job
    scores = {c: score_matrix(rows, task, impact, randomized, c) for c in configs}
    scores = {c: s for c, s in scores.items() if s.size}
    point, ci = _interval(scores, _iqm, seed)
    lines = []
    for c in sorted(scores):
        poi = rel = ""
        base = bases.get(c)
        if base in scores and scores[c].shape[1] == scores[base].shape[1]:
            p, pci = _interval({c: (scores[c], scores[base])}, _poi, seed, POI_REPS)
            poi = f"{p[c][0]:.2f} [{pci[c][0, 0]:.2f}, {pci[c][1, 0]:.2f}] over `{base}`"
            d, dci = _interval({c: (scores[c], scores[base])}, _relative, seed)
            rel = f"{100 * d[c][0]:+.1f} % [{100 * dci[c][0, 0]:+.1f}, {100 * dci[c][1, 0]:+.1f}]"
        plant = "randomized" if randomized else "nominal"
        lines.append(f"| {impact} | {plant} | {c} | {scores[c].shape[0]} | {point[c][0]:.4g} "
                     f"[{ci[c][0, 0]:.4g}, {ci[c][1, 0]:.4g}] | {rel} | {poi} |")
    return lines


def rliable_section(rows, bases: Dict[str, str], seed: int = 0, workers: int = 1) -> List[str]:
    """summary.md lines: per task and cell the IQM cost [95 % CI] of every configuration, and each
    agent configuration's relative IQM change over its base and probability of improvement over it
    (``bases``: agent configuration -> base controller name) [95 % CIs; a pair is bootstrapped
    independently over each one's runs].  ``workers`` > 1 bootstraps the cells in that many
    processes (the same numbers: every bootstrap is seeded with ``seed``)."""
    lines = ["## RL statistics (rliable: IQM, stratified-bootstrap 95 % CIs, probability of improvement)", "",
             f"Per task: every agent configuration, its base and the task's best classical controller (lowest "
             f"mean cost over the suite). Runs = training seeds of an agent configuration (one run for a "
             f"controller, whose CI is then a point: the plants are fixed); {REPS} bootstrap replications "
             f"({POI_REPS} for P(improvement)); "
             "P(improvement) = P(cost of the agent < cost of its base).", ""]
    jobs, agents_of = [], {}
    for task in sorted({r["task"] for r in rows}):
        agents = sorted({configuration(r["controller"]) for r in rows if r["task"] == task
                         and configuration(r["controller"]) in bases})
        configs = sorted((set(agents) | {bases[a] for a in agents} | {best_classical(rows, task, bases)}) - {None})
        mine = [r for r in rows if r["task"] == task and configuration(r["controller"]) in configs]
        agents_of[task] = agents
        for impact, randomized in _cells(rows, task):
            cell = [r for r in mine if r["impact"] == impact and int(r["randomized"]) == randomized]
            jobs.append((cell, task, impact, randomized, configs, bases, seed))
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(min(workers, len(jobs))) as pool:
            done = list(pool.map(_cell_lines, jobs))
    else:
        done = [_cell_lines(j) for j in jobs]
    for task, agents in agents_of.items():
        lines += [f"### {task}", "", "| impact | plant | configuration | runs | IQM cost [95 % CI] | "
                  "IQM change vs base [95 % CI] | P(improvement over base) |", "|---|---|---|---|---|---|---|"]
        for job, cell_lines in zip(jobs, done):
            if job[1] == task:
                lines += cell_lines
        if not agents:
            lines.append("")
            lines.append(f"(no agent configuration of the {task} task in this run)")
        lines.append("")
    return lines


def plot_profiles(rows, bases: Dict[str, str], path, seed: int = 0) -> None:
    """Performance profiles of ``cost(default controller) / cost`` per task (one panel each), the
    task's cells pooled; writes nothing when the rows hold no agent (or no default controller of its task)."""
    from rliable import library as rly

    import baselines

    tasks = sorted({r["task"] for r in rows if configuration(r["controller"]) in bases}
                   & {r["task"] for r in rows if r["controller"] == baselines.default_for(r["task"])})
    if not tasks:  # no agent, or no default controller to score it against
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4), squeeze=False)
    taus = np.linspace(0.0, 3.0, 121)
    for ax, task in zip(axes[0], tasks):
        default = baselines.default_for(task)
        agents = {configuration(r["controller"]) for r in rows if r["task"] == task} & set(bases)
        configs = sorted((agents | {bases[a] for a in agents} | {default, best_classical(rows, task, bases)}) - {None})
        blocks: Dict[str, list] = {c: [] for c in configs}
        for impact, randomized in _cells(rows, task):
            ref = score_matrix(rows, task, impact, randomized, default)
            if not ref.size:
                continue
            for c in configs:
                s = score_matrix(rows, task, impact, randomized, c)
                if s.size and s.shape[1] == ref.shape[1]:
                    blocks[c].append(ref.mean() / s)
        scores = {c: np.concatenate(b, axis=1) for c, b in blocks.items() if b and len({x.shape[0] for x in b}) == 1}
        np.random.seed(seed)
        prof, cis = rly.create_performance_profile(scores, taus, reps=REPS)
        for c in sorted(scores):
            ax.plot(taus, prof[c], label=c, lw=2 if c in bases else 1)
            ax.fill_between(taus, cis[c][0], cis[c][1], alpha=0.2)
        ax.axvline(1.0, color="0.5", lw=0.8, ls=":")
        ax.set(title=f"{task}: performance profile (cells pooled)", xlabel=f"τ: cost({default}) / cost",
               ylabel="fraction of episodes with score > τ", ylim=(0, 1.02))
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def agent_bases(entries) -> Dict[str, str]:
    """agent configuration -> its base controller's name, from the agents' config.yaml."""
    import baselines
    from agents.agent import load_config

    out: Dict[str, str] = {}
    for e in entries:
        if not e.is_agent:
            continue
        cfg = load_config(f"{e.path}/config.yaml")
        w = cfg.get("wrapper") or {}
        base = w.get("base", "default") if w.get("residual") else "default"
        out[configuration(e.label)] = baselines.default_for(cfg["task"]) if base == "default" else base
    return out
