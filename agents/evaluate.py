"""The evaluation harness: every classical controller and every trained agent over one suite.

    sc-gym evaluate [--quick] [--out DIR] [--seeds N] [--agents PATH ...] [--workers W]
    python -m agents.evaluate ...

The suite (SPEC §8) is impact model none / gmb / cfm / cfm_emc x nominal / randomized plant x both
tasks on the ``lab`` scenario.  A nominal plant is deterministic, so it is run once (seed
1,000,000); randomized plants are run for N seeds 1,000,000 .. 1,000,000 + N - 1 (evaluation
seeds never overlap training/validation seeds, which are below 1,000,000), and every controller and
agent meets the same plants (the env draws them from its seeded RNG).

Classical controllers run through the env with :class:`sc_gym.wrappers.ResidualWrapper` and a zero
residual, so they see exactly the env's plant, limit, reward and divergence rule; agents run
through ``agents.load_agent(path).make_env`` and ``predict``.  The episode cost is -return with the
SPEC §7 defaults, the same for everybody.

Writes ``DIR/metrics.csv`` (one row per episode), ``DIR/summary.md`` (mean +- 95 % CI per metric and
a paired comparison of each agent with its task's default controller) and plots.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Optional

import numpy as np

EVAL_SEED0 = 1_000_000
IMPACTS = ("none", "gmb", "cfm", "cfm_emc")
TASKS = ("position", "speed")
METRICS = [
    ("cost", "episode cost (-return)"),
    ("rms_error", "RMS tracking error, rad"),
    ("final_error", "|final tracking error|, rad"),
    ("int_G2", "int ||G||^2 dtau, m^2 tau"),
    ("max_G", "max ||G||, m"),
    ("residual_G", "max ||G|| over the last 20 %, m"),
    ("rms_current", "RMS current, A"),
    ("peak_current", "peak |current|, A"),
    ("n_impacts", "impacts"),
    ("impulse", "first impact's impulse, N s"),
    ("peak_force", "first impact's peak force, N"),
    ("contact_dtau", "first impact's duration, tau"),
    ("success", "success"),
    ("diverged", "diverged"),
    ("max_deflection_ratio", "max ||G||/l"),
    ("max_axial_load_ratio", "max compressive N/P_cr"),
]


# ---------------------------------------------------------------------------------------
# one episode
# ---------------------------------------------------------------------------------------
def run_episode(env, policy, seed: int) -> dict:
    """Run one episode with ``policy(obs) -> action`` and compute the SPEC §8 metrics."""
    obs, info = env.reset(seed=seed)
    dt, e, G, u, axial = [], [], [], [], []
    ret = 0.0
    tau_prev = info["tau"]
    events = []
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        dt.append(info["tau"] - tau_prev)
        tau_prev = info["tau"]
        e.append(info["tracking_error"])
        G.append(info["G_norm"])
        u.append(info["current"])
        axial.append(info["validity"].get("axial_load_ratio", float("nan")))
        events.extend(info["impacts"])
        if term or trunc:
            break
    dt, e, G, u = map(np.asarray, (dt, e, G, u))
    n = len(G)
    tail = G[int(math.floor(0.8 * n)):]
    first = events[0] if events else None
    l = env.unwrapped.rig.rod_length
    ax = np.asarray(axial, float)
    return {
        "cost": -ret,
        "rms_error": float(np.sqrt(np.sum(dt * e**2) / np.sum(dt))),
        "final_error": float(abs(e[-1])),
        "int_G2": float(np.sum(dt * G**2)),
        "max_G": float(G.max()),
        "residual_G": float(tail.max()),
        "rms_current": float(np.sqrt(np.sum(dt * u**2) / np.sum(dt))),
        "peak_current": float(np.abs(u).max()),
        "n_impacts": len(events),
        "impulse": first.impulse if first else float("nan"),
        "peak_force": first.peak_force if first else float("nan"),
        "contact_dtau": first.delta_tau if first else float("nan"),
        "success": float(bool(info.get("success", False))),
        "diverged": float(bool(term)),
        "max_deflection_ratio": float(G.max() / l),
        "max_axial_load_ratio": float(np.nanmax(ax)) if np.any(np.isfinite(ax)) else float("nan"),
        "steps": n,
    }


def _zero(obs):
    return np.zeros(1, dtype=np.float32)


def _job(spec) -> list:
    """Worker: all seeds of one (task, impact, randomized, controller-or-agent)."""
    import gymnasium as gym

    import sc_gym
    from sc_gym.wrappers import ResidualWrapper

    task, impact, randomized, who, seeds = spec
    rows = []
    t0 = time.perf_counter()
    if who.startswith("agent:"):
        from .agent import load_agent

        agent = load_agent(who[len("agent:"):])
        env = agent.make_env(impact=impact, randomize=randomized, scenario="lab")
        policy = agent.predict
        label = f"agent:{agent.name}"
    else:
        env = ResidualWrapper(gym.make(sc_gym.ENV_ID, task=task, impact=impact, scenario="lab",
                                       randomize=randomized), base=who)
        policy = _zero
        label = who
    for seed in seeds:
        m = run_episode(env, policy, seed)
        rows.append({"task": task, "impact": impact, "randomized": int(randomized), "controller": label,
                     "seed": seed, **m})
    env.close()
    rows[-1]["wall_s"] = time.perf_counter() - t0
    return rows


# ---------------------------------------------------------------------------------------
# the suite
# ---------------------------------------------------------------------------------------
def suite_jobs(tasks, impacts, n_seeds: int, agents: dict, controllers=None) -> list:
    """Jobs of the suite; ``controllers`` limits the classical controllers (None: all of each task)."""
    import baselines

    jobs = []
    for task in tasks:
        names = baselines.names(task)
        if controllers is not None:
            names = [c for c in names if c in controllers]
        whos = names + [f"agent:{p}" for p in agents.get(task, [])]
        for impact in impacts:
            for randomized in (False, True):
                seeds = list(range(EVAL_SEED0, EVAL_SEED0 + (n_seeds if randomized else 1)))
                for who in whos:
                    jobs.append((task, impact, randomized, who, seeds))
    return jobs


def run_suite(jobs, workers: int = 2, executor: str = "process", progress: bool = True) -> list:
    rows = []
    if executor == "ray":
        try:
            import ray
        except ImportError:
            raise SystemExit("--executor ray needs Ray (pip install ray); the default is a local process pool") from None

        ray.init(num_cpus=workers, ignore_reinit_error=True, include_dashboard=False)
        remote = ray.remote(_job)
        futures = [remote.remote(j) for j in jobs]
        for r in _progress(ray.get(futures), len(jobs), progress):
            rows.extend(r)
        return rows
    if workers <= 1:
        for r in _progress(map(_job, jobs), len(jobs), progress):
            rows.extend(r)
        return rows
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for r in _progress(pool.map(_job, jobs), len(jobs), progress):
            rows.extend(r)
    return rows


def _progress(it, total, on):
    if not on:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc="evaluate", unit="job")


# ---------------------------------------------------------------------------------------
# reporting
# ---------------------------------------------------------------------------------------
def mean_ci(x) -> tuple:
    """Mean and half-width of the 95 % confidence interval (Student t), ignoring NaN."""
    from scipy import stats

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), 0.0
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)


def _fmt(m, h):
    if not np.isfinite(m):
        return "–"
    if h == 0.0:
        return f"{m:.4g}"
    return f"{m:.4g} ± {h:.2g}"


def write_csv(rows, path: Path) -> None:
    cols = ["task", "impact", "randomized", "controller", "seed"] + [k for k, _ in METRICS] + ["steps"]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)


def summarize(rows, n_seeds: int, thresholds: Optional[dict] = None) -> str:
    """The summary.md text: per-cell tables, paired agent comparisons, validity."""
    import baselines
    from scipy import stats

    from sc_gym.fidelity import load_validity_thresholds

    th = thresholds or load_validity_thresholds()
    th_ax, th_G = th["axial_load_ratio"], th["deflection_ratio"]
    shown = ["cost", "rms_error", "final_error", "int_G2", "max_G", "residual_G", "rms_current", "peak_current",
             "success", "max_deflection_ratio", "max_axial_load_ratio"]
    label = dict(METRICS)
    out = ["# sc-gym evaluation", "",
           f"Suite: lab scenario, impact none/gmb/cfm/cfm_emc × nominal (1 episode: the plant is deterministic) / "
           f"randomized (N = {n_seeds} seeds from {EVAL_SEED0}). Cells: mean ± 95 % CI (Student t). Episode cost = "
           "−return with the SPEC §7 defaults, the same for every controller and agent.", ""]
    validity: dict = {}
    for task in TASKS:
        trows = [r for r in rows if r["task"] == task]
        if not trows:
            continue
        out += [f"## {task} task", ""]
        for impact in IMPACTS:
            for randomized in (0, 1):
                cell = [r for r in trows if r["impact"] == impact and r["randomized"] == randomized]
                if not cell:
                    continue
                out += [f"### impact = {impact}, {'randomized' if randomized else 'nominal'} plant", ""]
                out.append("| controller | " + " | ".join(label[k] for k in shown) + " |")
                out.append("|---" * (len(shown) + 1) + "|")
                for who in dict.fromkeys(r["controller"] for r in cell):
                    rs = [r for r in cell if r["controller"] == who]
                    out.append(f"| {who} | " + " | ".join(_fmt(*mean_ci([r[k] for r in rs])) for k in shown) + " |")
                    ax = np.array([r["max_axial_load_ratio"] for r in rs], float)
                    mx_ax = float(ax[np.isfinite(ax)].max()) if np.any(np.isfinite(ax)) else float("nan")
                    mx_G = max(r["max_deflection_ratio"] for r in rs)
                    past = (np.isfinite(mx_ax) and mx_ax > th_ax) or mx_G > th_G
                    validity.setdefault((task, who), []).append((past, mx_ax, mx_G))
                out.append("")
        # paired comparison of agents with the default controller on the randomized plants
        default = baselines.default_for(task)
        agents = sorted({r["controller"] for r in trows if r["controller"].startswith("agent:")})
        if agents:
            out += [f"### {task}: agents vs the default controller `{default}` (paired by seed, randomized plants)",
                    "", "| agent | impact | N | cost agent | cost default | Δcost (agent − default) | "
                    "relative | Wilcoxon p |", "|---|---|---|---|---|---|---|---|"]
            for a in agents:
                for impact in IMPACTS:
                    A = {r["seed"]: r["cost"] for r in trows if r["controller"] == a and r["impact"] == impact
                         and r["randomized"] == 1}
                    D = {r["seed"]: r["cost"] for r in trows if r["controller"] == default and r["impact"] == impact
                         and r["randomized"] == 1}
                    seeds = sorted(set(A) & set(D))
                    if not seeds:
                        continue
                    a_c = np.array([A[s] for s in seeds])
                    d_c = np.array([D[s] for s in seeds])
                    diff = a_c - d_c
                    p = float("nan")
                    if len(seeds) >= 2 and np.any(diff != 0):
                        p = float(stats.wilcoxon(diff).pvalue)
                    out.append(f"| {a} | {impact} | {len(seeds)} | {_fmt(*mean_ci(a_c))} | {_fmt(*mean_ci(d_c))} | "
                               f"{_fmt(*mean_ci(diff))} | {np.mean(diff) / np.mean(d_c):+.1%} | {p:.3g} |")
            out.append("")
    if validity:
        out += ["## Validity of the runs (SPEC §11)", "",
                f"Cells (impact × plant) in which a controller's episodes pass a validity threshold "
                f"(largest compressive N/P_cr > {th_ax:g} or ||G||/l > {th_G:g}, configs/validity.yaml): "
                "there the paper's rod model is outside its range and the numbers are the model's, not a "
                "real rod's.", "",
                "| task | controller | cells past a threshold | worst N/P_cr | worst ‖G‖/l |", "|---|---|---|---|---|"]
        for (task, who), cells in validity.items():
            n_past = sum(1 for c in cells if c[0])
            axs = [c[1] for c in cells if np.isfinite(c[1])]
            flag = " ⚠" if n_past else ""
            out.append(f"| {task} | {who} | {n_past} of {len(cells)}{flag} | "
                       f"{max(axs):.3g} | {max(c[2] for c in cells):.3g} |" if axs else
                       f"| {task} | {who} | {n_past} of {len(cells)}{flag} | – | {max(c[2] for c in cells):.3g} |")
        out.append("")
    return "\n".join(out)


def plot_costs(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if any(r["task"] == t for r in rows)]
    fig, axes = plt.subplots(1, len(tasks), figsize=(6.5 * len(tasks), 4.5), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        trows = [r for r in rows if r["task"] == task and r["randomized"] == 1]
        whos = list(dict.fromkeys(r["controller"] for r in trows))
        width = 0.8 / max(len(whos), 1)
        for j, who in enumerate(whos):
            means, errs = [], []
            for impact in IMPACTS:
                m, h = mean_ci([r["cost"] for r in trows if r["controller"] == who and r["impact"] == impact])
                means.append(m)
                errs.append(h)
            ax.bar(np.arange(len(IMPACTS)) + j * width, means, width, yerr=errs, label=who, capsize=2)
        ax.set_xticks(np.arange(len(IMPACTS)) + 0.4 - width / 2)
        ax.set_xticklabels(IMPACTS)
        ax.set_yscale("log")
        ax.set_ylabel("episode cost (−return), log scale")
        ax.set_title(f"{task} task, randomized plants (mean ± 95 % CI)")
        ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_episodes(agents: dict, path: Path, impact: str = "cfm") -> None:
    """Time histories on the nominal lab plant: each task's default controller against its agents
    (tracking error, ||G|| and current)."""
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import baselines
    import sc_gym
    from sc_gym.wrappers import ResidualWrapper

    from .agent import load_agent

    tasks = [t for t in TASKS if agents.get(t)]
    if not tasks:
        return
    fig, axes = plt.subplots(3, len(tasks), figsize=(6.5 * len(tasks), 8), squeeze=False, sharex=True)
    for j, task in enumerate(tasks):
        runs = [(baselines.default_for(task), ResidualWrapper(gym.make(sc_gym.ENV_ID, task=task, impact=impact),
                                                             base="default"), _zero)]
        for p in agents[task]:
            a = load_agent(p)
            runs.append((f"agent:{a.name}", a.make_env(impact=impact, randomize=False, scenario="lab"), a.predict))
        for label, env, policy in runs:
            obs, info = env.reset(seed=EVAL_SEED0)
            hist = []
            while True:
                obs, r, term, trunc, info = env.step(policy(obs))
                hist.append((info["tau"], info["tracking_error"], info["G_norm"], info["current"]))
                if term or trunc:
                    break
            h = np.array(hist)
            axes[0, j].plot(h[:, 0], h[:, 1], label=label)
            axes[1, j].plot(h[:, 0], 1e3 * h[:, 2], label=label)
            axes[2, j].plot(h[:, 0], h[:, 3], label=label)
            env.close()
        axes[0, j].set_title(f"{task} task, lab scenario, {impact} impact, nominal plant")
        axes[0, j].set_ylabel("tracking error e [rad]")
        axes[1, j].set_ylabel("||G|| [mm]")
        axes[2, j].set_ylabel("current [A]")
        axes[2, j].set_xlabel("tau")
        axes[0, j].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------
def main(argv=None) -> int:
    from .agent import shipped_agents

    ap = argparse.ArgumentParser(prog="sc-gym evaluate", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 seeds and the shipped agents (minutes)")
    ap.add_argument("--out", default=None, help="output folder (default results/eval or results/eval_quick)")
    ap.add_argument("--seeds", type=int, default=None, help="randomized seeds per cell (default 10, quick 3)")
    ap.add_argument("--agents", nargs="*", default=None,
                    help="agent folders (runs/<name> or agents/pretrained/<name>); default the shipped agents")
    ap.add_argument("--controllers", nargs="*", default=None,
                    help="classical controllers to run (default: all of each task; none given: agents only)")
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), choices=TASKS)
    ap.add_argument("--impacts", nargs="*", default=list(IMPACTS), choices=IMPACTS)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--executor", choices=("process", "ray"), default="process")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    n_seeds = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    if n_seeds < 1:
        ap.error(f"--seeds {n_seeds}: must be >= 1")
    out = Path(args.out or ("results/eval_quick" if args.quick else "results/eval"))
    out.mkdir(parents=True, exist_ok=True)
    from .agent import load_config

    paths = [Path(p) for p in args.agents] if args.agents is not None else shipped_agents()
    labels = [p.resolve().name for p in paths]
    dup = sorted({n for n in labels if labels.count(n) > 1})
    if dup:
        ap.error(f"--agents: several folders share the name(s) {dup}; each agent is reported as agent:<folder name>")
    agents: dict = {}
    for p in paths:
        cfg = load_config(p / "config.yaml")
        agents.setdefault(cfg["task"], []).append(str(p))
    if args.controllers:
        import baselines

        unknown = sorted(set(args.controllers) - set(baselines.names()))
        if unknown:
            ap.error(f"--controllers: unknown {unknown}; known: {baselines.names()}")
    jobs = suite_jobs(args.tasks, args.impacts, n_seeds, agents, args.controllers)
    t0 = time.perf_counter()
    rows = run_suite(jobs, workers=args.workers, executor=args.executor, progress=not args.no_progress)
    write_csv(rows, out / "metrics.csv")
    (out / "summary.md").write_text(summarize(rows, n_seeds), encoding="utf-8")
    plot_costs(rows, out / "cost.png")
    plot_episodes({t: [p for p in ps] for t, ps in agents.items() if t in args.tasks}, out / "episodes.png")
    print(f"{len(rows)} episodes in {time.perf_counter() - t0:.0f} s -> {out / 'metrics.csv'}, {out / 'summary.md'}, "
          f"{out / 'cost.png'}, {out / 'episodes.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
