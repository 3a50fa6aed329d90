"""The evaluation's outputs (docs/agents.md): ``metrics.csv``, ``summary.md`` and the plots.

A row is one episode: ``task``, ``impact``, ``randomized`` (0/1), ``controller`` (the entry's
label: a ``baselines`` name or ``agent:<name>``), ``kind`` (``controller`` or ``agent``, not
written to the CSV), ``seed`` and the metrics of :data:`agents.evaluation.metrics.METRICS`.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Tuple

import numpy as np

from agents.evaluation.metrics import METRICS, mean_ci
from agents.evaluation.rollout import AGENT, EVAL_SEED0, IMPACTS, TASKS, Episode
from agents.evaluation.statistics import configuration

#: metrics.csv's columns
CSV_COLUMNS = (["task", "impact", "randomized", "controller", "seed", "cost", "optimality_gap"]
               + [k for k, _ in METRICS if k != "cost"] + ["steps"])
#: the metrics of summary.md's tables
SHOWN = ["cost", "rms_error", "final_error", "int_G2", "max_G", "residual_G", "rms_current", "peak_current",
         "rms_current_rate", "success", "max_deflection_ratio", "max_axial_load_ratio"]


def write_csv(rows, path: Path) -> None:
    """metrics.csv: one row per episode (:data:`CSV_COLUMNS`)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)


# ----------------------------------------------------------------------------------------
# summary.md
# ----------------------------------------------------------------------------------------
def _fmt(m, h) -> str:
    """A cell: mean ± half-width (the mean alone for one episode, – for none)."""
    if not np.isfinite(m):
        return "–"
    if h == 0.0:
        return f"{m:.4g}"
    return f"{m:.4g} ± {h:.2g}"


def _cells(trows) -> Iterator[Tuple[str, int, list]]:
    """(impact, randomized, rows) of every non-empty cell of one task, in report order."""
    for impact in IMPACTS:
        for randomized in (0, 1):
            cell = [r for r in trows if r["impact"] == impact and r["randomized"] == randomized]
            if cell:
                yield impact, randomized, cell


def _by_entry(cell) -> Iterator[Tuple[str, list]]:
    """(label, rows) of every entry of a cell, in order of appearance."""
    for who in dict.fromkeys(r["controller"] for r in cell):
        yield who, [r for r in cell if r["controller"] == who]


def _cell_table(impact: str, randomized: int, cell) -> List[str]:
    label = dict(METRICS)
    lines = [f"### impact = {impact}, {'randomized' if randomized else 'nominal'} plant", "",
             "| controller | " + " | ".join(label[k] for k in SHOWN) + " |",
             "|---" * (len(SHOWN) + 1) + "|"]
    for who, rs in _by_entry(cell):
        lines.append(f"| {who} | " + " | ".join(_fmt(*mean_ci([r[k] for r in rs])) for k in SHOWN) + " |")
    return lines + [""]


def _paired_row(trows, agent: str, default: str, impact: str) -> Optional[str]:
    """Agent vs default controller on the randomized plants of one impact model, paired by seed."""
    from scipy import stats

    def costs(who):
        return {r["seed"]: r["cost"] for r in trows if r["controller"] == who and r["impact"] == impact
                and r["randomized"] == 1}

    A, D = costs(agent), costs(default)
    seeds = sorted(set(A) & set(D))
    if not seeds:
        return None
    a_c = np.array([A[s] for s in seeds])
    d_c = np.array([D[s] for s in seeds])
    diff = a_c - d_c
    p = float("nan")
    if len(seeds) >= 2 and np.any(diff != 0):
        p = float(stats.wilcoxon(diff).pvalue)
    return (f"| {agent} | {impact} | {len(seeds)} | {_fmt(*mean_ci(a_c))} | {_fmt(*mean_ci(d_c))} | "
            f"{_fmt(*mean_ci(diff))} | {np.mean(diff) / np.mean(d_c):+.1%} | {p:.3g} |")


def _paired_table(trows, task: str) -> List[str]:
    """Each agent of the task against the task's default controller (nothing without agents)."""
    import baselines

    default = baselines.default_for(task)
    agents = sorted({r["controller"] for r in trows if r["kind"] == AGENT})
    if not agents:
        return []
    lines = [f"### {task}: agents vs the default controller `{default}` (paired by seed, randomized plants)",
             "", "| agent | impact | N | cost agent | cost default | Δcost (agent − default) | "
             "relative | Wilcoxon p |", "|---|---|---|---|---|---|---|---|"]
    rows = (_paired_row(trows, a, default, impact) for a in agents for impact in IMPACTS)
    return lines + [r for r in rows if r is not None] + [""]


def _cell_validity(rs, th_ax: float, th_G: float) -> tuple:
    """(past a threshold, largest N/P_cr, largest ‖G‖/l) of one entry's episodes in one cell."""
    ax = np.array([r["max_axial_load_ratio"] for r in rs], float)
    mx_ax = float(ax[np.isfinite(ax)].max()) if np.any(np.isfinite(ax)) else float("nan")
    mx_G = max(r["max_deflection_ratio"] for r in rs)
    past = (np.isfinite(mx_ax) and mx_ax > th_ax) or mx_G > th_G
    return past, mx_ax, mx_G


def _validity_table(validity: Dict, th_ax: float, th_G: float) -> List[str]:
    """Per (task, entry): the cells past a validity threshold and the worst ratios."""
    lines = ["## Validity of the runs (docs/fidelity.md)", "",
             f"Cells (impact × plant) in which a controller's episodes pass a validity threshold "
             f"(largest compressive N/P_cr > {th_ax:g} or ||G||/l > {th_G:g}, configs/validity.yaml): "
             "there the paper's rod model is outside its range and the numbers are the model's, not a "
             "real rod's.", "",
             "| task | controller | cells past a threshold | worst N/P_cr | worst ‖G‖/l |", "|---|---|---|---|---|"]
    for (task, who), cells in validity.items():
        n_past = sum(1 for c in cells if c[0])
        axs = [c[1] for c in cells if np.isfinite(c[1])]
        flag = " ⚠" if n_past else ""
        worst_ax = f"{max(axs):.3g}" if axs else "–"
        lines.append(f"| {task} | {who} | {n_past} of {len(cells)}{flag} | {worst_ax} | {max(c[2] for c in cells):.3g} |")
    return lines + [""]


def optimality_section(rows) -> List[str]:
    """summary.md lines: per task, the oracle's cost of each cell and every entry's optimality gap
    (episode cost / oracle cost) on the nominal plant and, over the randomized draws whose oracle
    solution is cached, the mean gap and the number of those draws; "–" where there is none."""
    lines = ["## Optimality gap (the optimal-control oracle, docs/oracle.md)", "",
             "Episode cost over the oracle's cost of the same plant (its optimal currents replayed open-loop in "
             "the env, `results/oracle/`): 1 is optimal. Each cell: the nominal plant's gap / the mean gap over "
             "the randomized draws that have an oracle solution (their number in brackets); \"–\": no oracle "
             "solution.", ""]
    for task in sorted({r["task"] for r in rows}):
        trows = [r for r in rows if r["task"] == task]
        impacts = [i for i in IMPACTS if any(r["impact"] == i for r in trows)]

        def oracle_costs(impact, randomized):
            return {int(r["seed"]): float(r["cost"]) / float(r["optimality_gap"]) for r in trows
                    if r["impact"] == impact and int(r["randomized"]) == randomized and _finite(r.get("optimality_gap"))}

        def cell(values, nominal_fmt):
            nom, rnd = values
            a = nominal_fmt.format(nom) if nom is not None else "–"
            b = f"{np.mean(rnd):{nominal_fmt[2:-1]}} ({len(rnd)})" if rnd else "–"
            return f"{a} / {b}"

        head = [cell((next(iter(oracle_costs(i, 0).values()), None), list(oracle_costs(i, 1).values())), "{:.4g}")
                for i in impacts]
        lines += [f"### {task}", "", "| entry | " + " | ".join(impacts) + " |", "|---" * (len(impacts) + 1) + "|",
                  "| oracle cost | " + " | ".join(head) + " |"]
        for who in sorted({r["controller"] for r in trows}):
            mine = [r for r in trows if r["controller"] == who]
            vals = []
            for i in impacts:
                nom = [float(r["optimality_gap"]) for r in mine if r["impact"] == i and int(r["randomized"]) == 0
                       and _finite(r.get("optimality_gap"))]
                rnd = [float(r["optimality_gap"]) for r in mine if r["impact"] == i and int(r["randomized"]) == 1
                       and _finite(r.get("optimality_gap"))]
                vals.append(cell((nom[0] if nom else None, rnd), "{:.2f}"))
            lines.append(f"| {who} | " + " | ".join(vals) + " |")
        lines.append("")
    return lines


def ladder_section(rows) -> List[str]:
    """summary.md lines: the classical ladder of each task, its controllers sorted by mean nominal
    cost; per impact the nominal cost (its optimality gap) and the randomized cells' mean cost over
    the seeds every controller of the task ran there (the mean gap over those with an oracle
    solution), docs/controllers.md."""
    lines = ["## The classical ladder", "",
             "Per impact: nominal cost (gap) / randomized mean cost (mean gap) over the seeds that every controller "
             "of the task ran in that cell (their number in the header; the MPC runs fewer, `--mpc-seeds`); gap = "
             "cost / the oracle's cost of the same plant, over the draws that have an oracle solution, \"–\" where "
             "none has.", ""]
    for task in sorted({r["task"] for r in rows}):
        trows = [r for r in rows if r["task"] == task and not r["controller"].startswith("agent:")]
        if not trows:
            continue
        impacts = [i for i in IMPACTS if any(r["impact"] == i for r in trows)]

        def part(rs):
            return _text(_cell_value(rs)) if rs else "–"

        def nominal_mean(who):
            c = [float(r["cost"]) for r in trows if r["controller"] == who and int(r["randomized"]) == 0]
            return float(np.mean(c)) if c else math.inf

        whos = sorted({r["controller"] for r in trows}, key=nominal_mean)
        common = _common_seeds(trows, whos, impacts)
        lines += [f"### {task}", "", "| controller | " + " | ".join(f"{i} ({len(common[i])} seeds)" for i in impacts)
                  + " |", "|---" * (len(impacts) + 1) + "|"]
        for who in whos:
            cells = []
            for i in impacts:
                nom = [r for r in trows if r["controller"] == who and r["impact"] == i and int(r["randomized"]) == 0]
                rnd = [r for r in trows if r["controller"] == who and r["impact"] == i and int(r["randomized"]) == 1
                       and r["seed"] in common[i]]
                cells.append(f"{part(nom)} / {part(rnd)}")
            lines.append(f"| {who} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _common_seeds(trows, labels, impacts) -> dict:
    """impact -> the randomized seeds that every entry of ``labels`` ran in that cell."""
    out = {}
    for i in impacts:
        seeds = [{r["seed"] for r in trows if r["controller"] == w and r["impact"] == i and int(r["randomized"]) == 1}
                 for w in labels]
        out[i] = set.intersection(*seeds) if seeds else set()
    return out


def _cell_value(rs) -> tuple:
    """(mean cost, mean gap or nan) of rows."""
    gaps = [float(r["optimality_gap"]) for r in rs if _finite(r.get("optimality_gap"))]
    return float(np.mean([float(r["cost"]) for r in rs])), float(np.mean(gaps)) if gaps else math.nan


def _text(value) -> str:
    cost, gap = value
    return f"{cost:.3f} ({gap:.2f})" if math.isfinite(gap) else f"{cost:.3f} (–)"


def agents_ladder_section(rows) -> List[str]:
    """summary.md lines: per task and impact, the classical controllers and every agent
    configuration side by side (docs/agents.md, "Agents on the ladder").  A controller's cell is
    its nominal cost (gap) / its randomized mean cost (mean gap) over the seeds that every entry
    of the task ran there; an agent configuration's is its median training seed's value of each
    (the lower median for an even number of seeds).  Nothing without agents."""
    out = []
    for task in sorted({r["task"] for r in rows}):
        trows = [r for r in rows if r["task"] == task]
        configs = sorted({configuration(r["controller"]) for r in trows if r["controller"].startswith("agent:")})
        if not configs:
            continue
        impacts = [i for i in IMPACTS if any(r["impact"] == i for r in trows)]
        common = _common_seeds(trows, sorted({r["controller"] for r in trows}), impacts)

        def values(label_rows, impact):
            nom = [r for r in label_rows if r["impact"] == impact and int(r["randomized"]) == 0]
            rnd = [r for r in label_rows if r["impact"] == impact and int(r["randomized"]) == 1
                   and r["seed"] in common[impact]]
            return (_cell_value(nom) if nom else None), (_cell_value(rnd) if rnd else None)

        entries = []  # (name, [cell text per impact], nominal mean for the order)
        for who in sorted({r["controller"] for r in trows if not r["controller"].startswith("agent:")}):
            mine = [r for r in trows if r["controller"] == who]
            cells = [values(mine, i) for i in impacts]
            entries.append((who, [f"{_text(n) if n else '–'} / {_text(m) if m else '–'}" for n, m in cells],
                            np.mean([n[0] for n, _ in cells if n]) if any(n for n, _ in cells) else math.inf))
        for cfg in configs:
            seeds = sorted({r["controller"] for r in trows if configuration(r["controller"]) == cfg})
            cells, order = [], []
            for i in impacts:
                per_seed = [values([r for r in trows if r["controller"] == s], i) for s in seeds]
                parts = []
                for k in (0, 1):
                    got = [v[k] for v in per_seed if v[k] is not None]
                    if not got:
                        parts.append("–")
                        continue
                    med = sorted(got, key=lambda v: v[0])[(len(got) - 1) // 2]  # the median seed (lower median)
                    parts.append(_text(med))
                    if k == 0:
                        order.append(med[0])
                cells.append(" / ".join(parts))
            entries.append((f"{cfg[len('agent:'):]} ({len(seeds)} seeds, median)", cells, np.mean(order) if order else math.inf))
        out += [f"### {task}: agents on the ladder", "",
                "| entry | " + " | ".join(f"{i} ({len(common[i])} seeds)" for i in impacts) + " |",
                "|---" * (len(impacts) + 1) + "|"]
        out += [f"| {name} | " + " | ".join(cells) + " |" for name, cells, _ in sorted(entries, key=lambda e: e[2])]
        out.append("")
    if out:
        out = ["## Agents on the ladder", "",
               "Per impact: nominal cost (gap) / randomized mean cost (mean gap) over the seeds that every entry of the "
               "task ran (their number in the header); an agent configuration shows its median training seed's values. "
               "Gap = cost / the oracle's cost of the same plant.", ""] + out
    return out


def start_section(rows) -> List[str]:
    """summary.md lines: every training seed of a fine-tuned configuration against its own start
    (the configuration ``<config>_start``, the distilled policy it was fine-tuned from), per impact
    on the nominal plant and as the randomized mean over the common seeds: the change in cost and
    whether the seed is at or below its start everywhere, or ships its start unchanged."""
    labels = {r["controller"] for r in rows if r["controller"].startswith("agent:")}
    pairs = []
    for lab in sorted(labels):
        cfg, seed = configuration(lab), lab.rsplit("_seed", 1)[-1]
        start = f"{cfg}_start_seed{seed}"
        if not cfg.endswith("_start") and start in labels:
            pairs.append((lab, start))
    if not pairs:
        return []
    lines = ["## Fine-tuned seeds against their start", "",
             "Relative change in cost of each fine-tuned seed against the distilled policy it started from, per impact: "
             "nominal / randomized mean over the seeds both ran. \"same\": the seed ships its start unchanged.", "",
             "| agent | " + " | ".join(IMPACTS) + " | at or below its start everywhere |", "|---" * (len(IMPACTS) + 2) + "|"]
    for lab, start in pairs:
        cells, ok, same = [], True, True
        for i in IMPACTS:
            parts = []
            for rnd in (0, 1):
                a = {r["seed"]: float(r["cost"]) for r in rows if r["controller"] == lab and r["impact"] == i
                     and int(r["randomized"]) == rnd}
                b = {r["seed"]: float(r["cost"]) for r in rows if r["controller"] == start and r["impact"] == i
                     and int(r["randomized"]) == rnd}
                common = sorted(set(a) & set(b))
                if not common:
                    parts.append("–")
                    continue
                ca, cb = np.mean([a[s] for s in common]), np.mean([b[s] for s in common])
                ok &= bool(ca <= cb)
                same &= bool(ca == cb)
                parts.append(f"{ca / cb - 1:+.2%}")
            cells.append(" / ".join(parts))
        verdict = "same (not learned)" if same else ("yes" if ok else "no")
        lines.append(f"| {lab[len('agent:'):]} | " + " | ".join(cells) + f" | {verdict} |")
    return lines + [""]


def _finite(x) -> bool:
    try:
        return x is not None and x != "" and math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def summarize(rows, n_seeds: int, thresholds: Optional[dict] = None, env_id: str = "SliderCrankImpact-v1") -> str:
    """The summary.md text: per-cell tables, paired agent comparisons, validity.

    Parameters
    ----------
    rows : list of dict
        The episodes (see the module docstring).
    n_seeds : int
        Randomized seeds per cell (for the introduction).
    thresholds : dict, optional
        Validity thresholds (default :func:`sc_gym.physics.fidelity.load_validity_thresholds`).
    env_id : str
        The suite's env (its reward is the episode cost's).
    """
    from sc_gym.physics.fidelity import load_validity_thresholds

    th = thresholds or load_validity_thresholds()
    th_ax, th_G = th["axial_load_ratio"], th["deflection_ratio"]
    impacts = "/".join(i for i in IMPACTS if any(r["impact"] == i for r in rows))  # the impact models that ran
    out = ["# sc-gym evaluation", "",
           f"Suite: `{env_id}`, lab scenario, impact {impacts} × nominal (1 episode: the plant is deterministic) / "
           f"randomized (N = {n_seeds} seed{'s' if n_seeds != 1 else ''} from {EVAL_SEED0}). Cells: mean ± 95 % CI (Student t). Episode cost = "
           f"−return of {env_id} with the docs/env.md defaults, the same for every controller and agent.", ""]
    validity: dict = {}
    for task in TASKS:
        trows = [r for r in rows if r["task"] == task]
        if not trows:
            continue
        out += [f"## {task} task", ""]
        for impact, randomized, cell in _cells(trows):
            out += _cell_table(impact, randomized, cell)
            for who, rs in _by_entry(cell):
                validity.setdefault((task, who), []).append(_cell_validity(rs, th_ax, th_G))
        out += _paired_table(trows, task)
    if validity:
        out += _validity_table(validity, th_ax, th_G)
    return "\n".join(out)


# ----------------------------------------------------------------------------------------
# plots
# ----------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_costs(rows, path: Path) -> None:
    """cost.png: episode cost per impact model on the randomized plants, one bar per entry, per task."""
    plt = _pyplot()
    tasks = [t for t in TASKS if any(r["task"] == t for r in rows)]
    impacts = [i for i in IMPACTS if any(r["impact"] == i for r in rows)]  # the impact models that ran
    fig, axes = plt.subplots(1, len(tasks), figsize=(6.5 * len(tasks), 4.5), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        trows = [r for r in rows if r["task"] == task and r["randomized"] == 1]
        whos = list(dict.fromkeys(r["controller"] for r in trows))
        width = 0.8 / max(len(whos), 1)
        for j, who in enumerate(whos):
            ci = [mean_ci([r["cost"] for r in trows if r["controller"] == who and r["impact"] == impact])
                  for impact in impacts]
            ax.bar(np.arange(len(impacts)) + j * width, [m for m, _ in ci], width, yerr=[h for _, h in ci], label=who,
                   capsize=2)
        ax.set_xticks(np.arange(len(impacts)) + 0.4 - width / 2)
        ax.set_xticklabels(impacts)
        ax.set_yscale("log")
        ax.set_ylabel("episode cost (−return), log scale")
        ax.set_title(f"{task} task, randomized plants (mean ± 95 % CI)")
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_episodes(histories: Dict[str, List[Tuple[str, Episode]]], path: Path, impact: str = "cfm") -> None:
    """episodes.png: time histories (tracking error, ‖G‖, current) of one episode per entry.

    Parameters
    ----------
    histories : dict
        task -> [(label, Episode)]: one column per task with entries (nothing written without any).
    path : Path
        The PNG.
    impact : str
        The impact model of the episodes (for the titles).
    """
    tasks = [t for t in TASKS if histories.get(t)]
    if not tasks:
        return
    plt = _pyplot()
    fig, axes = plt.subplots(3, len(tasks), figsize=(6.5 * len(tasks), 8), squeeze=False, sharex=True)
    for j, task in enumerate(tasks):
        for label, ep in histories[task]:
            tau = ep.tau[1:]
            axes[0, j].plot(tau, ep.tracking_error, label=label)
            axes[1, j].plot(tau, 1e3 * ep.G_norm, label=label)
            axes[2, j].plot(tau, ep.current, label=label)
        axes[0, j].set_title(f"{task} task, lab scenario, {impact} impact, nominal plant")
        axes[0, j].set_ylabel("tracking error e [rad]")
        axes[1, j].set_ylabel("||G|| [mm]")
        axes[2, j].set_ylabel("current [A]")
        axes[2, j].set_xlabel("tau")
        axes[0, j].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
