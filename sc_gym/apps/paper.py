"""Reproduction of the paper's Figures 3-8, its §5.2 poles and gain, the GMB impulses and Table 1 on
our rig (docs/paper.md): the computation and the entry point.

FigureRun ``sc-gym paper --out results/paper`` (or ``python -m sc_gym.apps.paper --out DIR``).  Writes
``fig3.png`` ... ``fig8.png`` (:mod:`sc_gym.apps.paper_figures`) and ``REPORT.md``
(:mod:`sc_gym.apps.paper_report`).  ``--fast`` runs everything with the compiled rk4 path
(zero-order hold, the scenario's dt) and shorter runs: the test suite's reduced size; the committed
results use the full runs (reference integrator, continuous hold, as the paper).

Every figure's variants are a scenario plus overrides (:data:`FIGURES`); the controllers come from
``baselines`` (an application may import every layer below it).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Dict, List

import numpy as np

import baselines

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.params import load_rig, load_scenario
from sc_gym.simulation.simulate import simulate
from sc_gym.apps.commands.parser import check_out_folder, command_main, path_text
from sc_gym.apps.paper_figures import plot_all
from sc_gym.apps.paper_report import write_report
from sc_gym.apps.paper_runs import FAST_TAU_END, FIGURES, FigureRun, PAPER_TABLE1, Reproduction, STABILIZER_FROM_START, TABLE1_RUNS

#: one line for ``--help`` and the command tree
DESCRIPTION = "Reproduce the paper's figures 3-8, §5.2 and Table 1 on our rig"

# ----------------------------------------------------------------------------------------
# running
# ----------------------------------------------------------------------------------------
class Context:
    """Models and run settings shared by the reproduction.

    Parameters
    ----------
    fast : bool
        Compiled rk4 with zero-order hold (and :data:`FAST_TAU_END`) instead of the scenario's
        integrator and hold.
    """

    def __init__(self, fast: bool):
        self.fast = fast
        self._models: Dict = {}

    def model(self, rig_overrides: Dict) -> SliderCrankModel:
        """The model of the rig with ``rig_overrides`` (built once per set of overrides)."""
        key = tuple(sorted(rig_overrides.items()))
        if key not in self._models:
            self._models[key] = SliderCrankModel(load_rig(overrides=rig_overrides or None))
        return self._models[key]

    def simulate(self, run: FigureRun) -> dict:
        """Simulate one run.

        Returns
        -------
        dict
            ``run``, ``scenario``, ``model``, ``traj`` (the Trajectory), ``controller`` (or None)
            and ``wall`` (seconds).
        """
        sc = load_scenario(run.scenario)
        model = self.model(run.rig)
        kw = dict(run.overrides)
        name = run.controller or sc.controller
        if name:
            limit = kw.get("current_limit", sc.resolved_current_limit(model.rig))
            kw["controller"] = baselines.make(name, model, scenario=sc, current_limit=limit, **run.gains)
        if self.fast:
            kw.setdefault("integrator", "rk4")
            kw.setdefault("hold", "zoh")
            kw.setdefault("tau_end", min(sc.tau_end, FAST_TAU_END.get(run.scenario, sc.tau_end)))
        t0 = time.perf_counter()
        traj = simulate(model, scenario=sc, **kw)
        return {"run": run, "scenario": sc, "model": model, "traj": traj, "controller": kw.get("controller"),
                "wall": time.perf_counter() - t0}


def _progress(iterable, desc):
    try:
        from tqdm.auto import tqdm

        return tqdm(iterable, desc=desc, leave=False, file=sys.stderr)
    except ImportError:  # pragma: no cover
        return iterable


def run_figures(ctx: Context) -> Dict[str, Dict[str, dict]]:
    """Simulate every variant of :data:`FIGURES`: ``out[fig][run.key]`` = :meth:`Context.simulate`."""
    out = {}
    for fig, runs in FIGURES.items():
        out[fig] = {}
        for run in _progress(runs, fig):
            out[fig][run.key] = ctx.simulate(run)
    return out


def run_table1(ctx: Context, figs) -> Dict:
    """Table 1's rows: ``rows[(label, scenario)][model]`` = ``{"events", "res", "paper"}``.

    Fig. 6's CFM and CFM+EMC runs come from ``figs``; the others are :data:`TABLE1_RUNS`.
    """
    extra = {}
    for run in _progress(TABLE1_RUNS, "table1"):
        extra[(run.scenario, run.key)] = ctx.simulate(run)
    rows = {}
    for (label, scen), paper in PAPER_TABLE1.items():
        row = {}
        for imp in ("cfm", "cfm_emc"):
            res = figs["fig6"][imp] if scen == "fig6" else extra[(scen, imp)]
            row[imp] = {"events": res["traj"].impacts, "res": res, "paper": paper[imp]}
        rows[(label, scen)] = row
    return rows


def stabilizer_design(ctx: Context) -> dict:
    """The §5.2 design at fig5's theta*: M̄, Q̄, eig(M̄), the exact eigenvalues for the gains, the
    paper's poles, L and eig(M̄ - Q̄L)."""
    sc = load_scenario("fig5")
    model = ctx.model({})
    g = baselines.default_gains("vsc_stabilizer")
    Mb, Qb = baselines.linearized_model(model, sc.theta_star, g["zeta"], g["omega_n"], g["k"], g["eps"])
    eig = np.linalg.eigvals(Mb)
    poles = baselines.paper_poles(model, sc.theta_star, g["zeta"], g["omega_n"], g["k"], g["eps"], g["mode_pole_real"])
    L = baselines.stabilizer_gain(Mb, Qb, poles)
    cl = np.linalg.eigvals(Mb - np.outer(Qb, L))
    zeta, wn = g["zeta"], g["omega_n"]
    exact = np.array([-g["k"] / g["eps"], complex(-zeta * wn, wn * math.sqrt(1 - zeta**2)),
                      complex(-zeta * wn, -wn * math.sqrt(1 - zeta**2)), 1j, -1j, 4j, -4j])
    return {"M_bar": Mb, "Q_bar": Qb, "eig": eig, "expected": exact, "poles": poles, "L": L, "closed_loop": cl,
            "gains": g, "theta_star": sc.theta_star}


def _lab_errors(task: str, name: str, sc, tr):
    """Tracking error history, final error and its unit of one lab run."""
    if task == "position":
        return tr.q[:, 0] - tr.xc[:, 0], abs(tr.q[-1, 0] - sc.theta_star), "rad"
    e = tr.xc[:, 2] if name.startswith("vsc") else -tr.xc[:, 2]
    final = float(np.max(np.abs(tr.dq[tr.tau >= 0.9 * tr.tau[-1], 0] - sc.dtheta_star)))
    return e, final, "rad/tau"


def _lab_row(task: str, name: str, sc, tr, wall: float) -> dict:
    """The lab-table row of one run (errors, vibration, current, impacts, validity maxima)."""
    G = tr.G_norm
    last = tr.tau >= 0.8 * tr.tau[-1]
    e, final, unit = _lab_errors(task, name, sc, tr)
    return {
        "task": task, "name": name, "final": final, "final_unit": unit,
        "e_ref_end": float(abs(e[-1])), "rms_e": float(np.sqrt(np.mean(e**2))),
        "max_G": float(G.max()), "res_G": float(G[last].max()),
        "peak_u_cmd": float(np.max(np.abs(tr.u_cmd))), "peak_u": float(np.max(np.abs(tr.u))),
        "limit": tr.current_limit, "n_impacts": len(tr.impacts), "wall": wall,
        "max_defl": float(np.nanmax(tr.deflection_ratio)),
        "max_axial": float(np.nanmax(tr.axial_load_ratio)) if np.any(np.isfinite(tr.axial_load_ratio)) else float("nan"),
    }


def lab_table(ctx: Context) -> List[dict]:
    """Every baseline on the lab scenarios (rk4, zoh, 20 A, CFM): the residual-vibration table."""
    rows = []
    model = ctx.model({})
    for task in ("position", "speed"):
        sc = load_scenario("lab", task=task)
        for name in _progress(baselines.names(task), f"lab_{task}"):
            ctrl = baselines.make(name, model, scenario=sc)
            t0 = time.perf_counter()
            tr = simulate(model, scenario=sc, controller=ctrl)
            rows.append(_lab_row(task, name, sc, tr, time.perf_counter() - t0))
    return rows


def reference_forms() -> List[dict]:
    """Step-response settling of the position reference model (47), printed vs factored (kappa = 1)."""
    from scipy import signal

    from sc_gym.physics.reference import reference_coefficients

    out = []
    for form in ("printed", "factored"):
        c = reference_coefficients("position", 1.0, form)
        t = np.linspace(0.0, 40.0, 400001)
        _, y = signal.step(signal.lti([c.a[0]], c.denominator()), T=t)
        row = {"form": form, "poles": c.poles()}
        for tol in (0.02, 0.001):
            bad = np.nonzero(np.abs(y - 1.0) > tol)[0]
            row[tol] = float(t[bad[-1] + 1]) if bad.size else 0.0
        row["overshoot"] = float(max(0.0, y.max() - 1.0))
        out.append(row)
    return out


def compute(ctx: Context) -> Reproduction:
    """FigureRun the design, every figure run, Table 1, the lab table and the reference forms."""
    design = stabilizer_design(ctx)
    figs = run_figures(ctx)
    table1 = run_table1(ctx, figs)
    lab = lab_table(ctx)
    refs = reference_forms()
    extra = {"fig5_sfs": ctx.simulate(STABILIZER_FROM_START)}
    return Reproduction(fast=ctx.fast, rig=ctx.model({}).rig, design=design, figs=figs, table1=table1, lab=lab,
                        refs=refs, extra=extra)


# ----------------------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------------------
def reproduce(out, fast: bool = False) -> Path:
    """FigureRun everything and write the PNGs and REPORT.md into ``out``.

    Returns
    -------
    Path
        The report's path.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rep = compute(Context(fast))
    plot_all(rep.figs, out, fast)
    rep.wall = time.perf_counter() - t0
    return write_report(out, rep)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``sc-gym paper``."""
    parser.add_argument("--out", type=path_text, default="results/paper", help="output folder (default results/paper)")
    parser.add_argument("--fast", action="store_true", help="reduced size: rk4/zoh and shorter runs (for tests)")


def run(args: argparse.Namespace) -> int:
    """``sc-gym paper``: reproduce into ``args.out``; returns the exit code.

    Raises
    ------
    ConfigError
        ``--out`` is a file, under a file or not writable (checked before the runs, which take minutes).
    """
    check_out_folder("--out", args.out, "fig3.png ... fig8.png and REPORT.md")
    path = reproduce(args.out, fast=args.fast)
    print(f"wrote {path} and the figures fig3.png ... fig8.png in {path.parent}")
    return 0


def main(argv=None) -> int:
    """``python -m sc_gym.apps.paper [--out DIR] [--fast]``: a bad argument is one error line."""
    return command_main("sc-gym paper", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
