"""The MPC's horizon x shooting interval table (docs/controllers.md#mpc): for each horizon layout the
cost of a full 1000-step nominal episode of SliderCrankImpact-v1 (lab scenario, run as the oracle's
warm starts run a controller: ResidualWrapper with zero actions) and the solve time per step
(median, p99, max; the controller's own ``current`` call), and the episode's wall time.

    PYTHONPATH=. python bench/mpc_timing.py [--out results/bench/mpc_timing.txt] [--quick]

The impact-none cells are run with ``predict_contact=False`` (the cell has no P; the default ``true``
is shown in an extra row); the impact cells with the defaults; then every randomized draw with a cached
v1 oracle solution (its gap; the bench reads results/oracle, the controller never does).  Default run:
about 5 min on one core.
"""

from __future__ import annotations

import argparse
import subprocess
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import baselines
import sc_gym  # noqa: F401  (registers the envs)
from sc_gym.env.wrappers import ResidualWrapper

#: oracle v1 costs of the nominal cells (docs/oracle.md; results/oracle/*_nominal_lab_v1_*.json "cost")
ORACLE = {("position", "none"): 3.701, ("position", "gmb"): 3.708, ("position", "cfm"): 3.708,
          ("position", "cfm_emc"): 3.708, ("speed", "none"): 2.149, ("speed", "gmb"): 3.596,
          ("speed", "cfm"): 2.882, ("speed", "cfm_emc"): 3.003}

#: horizon layouts: (n_fine, fine_dt, n_coarse, coarse_dt) in intervals and tau
LAYOUTS = [(10, 0.1, 5, 0.5), (10, 0.1, 10, 0.5), (10, 0.1, 5, 1.0), (10, 0.1, 10, 1.0), (20, 0.1, 10, 1.0)]
CELLS = [("position", "none"), ("position", "cfm"), ("speed", "none"), ("speed", "cfm")]


def episode(task: str, impact: str, seed=None, **gains) -> dict:
    """One 1000-step episode of the MPC (nominal plant, or the randomized draw of ``seed``): cost
    (-return), solve times (s), wall time (s)."""
    env = gym.make("SliderCrankImpact-v1", task=task, impact=impact, scenario="lab", randomize=seed is not None,
                   disable_env_checker=True)
    raw = env.unwrapped
    ctrl = baselines.make("mpc" if task == "position" else "mpc_speed", raw.model, scenario=raw.scenario,
                          current_limit=raw.current_limit, **gains)
    env = ResidualWrapper(env, base=ctrl)
    env.reset(seed=0 if seed is None else int(seed))
    zero = np.zeros(1)
    ret = 0.0
    t0 = time.perf_counter()
    for _ in range(raw.n_steps):
        _, r, term, trunc, _ = env.step(zero)
        ret += r
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    st = np.array(ctrl.solve_times)
    return dict(cost=-ret, median_ms=1e3 * np.median(st), p99_ms=1e3 * np.percentile(st, 99), max_ms=1e3 * st.max(),
                wall_s=wall, diverged=bool(term), failed=ctrl.failed_steps)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="results/bench/mpc_timing.txt")
    ap.add_argument("--quick", action="store_true", help="the default layout only")
    args = ap.parse_args(argv)
    defaults = baselines.default_gains("mpc")
    layouts = [(defaults["n_fine"], defaults["fine_dt"], defaults["n_coarse"], defaults["coarse_dt"])] if args.quick \
        else LAYOUTS
    lines = [f"# bench/mpc_timing.py, {time.strftime('%Y-%m-%d %H:%M:%S')}",
             f"# uptime at start: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}",
             "# nominal lab plant, SliderCrankImpact-v1, 1000 steps, ResidualWrapper(base=mpc|mpc_speed), zero actions;",
             "# solve = the controller's current() call per step (RTI: one Gauss-Newton QP); wall = whole episode",
             f"# defaults (configs/controllers.yaml mpc): {defaults}",
             "",
             "| task | impact | predict_contact | horizon (tau) | intervals | cost | / oracle | median solve (ms) | p99 (ms) "
             "| max (ms) | episode wall (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    print("\n".join(lines), flush=True)

    def row(task, impact, layout, predict):
        nf, fdt, nc, cdt = layout
        r = episode(task, impact, n_fine=nf, fine_dt=fdt, n_coarse=nc, coarse_dt=cdt, predict_contact=predict)
        flag = " (diverged)" if r["diverged"] else ""
        line = (f"| {task} | {impact} | {str(predict).lower()} | {nf * fdt + nc * cdt:g} | {nf} x {fdt:g} + {nc} x {cdt:g} | "
                f"{r['cost']:.3f}{flag} | {r['cost'] / ORACLE[(task, impact)]:.3f} | {r['median_ms']:.2f} | "
                f"{r['p99_ms']:.2f} | {r['max_ms']:.1f} | {r['wall_s']:.2f} |")
        lines.append(line)
        print(line, flush=True)

    for task, impact in CELLS:
        for layout in layouts:
            row(task, impact, layout, impact != "none")
    default = (defaults["n_fine"], defaults["fine_dt"], defaults["n_coarse"], defaults["coarse_dt"])
    for task in ("position", "speed"):
        row(task, "none", default, True)
    for task, impact in (("position", "gmb"), ("position", "cfm_emc"), ("speed", "gmb"), ("speed", "cfm_emc")):
        row(task, impact, default, True)
    # randomized draws with a cached oracle solution (the bench reads the cache to price the gap;
    # the controller never does)
    import json

    cached = sorted(Path("results/oracle").glob("*_seed*_lab_v1_*.json"))
    if cached:
        lines += ["", "# randomized draws with a cached v1 oracle (results/oracle), default layout", "",
                  "| task | impact | seed | predict_contact | cost | oracle | / oracle | median solve (ms) | p99 (ms) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        print("\n".join(lines[-5:]), flush=True)
    for f in cached:
        d = json.loads(f.read_text())
        predict = d["impact"] != "none"
        r = episode(d["task"], d["impact"], seed=d["seed"], predict_contact=predict)
        line = (f"| {d['task']} | {d['impact']} | {d['seed']} | {str(predict).lower()} | {r['cost']:.3f} | "
                f"{d['cost']:.3f} | {r['cost'] / d['cost']:.3f} | {r['median_ms']:.2f} | {r['p99_ms']:.2f} |")
        lines.append(line)
        print(line, flush=True)
    lines.append("")
    lines.append(f"# uptime at end: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print(f"written {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
