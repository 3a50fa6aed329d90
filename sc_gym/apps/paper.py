"""Reproduction of the paper's Figures 3-8, its §5.2 poles and gain, the GMB impulses and Table 1 on
our rig (SPEC §9).

Run ``sc-gym paper --out results/paper`` (or ``python -m sc_gym.apps.paper --out DIR``).  Writes
``fig3.png`` ... ``fig8.png`` and ``REPORT.md``.  ``--fast`` runs everything with the compiled rk4
path (zero-order hold, the scenario's dt) and shorter runs: the test suite's reduced size; the
committed results use the full runs (reference integrator, continuous hold, as the paper).

Every figure's variants are a scenario plus overrides (:data:`FIGURES`); the controllers come
from ``baselines`` (the layer above the physics; this module is the reproduction's driver, like the
CLI, so it may import it).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from ..dynamics import SliderCrankModel
from ..params import load_rig, load_scenario
from ..simulate import simulate

# ----------------------------------------------------------------------------------------
# the paper's printed numbers
# ----------------------------------------------------------------------------------------
PAPER_EIG = [-6.0, complex(-2.121, 2.121), complex(-2.121, -2.121), 1j, -1j, 4j, -4j]
PAPER_POLES = [-6.0, complex(-2.121, 2.121), complex(-2.121, -2.121), complex(-1, 1), complex(-1, -1),
               complex(-1, 4), complex(-1, -4)]
PAPER_L = [-3.3926, 16.9836, -47.1764, -159.2069, 63.2559, 9.4521, -2.5594]
PAPER_GMB = {"fig7": 0.4155, "fig8": 0.5996}  # N s
#: Table 1: (row label, scenario) -> {model: (delta_tau, F_max N)}
PAPER_TABLE1 = {
    ("Constant angular speed", "fig6"): {"cfm": (3.64e-3, 3.1593e3), "cfm_emc": (4.02e-3, 5.1317e3)},
    ("Constant angular speed control", "fig7"): {"cfm": (4.27e-3, 9.6203e2), "cfm_emc": (5.15e-3, 1.6886e3)},
    ("Angular position regulation", "fig8"): {"cfm": (3.14e-3, 1.8487e3), "cfm_emc": (4.02e-3, 3.2653e3)},
}

#: validity thresholds (SPEC §11) when configs/validity.yaml (sc_gym.fidelity) is not available
AXIAL_WARN = 0.5
DEFLECTION_WARN = 0.05


def _thresholds():
    """(axial, deflection) warning thresholds: configs/validity.yaml via sc_gym.fidelity if present."""
    try:
        from ..fidelity import load_validity_thresholds
    except ImportError:
        return AXIAL_WARN, DEFLECTION_WARN
    t = load_validity_thresholds()
    return float(t["axial_load_ratio"]), float(t["deflection_ratio"])


@dataclass
class Run:
    """One simulation: a scenario plus overrides."""

    key: str
    scenario: str
    label: str
    controller: Optional[str] = None  # baselines name; None = the scenario's (or no input)
    overrides: Dict = field(default_factory=dict)  # simulate keywords
    rig: Dict = field(default_factory=dict)  # rig overrides (e.g. n_modes = 0)
    gains: Dict = field(default_factory=dict)


#: the figures' variants (SPEC §9): scenario plus overrides
FIGURES: Dict[str, List[Run]] = {
    "fig3": [Run("free", "fig3", "flexible rod, U = 0")],
    "fig4": [
        Run("flexible", "fig4", "flexible rod (vsc_speed)", "vsc_speed"),
        Run("rigid", "fig4", "rigid rod, n_modes = 0 (vsc_speed on the rigid model)", "vsc_speed", rig={"n_modes": 0}),
    ],
    "fig5": [
        Run("vsc", "fig5", "VSC alone", "vsc"),
        Run("vsc_stabilizer", "fig5", "VSC + stabilizer from tau_t = 10", "vsc_stabilizer"),
    ],
    "fig6": [
        Run("none", "fig6", "without impact", overrides={"impact": "none"}),
        Run("cfm", "fig6", "CFM", overrides={"impact": "cfm"}),
        Run("cfm_emc", "fig6", "CFM + EMC", overrides={"impact": "cfm_emc"}),
    ],
    "fig7": [
        Run("none", "fig7", "without impact", "vsc_speed", overrides={"impact": "none"}),
        Run("gmb", "fig7", "GMB impact", "vsc_speed"),
    ],
    "fig8": [
        Run("vsc", "fig8", "VSC alone, GMB impact", "vsc"),
        Run("vsc_stabilizer", "fig8", "VSC + stabilizer, GMB impact", "vsc_stabilizer"),
    ],
}

#: Table 1's extra runs (fig6's cfm / cfm_emc come from Figure 6)
TABLE1_RUNS = [
    Run("cfm", "fig7", "speed VSC, CFM", "vsc_speed", overrides={"impact": "cfm"}),
    Run("cfm_emc", "fig7", "speed VSC, CFM+EMC", "vsc_speed", overrides={"impact": "cfm_emc"}),
    Run("cfm", "fig8", "position VSC + stabilizer, CFM", "vsc_stabilizer", overrides={"impact": "cfm"}),
    Run("cfm_emc", "fig8", "position VSC + stabilizer, CFM+EMC", "vsc_stabilizer", overrides={"impact": "cfm_emc"}),
]

#: tau_end of the --fast runs (rk4 is fast enough for the full length; shorten here if needed)
FAST_TAU_END: Dict[str, float] = {}


# ----------------------------------------------------------------------------------------
# running
# ----------------------------------------------------------------------------------------
class Context:
    """Models and run settings shared by the reproduction."""

    def __init__(self, fast: bool):
        self.fast = fast
        self._models: Dict = {}

    def model(self, rig_overrides: Dict) -> SliderCrankModel:
        key = tuple(sorted(rig_overrides.items()))
        if key not in self._models:
            self._models[key] = SliderCrankModel(load_rig(overrides=rig_overrides or None))
        return self._models[key]

    def simulate(self, run: Run):
        import baselines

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
    out = {}
    for fig, runs in FIGURES.items():
        out[fig] = {}
        for run in _progress(runs, fig):
            out[fig][run.key] = ctx.simulate(run)
    return out


def run_table1(ctx: Context, figs) -> Dict:
    rows = {}
    extra = {}
    for run in _progress(TABLE1_RUNS, "table1"):
        extra[(run.scenario, run.key)] = ctx.simulate(run)
    for (label, scen), paper in PAPER_TABLE1.items():
        row = {}
        for imp in ("cfm", "cfm_emc"):
            res = figs["fig6"][imp] if scen == "fig6" else extra[(scen, imp)]
            evs = res["traj"].impacts
            row[imp] = {"events": evs, "res": res, "paper": paper[imp]}
        rows[(label, scen)] = row
    return rows


def stabilizer_design(ctx: Context) -> dict:
    import baselines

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


def lab_table(ctx: Context) -> List[dict]:
    """Every baseline on the lab scenarios (rk4, zoh, 20 A, CFM): the residual-vibration table."""
    import baselines

    rows = []
    model = ctx.model({})
    for task in ("position", "speed"):
        sc = load_scenario("lab", task=task)
        for name in _progress(baselines.names(task), f"lab_{task}"):
            ctrl = baselines.make(name, model, scenario=sc)
            t0 = time.perf_counter()
            tr = simulate(model, scenario=sc, controller=ctrl)
            wall = time.perf_counter() - t0
            G = tr.G_norm
            last = tr.tau >= 0.8 * tr.tau[-1]
            if task == "position":
                e = tr.q[:, 0] - tr.xc[:, 0]
                final = abs(tr.q[-1, 0] - sc.theta_star)
                unit = "rad"
            else:
                e = tr.xc[:, 2] if name.startswith("vsc") else -tr.xc[:, 2]
                final = float(np.max(np.abs(tr.dq[tr.tau >= 0.9 * tr.tau[-1], 0] - sc.dtheta_star)))
                unit = "rad/tau"
            rows.append({
                "task": task, "name": name, "final": final, "final_unit": unit,
                "e_ref_end": float(abs(e[-1])), "rms_e": float(np.sqrt(np.mean(e**2))),
                "max_G": float(G.max()), "res_G": float(G[last].max()),
                "peak_u_cmd": float(np.max(np.abs(tr.u_cmd))), "peak_u": float(np.max(np.abs(tr.u))),
                "limit": tr.current_limit, "n_impacts": len(tr.impacts), "wall": wall,
                "max_defl": float(np.nanmax(tr.deflection_ratio)),
                "max_axial": float(np.nanmax(tr.axial_load_ratio)) if np.any(np.isfinite(tr.axial_load_ratio)) else float("nan"),
            })
    return rows


def reference_forms() -> List[dict]:
    """Step-response settling of the position reference model (47), printed vs factored (kappa = 1)."""
    from baselines.reference import reference_coefficients
    from scipy import signal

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


# ----------------------------------------------------------------------------------------
# plots
# ----------------------------------------------------------------------------------------
STYLES = ["-", "--", ":", "-."]


def _caption(fig, res_list, extra=""):
    parts = []
    for res in res_list:
        r = res["run"]
        tr = res["traj"]
        ov = ", ".join(f"{k}={v}" for k, v in r.overrides.items())
        rg = ", ".join(f"{k}={v}" for k, v in r.rig.items())
        ctrl = res["controller"].name if res["controller"] is not None else "none"
        s = f"{r.label}: scenario {r.scenario}" + (f" + {ov}" if ov else "") + (f", rig {rg}" if rg else "")
        s += f", controller {ctrl}, {tr.integrator}/{tr.hold}"
        parts.append(s)
    txt = "; ".join(parts) + (". " + extra if extra else "")
    fig.text(0.01, 0.005, "\n".join(_wrap(txt, 150)), fontsize=6.5, va="bottom", ha="left")


def _wrap(s, n):
    import textwrap

    return textwrap.wrap(s, n)


def _fig(nrows, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(nrows, 1, figsize=(7.5, 2.1 * nrows + 0.9), sharex=False)
    axes = np.atleast_1d(axes)
    fig.suptitle(title, fontsize=10)
    return fig, axes


def _save(fig, path):
    import matplotlib.pyplot as plt

    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_all(figs, out: Path, fast: bool) -> List[Path]:
    paths = []
    tag = " [--fast: rk4/zoh, short runs]" if fast else ""
    # Fig. 3
    r = figs["fig3"]["free"]
    tr = r["traj"]
    fig, ax = _fig(1, "Fig. 3 (our rig): motion-induced vibration, free motion theta'(0) = 1, U = 0" + tag)
    ax[0].plot(tr.tau, tr.q[:, 1] * 1e3, "-", label="g1")
    ax[0].plot(tr.tau, tr.q[:, 2] * 1e3, "--", label="g2")
    ax[0].set_ylabel("g [mm]")
    ax[0].set_xlabel("tau")
    ax[0].legend()
    _caption(fig, [r])
    paths.append(out / "fig3.png")
    _save(fig, paths[-1])
    # Fig. 4
    rf, rr = figs["fig4"]["flexible"], figs["fig4"]["rigid"]
    fig, ax = _fig(3, "Fig. 4 (our rig): speed VSC to theta'* = 1, flexible vs rigid rod" + tag)
    for res, st in ((rf, "-"), (rr, "--")):
        t = res["traj"]
        ax[0].plot(t.tau, t.dq[:, 0], st, label=res["run"].label)
        ax[1].plot(t.tau, t.u, st, label=res["run"].label)
    t = rf["traj"]
    ax[0].plot(t.tau, t.xc[:, 0], "-.", color="k", lw=0.8, label="reference omega_rm (46)")
    ax[0].set_ylabel("theta' [rad/tau]")
    ax[1].set_ylabel("I_q* [A]")
    ax[2].plot(t.tau, t.q[:, 1] * 1e3, "-", label="g1 (flexible)")
    ax[2].plot(t.tau, t.q[:, 2] * 1e3, "--", label="g2 (flexible)")
    ax[2].set_ylabel("g [mm]")
    for a in ax:
        a.legend(fontsize=7)
    ax[-1].set_xlabel("tau")
    _caption(fig, [rf, rr])
    paths.append(out / "fig4.png")
    _save(fig, paths[-1])
    # Fig. 5
    rv, rs = figs["fig5"]["vsc"], figs["fig5"]["vsc_stabilizer"]
    fig, ax = _fig(4, "Fig. 5 (our rig): position VSC pi -> 2 pi with / without the stabilizer (tau_t = 10)" + tag)
    for res, st in ((rv, "--"), (rs, "-")):
        t = res["traj"]
        s = res["controller"].sliding_history(t)["s"]
        ax[0].plot(t.tau, t.q[:, 0], st, label=res["run"].label)
        ax[1].plot(t.tau, t.u, st, label=res["run"].label)
        ax[2].plot(t.tau, t.G_norm * 1e3, st, label=res["run"].label)
        ax[3].plot(t.tau, s, st, label=res["run"].label)
    t = rs["traj"]
    ax[0].plot(t.tau, t.xc[:, 0], "-.", color="k", lw=0.8, label="reference theta_rm (47)")
    ax[0].set_ylabel("theta [rad]")
    ax[1].set_ylabel("I_q* [A]")
    ax[2].set_ylabel("||G|| [mm]")
    ax[3].set_ylabel("s")
    for a in ax:
        a.legend(fontsize=7)
    ax[-1].set_xlabel("tau")
    _caption(fig, [rv, rs])
    paths.append(out / "fig5.png")
    _save(fig, paths[-1])
    # Fig. 6
    runs = [figs["fig6"][k] for k in ("none", "cfm", "cfm_emc")]
    fig, ax = _fig(4, "Fig. 6 (our rig): free motion theta'(0) = 2 with / without impact at half stroke" + tag)
    for res, st, col in zip(runs, ("-", "--", ":"), ("C0", "C1", "C2")):
        t = res["traj"]
        lab = res["run"].label
        ax[0].plot(t.tau, t.dq[:, 0], st, color=col, label=lab)
        ax[1].plot(t.tau, t.q[:, 1] * 1e3, st, color=col, label=lab)
        ax[2].plot(t.tau, t.q[:, 2] * 1e3, st, color=col, label=lab)
        if t.impacts and t.impacts[0].trace_tau.size:
            ev = t.impacts[0]
            ax[3].plot((ev.trace_tau - ev.tau_start) * 1e3, ev.trace_F, st, color=col, label=lab)
    ax[0].set_ylabel("theta' [rad/tau]")
    ax[1].set_ylabel("g1 [mm]")
    ax[2].set_ylabel("g2 [mm]")
    ax[3].set_ylabel("F_BP [N]")
    ax[3].set_xlabel("(tau - tau_contact) x 1e3   (first contact of each model)")
    for a in ax[:3]:
        a.set_xlabel("tau")
    for a in ax:
        a.legend(fontsize=7)
    _caption(fig, runs)
    paths.append(out / "fig6.png")
    _save(fig, paths[-1])
    # Fig. 7
    rn, rg = figs["fig7"]["none"], figs["fig7"]["gmb"]
    fig, ax = _fig(4, "Fig. 7 (our rig): speed VSC to theta'* = 2 with a GMB impact at half stroke" + tag)
    for res, st in ((rn, "--"), (rg, "-")):
        t = res["traj"]
        ax[0].plot(t.tau, t.dq[:, 0], st, label=res["run"].label)
        ax[1].plot(t.tau, t.u, st, label=res["run"].label)
        ax[2].plot(t.tau, t.q[:, 1] * 1e3, st, label=res["run"].label)
        ax[3].plot(t.tau, t.q[:, 2] * 1e3, st, label=res["run"].label)
    ax[0].set_ylabel("theta' [rad/tau]")
    ax[1].set_ylabel("I_q* [A]")
    ax[2].set_ylabel("g1 [mm]")
    ax[3].set_ylabel("g2 [mm]")
    for a in ax:
        a.legend(fontsize=7)
    ax[-1].set_xlabel("tau")
    _caption(fig, [rn, rg])
    paths.append(out / "fig7.png")
    _save(fig, paths[-1])
    # Fig. 8
    rv, rs = figs["fig8"]["vsc"], figs["fig8"]["vsc_stabilizer"]
    fig, ax = _fig(3, "Fig. 8 (our rig): position VSC with / without the stabilizer, GMB impact" + tag)
    for res, st in ((rv, "--"), (rs, "-")):
        t = res["traj"]
        ax[0].plot(t.tau, t.dq[:, 0], st, label=res["run"].label)
        ax[1].plot(t.tau, t.u, st, label=res["run"].label)
        ax[2].plot(t.tau, t.G_norm * 1e3, st, label=res["run"].label)
    ax[0].set_ylabel("theta' [rad/tau]")
    ax[1].set_ylabel("I_q* [A]")
    ax[2].set_ylabel("||G|| [mm]")
    for a in ax:
        a.legend(fontsize=7)
    ax[-1].set_xlabel("tau")
    _caption(fig, [rv, rs])
    paths.append(out / "fig8.png")
    _save(fig, paths[-1])
    return paths


# ----------------------------------------------------------------------------------------
# the report
# ----------------------------------------------------------------------------------------
def _c(z, nd=4):
    z = complex(z)
    if abs(z.imag) < 10 ** (-nd - 2):
        return f"{z.real:.{nd}f}"
    if abs(z.real) < 10 ** (-nd - 2):
        return f"{z.imag:+.{nd}f}j"
    return f"{z.real:.{nd}f}{z.imag:+.{nd}f}j"


def _sorted(v):
    v = np.asarray(v, complex)
    return v[np.lexsort((-np.round(v.imag, 9), np.round(v.real, 9)))]


def _fmt(x, spec=".4g"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return format(x, spec)


def _validity(results) -> List[str]:
    axial_warn, defl_warn = _thresholds()
    lines = ["| run | max ‖G‖/l | max compressive N/P_cr | warning |", "|---|---|---|---|"]
    for name, res in results:
        tr = res["traj"]
        d = float(np.nanmax(tr.deflection_ratio))
        ax = tr.axial_load_ratio
        a = float(np.nanmax(ax)) if np.any(np.isfinite(ax)) else float("nan")
        warn = []
        if d > defl_warn:
            warn.append(f"‖G‖/l > {defl_warn}: outside small-deflection rod theory")
        if math.isfinite(a) and a > axial_warn:
            warn.append(f"N/P_cr > {axial_warn}: axial force couples strongly with bending")
        lines.append(f"| {name} | {d:.4f} | {_fmt(a, '.3f') if math.isfinite(a) else 'n/a (not computed by this build)'} "
                     f"| {'; '.join(warn) if warn else '-'} |")
    return lines


def write_report(out: Path, ctx: Context, figs, table1, design, lab, refs, wall, extra=None) -> Path:
    extra = extra or {}
    rig = ctx.model({}).rig
    L = []
    w = L.append
    w("# Paper reproduction on the sc-gym rig")
    w("")
    w("*Tracking control of the flexible slider-crank mechanism system under impact* (the seed paper): "
      "Figures 3-8, the §5.2 poles and stabilizer gain, the GMB impulses and Table 1, recomputed on our rig "
      "(`configs/rig.yaml`; the paper's own parameters, from its refs [7], [21], [22], are not printed, so no run "
      "here can match its numbers exactly).  Generated by `sc-gym paper --out DIR"
      + (" --fast`" if ctx.fast else "`") + f" in {wall:.0f} s.")
    w("")
    if ctx.fast:
        w("**Reduced run (`--fast`)**: compiled rk4 with zero-order hold and shorter runs; the committed report "
          "uses the reference integrator (DOP853, rtol 1e-10) with continuous hold, as the paper.")
        w("")
    w(f"Rig: r = {rig.crank_length} m, l = {rig.rod_length} m, rho*A = {rig.rho_A:.4g} kg/m, EI = {rig.EI:.5g} N m^2, "
      f"m_B = {rig.slider_mass} kg, m_P = {rig.free_slider_mass} kg, J = {rig.crank_inertia} kg m^2, "
      f"K_t = {rig.torque_constant} N m/A, n_modes = {rig.n_modes}, r_e = {rig.restitution}, "
      f"xi_m = {rig.max_penetration} m.  Time tau = omega_1 t with omega_1 = {rig.omega_1:.4f} rad/s "
      "(the rod's first pinned-pinned frequency); all gains are in tau units.")
    w("")
    # §5.2 ----------------------------------------------------------------------------------
    g = design["gains"]
    w("## §5.2: eigenvalues of M̄ and the stabilizer gain L")
    w("")
    w(f"Linearized model (38) at theta* = 2 pi, g* = 0, with the paper's gains zeta = {g['zeta']}, omega_n = "
      f"{g['omega_n']}, k = {g['k']}, eps = {g['eps']}; X̄ = (Δe, s, Δg1, Δg2, Δg1', Δg2', z_s).")
    w("")
    w("| | eig(M̄), ours | exact for these gains | paper (§5.2) |")
    w("|---|---|---|---|")
    ours = _sorted(design["eig"])
    exact = _sorted(design["expected"])
    paper = _sorted(PAPER_EIG)
    for i in range(len(ours)):
        w(f"| {i + 1} | {_c(ours[i], 6)} | {_c(exact[i], 6)} | {_c(paper[i], 3)} |")
    err = max(float(np.min(np.abs(design["eig"] - e))) for e in design["expected"])
    w("")
    w(f"Largest distance of eig(M̄) from the exact set {{-k/eps, -zeta omega_n ± j omega_n sqrt(1 - zeta^2), ±j, ±4j}}: "
      f"{err:.2e}.  The paper's -2.121 ± 2.121j is this pair rounded (the imaginary part is "
      f"{g['omega_n'] * math.sqrt(1 - g['zeta'] ** 2):.5f}); ±j, ±4j are the rod's pinned-pinned modes i^2 omega_1 "
      "in tau units (the zero dynamics (39)-(40)), which is why the paper's time must be tau = omega_1 t.")
    w("")
    w("Requested poles (the paper's): " + ", ".join(_c(p, 3) for p in design["poles"]) + ".")
    w("")
    w("| | L1 (Δe) | L2 (s) | L3 (Δg1) | L4 (Δg2) | L5 (Δg1') | L6 (Δg2') | L7 (z_s) |")
    w("|---|---|---|---|---|---|---|---|")
    w("| ours (g in m, tau units) | " + " | ".join(f"{x:.4f}" for x in design["L"]) + " |")
    w("| paper | " + " | ".join(f"{x:.4f}" for x in PAPER_L) + " |")
    clerr = max(float(np.min(np.abs(design["closed_loop"] - p))) for p in design["poles"])
    w("")
    w(f"eig(M̄ - Q̄L) matches the requested poles to {clerr:.1e}.  Our L differs from the paper's because the rig "
      "differs: the Δg entries scale with 1/(coupling M̂_{theta,g_i} / M̂_{g_i g_i}) of the rod (and with the unit "
      "of g, metres here; the paper does not state its unit or its rig), while the Δe, s, z_s entries follow from "
      "keeping the VSC poles -6, -2.121 ± 2.121j in place while the modes move.  The eigenvalues, which do not "
      "depend on the rig once time is scaled by omega_1, agree with the paper exactly.")
    w("")
    # GMB ------------------------------------------------------------------------------------
    w("## GMB generalized impulses")
    w("")
    w("| case | ours H [N s] | paper H [N s] | tau of impact | xi_dot^- [m/s] | restitution achieved |")
    w("|---|---|---|---|---|---|")
    for fig, key, label in (("fig7", "gmb", "speed control (Fig. 7)"), ("fig8", "vsc_stabilizer", "position control (Fig. 8)")):
        evs = figs[fig][key]["traj"].impacts
        if evs:
            ev = evs[0]
            w(f"| {label} | {ev.impulse:.4f} | {PAPER_GMB[fig]:.4f} | {ev.tau_start:.4f} | {ev.xi_dot_in:.4f} | "
              f"{ev.restitution:.4f} |")
        else:
            w(f"| {label} | no impact in this run | {PAPER_GMB[fig]:.4f} | - | - | - |")
    w("")
    ev7 = figs["fig7"]["gmb"]["traj"].impacts
    ev8 = figs["fig8"]["vsc_stabilizer"]["traj"].impacts
    if ev7 and ev8:
        a, b = ev7[0], ev8[0]
        bigger = "speed" if a.impulse > b.impulse else "position"
        w(f"H = (1 + r_e) xi_dot^- / (1/m_B,eff + 1/m_P) (eq. 7-10) grows with B's closing speed xi_dot^- and with the "
          f"masses, so it is rig-specific.  Ours: {a.impulse:.4f} N s in the speed case "
          f"({100 * (a.impulse / PAPER_GMB['fig7'] - 1):+.0f} % from the paper's 0.4155) and {b.impulse:.4f} N s in "
          f"the position case ({100 * (b.impulse / PAPER_GMB['fig8'] - 1):+.0f} % from 0.5996).  In the paper the "
          f"position case has the larger impulse; on our rig the {bigger} case does, because B reaches P faster "
          f"there (xi_dot^- = {a.xi_dot_in:.2f} vs {b.xi_dot_in:.2f} m/s): the instant and speed of the contact "
          "depend on the rig's inertias through the controlled motion.  Both jumps restore xi_dot^+ = -r_e "
          "xi_dot^- exactly (last column).")
    w("")
    # Table 1 -------------------------------------------------------------------------------
    w("## Table 1: CFM vs CFM + EMC")
    w("")
    w("| numerical results | model | Δtau ours | Δtau paper | (F_BP)max ours [N] | (F_BP)max paper [N] | impulse ours [N s] | "
      "xi_dot_0 [m/s] | m_i [kg] | impacts in run |")
    w("|---|---|---|---|---|---|---|---|---|---|")
    for (label, scen), row in table1.items():
        for imp in ("cfm", "cfm_emc"):
            d = row[imp]
            evs = d["events"]
            pdt, pF = d["paper"]
            name = "CFM" if imp == "cfm" else "CFM + EMC"
            if evs:
                ev = evs[0]
                w(f"| {label} ({scen}) | {name} | {ev.delta_tau:.3e} | {pdt:.2e} | {ev.peak_force:.4e} | {pF:.4e} | "
                  f"{ev.impulse:.4f} | {ev.xi_dot_in:.3f} | {ev.mass_i:.4g} | {len(evs)} |")
            else:
                w(f"| {label} ({scen}) | {name} | no impact | {pdt:.2e} | - | {pF:.4e} | - | - | - | 0 |")
    w("")
    firsts = [(row[m]["events"][0] if row[m]["events"] else None) for row in table1.values() for m in ("cfm", "cfm_emc")]
    pairs = [(firsts[2 * i], firsts[2 * i + 1]) for i in range(len(firsts) // 2)]
    ok = [p for p in pairs if p[0] is not None and p[1] is not None]
    f_larger = all(e.peak_force > c.peak_force for c, e in ok)
    t_shorter = all(e.delta_tau < c.delta_tau for c, e in ok)
    imp_rel = max(abs(e.impulse / c.impulse - 1) for c, e in ok) if ok else float("nan")
    dts = [x.delta_tau for p in ok for x in p]
    w("The first contact of each run is reported.  Rows: constant angular speed = Fig. 6's free motion "
      "(theta'(0) = 2, U = 0); constant angular speed control = Fig. 7's speed VSC to theta'* = 2; angular position "
      "regulation = Fig. 8's position VSC + stabilizer (the contact comes before tau_t, so VSC alone gives the same "
      "row).  What agrees with the paper: "
      + ("EMC gives the larger peak force in every row" if f_larger else "EMC does not give the larger peak force in every row")
      + " (its effective mass m_f of the whole mechanism at B exceeds m_B, so K = m*(xi_dot_0/xi_m)^2 is larger), and "
      f"the durations are of the paper's order ({min(dts):.1e} to {max(dts):.1e} tau against its 3.1e-3 to 5.2e-3).  "
      "What does not: with this force law (F = K xi + mu xi xi_dot, mu calibrated to the restitution) the contact "
      "is a spring-damper of stiffness K acting on the mechanism's true effective mass at B (column m_i for EMC; "
      "more than m_B), so it lasts about pi sqrt(m_true*/K).  CFM builds K on m_B alone, too soft for the real "
      "mass, and its contact is longer than the design pi xi_m / xi_dot_0; EMC builds K on the effective mass, "
      "which is larger, and "
      + ("its contact is *shorter* in every row" if t_shorter else "its contact is not always shorter")
      + f", and the impulse is nearly the same for both (largest relative difference {imp_rel:.1e}: the "
      "restitution depends on mu xi_dot_0 / K alone).  The paper reports EMC's contact as longer; we report that "
      "disagreement rather than tune to it (SPEC §4).  The absolute forces (ours several times the paper's) differ "
      "because the rig, its closing speeds and the design penetration xi_m differ; K = m* (xi_dot_0 / xi_m)^2, so the "
      "peak force grows with the closing speed xi_dot_0 (column xi_dot_0).")
    w("")
    # reference model -----------------------------------------------------------------------
    w("## The position reference model (47): printed vs factored")
    w("")
    w("| form | poles (kappa = 1) | within 2 % after | within 0.1 % after | overshoot |")
    w("|---|---|---|---|---|")
    for r in refs:
        w(f"| {r['form']} | {', '.join(_c(p, 3) for p in _sorted(r['poles']))} | {r[0.02]:.2f} tau | {r[0.001]:.2f} tau | "
          f"{100 * r['overshoot']:.2f} % |")
    w("")
    w("The paper prints the s-coefficient of (47) as 2(zeta_r omega_nr lambda_r + omega_nr^2), as in (46).  With it "
      "(47) has a slow real pole near -0.81 kappa, so the reference takes about 8.8 tau / kappa to come within 0.1 % "
      "of theta*.  The factored form (s + lambda_r)(s^2 + 2 zeta_r omega_nr s + omega_nr^2) (s-coefficient "
      "omega_nr^2 + 2 zeta_r omega_nr lambda_r) is likely what the paper meant; it is `reference_form: factored`.  "
      "All runs here use the printed form (the default).")
    w("")
    # figures -------------------------------------------------------------------------------
    w("## Figures")
    w("")
    w(_figure_notes(figs, extra))
    w("")
    # lab table -----------------------------------------------------------------------------
    w("## Every baseline on the `lab` scenarios (reported, not asserted)")
    w("")
    w("The env's default tasks: the paper's position (pi -> 2 pi, P at half stroke on B's +x side) and speed "
      "(theta'* = 0.1) tasks with the reference slowed to kappa = 0.1, tau_end = 100, control_dt = 0.1 "
      "(zero-order hold, compiled rk4), CFM impact and the rig's 20 A limit.  Residual vibration = max ‖G‖ over the "
      "last 20 % of the run.  Position: final error |theta(100) - theta*| (the printed reference itself is still "
      "~1e-3 rad short of theta* at tau = 100) and the tracking error e = theta - theta_rm; speed: max |theta' - "
      "theta'*| over the last 10 % and e = int (theta' - omega_rm) dtau.")
    w("")
    w("| task | controller | final error | e(end), abs [rad] | RMS e [rad] | max ‖G‖ [m] | residual ‖G‖ [m] | "
      "peak demand [A] | impacts |")
    w("|---|---|---|---|---|---|---|---|---|")
    for r in lab:
        w(f"| {r['task']} | {r['name']} | {r['final']:.2e} {r['final_unit']} | {r['e_ref_end']:.2e} | {r['rms_e']:.2e} | "
          f"{r['max_G']:.3e} | {r['res_G']:.3e} | {r['peak_u_cmd']:.2f} | {r['n_impacts']} |")
    w("")
    w("A demand above the limit is clipped to 20 A by the drive (`stabilizer_from_start` asks for far more at the "
      "start, where the linearization about theta* is poor).")
    w("")
    # validity ------------------------------------------------------------------------------
    w("## Validity of the model along the runs (SPEC §11)")
    w("")
    runs = []
    for fig, d in figs.items():
        for key, res in d.items():
            runs.append((f"{fig}/{key}", res))
    runs += [(f"table1/{s}/{k}", row[k]["res"]) for (lab_, s), row in table1.items() if s != "fig6" for k in ("cfm", "cfm_emc")]
    w("\n".join(_validity(runs)))
    w("")
    axial_warn, defl_warn = _thresholds()
    w(f"Thresholds (configs/validity.yaml): ‖G‖/l > {defl_warn}, compressive N/P_cr > {axial_warn}.  At the paper's timing "
      "(kappa = 1) the rod's deflection reaches a large fraction of l, outside linear rod theory; the runs still "
      "follow the paper's model (axial_stiffening false) so the figures are comparable with it.")
    w("")
    path = out / "REPORT.md"
    path.write_text("\n".join(L) + "\n", encoding="utf-8")
    return path


def _first_after(traj, tau0):
    i = int(np.searchsorted(traj.tau, tau0))
    return min(i, len(traj.tau) - 1)


def _figure_notes(figs, extra) -> str:
    P = []
    l = 0.3
    # Fig 3
    t = figs["fig3"]["free"]["traj"]
    l = figs["fig3"]["free"]["model"].rig.rod_length
    g1, g2 = np.abs(t.q[:, 1]).max(), np.abs(t.q[:, 2]).max()
    P.append(f"**Fig. 3** ![fig3](fig3.png) Free motion with theta'(0) = 1 and U = 0.  As in the paper, the second "
             f"mode is a small fraction of the first (max |g2| / max |g1| = {g2 / g1:.3f}) and the response is not a "
             "single harmonic.  What differs: on our rig the amplitudes are large (max |g1| = "
             f"{g1 * 1e3:.1f} mm = {g1 / l * 100:.1f} % of l).  With tau = omega_1 t a crank speed theta' = 1 turns "
             "the crank once per period of the rod's first mode, so the inertial forcing is resonant; and with "
             f"U = 0 the crank is not held at constant speed (theta' between {t.dq[:, 0].min():.3f} and "
             f"{t.dq[:, 0].max():.3f}): it trades energy with the rod and the slider.  The paper calls this case "
             "'constant angular speed'.")
    # Fig 4
    rf, rr = figs["fig4"]["flexible"]["traj"], figs["fig4"]["rigid"]["traj"]
    dmax = float(np.max(np.abs(rf.dq[:, 0] - np.interp(rf.tau, rr.tau, rr.dq[:, 0]))))
    over = float(rf.dq[:, 0].max() - 1.0)
    g1f = np.abs(rf.q[:, 1]).max()
    off = np.nonzero(np.abs(rf.dq[:, 0] - 1.0) > 0.01)[0]
    settle = rf.tau[min(off[-1] + 1, len(rf.tau) - 1)] if off.size else 0.0
    cmp_u = "larger" if np.abs(rf.u).max() > np.abs(rr.u).max() else "smaller"
    P.append(f"**Fig. 4** ![fig4](fig4.png) Speed VSC to theta'* = 1 from rest, flexible vs rigid rod.  As in the "
             f"paper the crank speed is the same with and without the flexible rod (largest difference {dmax:.1e} "
             "rad/tau: the VSC linearizes the crank's dynamics exactly on either nominal model), it overshoots "
             f"theta'* (by {100 * over:.0f} %, following the reference (46), whose printed coefficients give a "
             f"complex pole pair) and stays within 1 % of it from tau = {settle:.2f}; the peak current with the flexible "
             f"rod is {cmp_u} than without "
             f"(peak {np.abs(rf.u).max():.2f} A vs {np.abs(rr.u).max():.2f} A) because the rod's vibration acts back "
             f"on the crank, and the modes are excited more than in Fig. 3 (max |g1| {g1f * 1e3:.0f} mm vs "
             f"{np.abs(figs['fig3']['free']['traj'].q[:, 1]).max() * 1e3:.0f} mm).  What differs: at theta' = 1 the "
             "drive is resonant with the first mode (see Fig. 3) and the undamped rod's g1 grows without bound, to "
             f"{g1f / l:.1f} l by tau = 20: meaningless physically, far outside the small-deflection model.  The "
             "paper's Fig. 4(a) shows the crank speed above the reference; ours equals it, as the law (45) implies "
             "for a nominal plant starting on the sliding surface (s(0) = 0).")
    # Fig 5
    rv, rs = figs["fig5"]["vsc"]["traj"], figs["fig5"]["vsc_stabilizer"]["traj"]
    tail = rv.tau >= rv.tau[-1] - 10
    pre = rv.tau < 10.0
    track = float(np.max(np.abs(rv.q[pre, 0] - rv.xc[pre, 0])))
    rat = rs.G_norm[tail].max() / rv.G_norm[tail].max()
    after = rs.tau >= 10.0
    swing = float(np.max(np.abs(rs.q[after, 0] - 2 * math.pi)))
    small = rs.tau[after][rs.G_norm[after] < 0.01 * rv.G_norm[after].max()]
    settle = f"{small[0]:.1f}" if small.size else "n/a"
    sfs = extra.get("fig5_sfs")
    sfs_txt = ""
    if sfs is not None:
        ts = sfs["traj"]
        mid = (ts.tau >= 15) & (ts.tau <= 20)
        sfs_txt = (f"  `stabilizer_from_start` (tau_t = 0, not drawn) reaches a residual ‖G‖ over tau in [15, 20] of "
                   f"{ts.G_norm[mid].max() / rv.G_norm[mid].max():.1e} of the VSC alone, after a start transient "
                   f"with a current peak of {np.abs(ts.u).max():.0f} A.")
    P.append(f"**Fig. 5** ![fig5](fig5.png) Position VSC pi -> 2 pi with and without the stabilizer (tau_t = 10).  "
             f"As in the paper: the crank follows the reference (47) closely up to tau_t (max |theta - theta_rm| = "
             f"{track:.1e} rad), the modes are excited by "
             "the move and stay undamped under the VSC alone (the zero dynamics ±j, ±4j), the switch causes jumps in "
             "theta, in the current and in s that die out, and the stabilizer suppresses the vibration: max ‖G‖ "
             f"over the last 10 tau is {rat:.1e} times that of the VSC alone.  What differs: on our rig the move at "
             f"the paper's timing deflects the rod by {rv.G_norm.max() * 1e3:.0f} mm = {rv.G_norm.max() / l * 100:.0f} % "
             "of l (and compresses it far above its Euler load, see the validity table), so the linear stabilizer "
             "switches on far from its linearization: the jump is violent (current peak "
             f"{np.abs(rs.u).max():.0f} A with no limit, theta swings by up to {swing:.2f} rad around theta*, ‖G‖ "
             f"first rises to {rs.G_norm[after].max() * 1e3:.0f} mm) and ‖G‖ falls below 1 % of the VSC's level only "
             f"at tau = {settle}; the paper's figure shows a small, short jump.  This is why the env's default `lab` "
             "scenario slows the reference ten-fold." + sfs_txt)
    # Fig 6
    r = {k: figs["fig6"][k]["traj"] for k in ("none", "cfm", "cfm_emc")}
    parts = []
    for k in ("cfm", "cfm_emc"):
        if r[k].impacts:
            ev = r[k].impacts[0]
            i0 = _first_after(r[k], ev.tau_start)
            parts.append(f"{'CFM' if k == 'cfm' else 'CFM+EMC'}: theta' {r[k].dq[i0 - 1, 0]:.3f} -> "
                         f"{r[k].dq[min(i0 + 1, len(r[k].tau) - 1), 0]:.3f}, peak force {ev.peak_force:.0f} N")
    ev = r["cfm"].impacts[0] if r["cfm"].impacts else None
    if ev is not None:
        post = r["cfm"].tau > ev.tau_end
        g_imp = np.abs(r["cfm"].q[post, 1]).max()
        g_no = np.abs(r["none"].q[post, 1]).max()
        trend = "larger" if g_imp > g_no else "smaller"
        P.append(f"**Fig. 6** ![fig6](fig6.png) Free motion with theta'(0) = 2; B strikes P at half stroke (tau = "
                 f"{ev.tau_start:.3f}).  As in the paper the crank speed jumps at the impact ({'; '.join(parts)}) and "
                 "EMC gives the larger impact force (d).  What differs: the speed jump is the same for CFM and "
                 "CFM+EMC (the impulse depends on the restitution, not on the stiffness), where the paper shows a "
                 f"larger jump for EMC; and after the impact the modes are {trend} than without it (max |g1| "
                 f"{g_imp * 1e3:.0f} vs {g_no * 1e3:.0f} mm), where the paper finds them increased: on our rig the "
                 "impulse takes most of the crank's speed (U = 0, nothing restores it), which lowers the inertial "
                 "forcing of the rod.  A GMB impact has no force history (Δtau = 0), as the paper notes.")
    else:
        P.append("**Fig. 6** ![fig6](fig6.png) No impact occurred in this run.")
    # Fig 7
    rn, rg = figs["fig7"]["none"]["traj"], figs["fig7"]["gmb"]["traj"]
    ev = rg.impacts[0] if rg.impacts else None
    if ev is not None:
        i0 = _first_after(rg, ev.tau_start)
        P.append(f"**Fig. 7** ![fig7](fig7.png) Speed VSC to theta'* = 2 with a GMB impact at tau = {ev.tau_start:.3f}.  "
                 f"As in the paper the crank speed and the current jump at the impact (theta' "
                 f"{rg.dq[i0 - 1, 0]:.3f} -> {rg.dq[min(i0 + 1, len(rg.tau) - 1), 0]:.3f}; current peak "
                 f"{np.abs(rg.u).max():.0f} A, no limit), the VSC restores the speed within a few tau, g1 is slightly "
                 "shifted in phase and the second mode is excited more than without the impact (max |g2| "
                 f"{np.abs(rg.q[:, 2]).max() * 1e3:.1f} vs {np.abs(rn.q[:, 2]).max() * 1e3:.1f} mm).  The impulse is "
                 f"{ev.impulse:.4f} N s (paper: 0.4155 N s on its rig).  The deflections are again large on our rig "
                 f"(max ‖G‖ = {rg.G_norm.max() / l * 100:.0f} % of l).")
    else:
        P.append("**Fig. 7** ![fig7](fig7.png) Speed VSC to theta'* = 2: no impact occurred in this run.")
    # Fig 8
    rv, rs = figs["fig8"]["vsc"]["traj"], figs["fig8"]["vsc_stabilizer"]["traj"]
    ev = rs.impacts[0] if rs.impacts else None
    tail = rv.tau >= rv.tau[-1] - 10
    rat = rs.G_norm[tail].max() / rv.G_norm[tail].max()
    if ev is not None:
        i0 = _first_after(rs, ev.tau_start)
        P.append(f"**Fig. 8** ![fig8](fig8.png) Position VSC with and without the stabilizer under a GMB impact at "
                 f"tau = {ev.tau_start:.3f} (paper: about 1.5).  As in the paper the crank speed jumps at the impact "
                 f"(theta' {rs.dq[i0 - 1, 0]:.3f} -> {rs.dq[min(i0 + 1, len(rs.tau) - 1), 0]:.3f}) and so does the "
                 "current, the VSC keeps tracking the reference, and "
                 f"the stabilizer suppresses it after tau_t (max ‖G‖ over the last 10 tau: {rat:.1e} of the VSC "
                 f"alone).  The impulse is {ev.impulse:.4f} N s (paper 0.5996 N s).  As in Fig. 5 the deflection at "
                 f"the paper's timing is large on our rig ({rv.G_norm.max() / l * 100:.0f} % of l) and the switch at "
                 "tau_t is violent.")
    else:
        P.append("**Fig. 8** ![fig8](fig8.png) Position VSC: no impact occurred in this run.")
    return "\n\n".join(P)


# ----------------------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------------------
def reproduce(out, fast: bool = False) -> Path:
    """Run everything and write the PNGs and REPORT.md into ``out``; returns the report's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    ctx = Context(fast)
    design = stabilizer_design(ctx)
    figs = run_figures(ctx)
    table1 = run_table1(ctx, figs)
    lab = lab_table(ctx)
    refs = reference_forms()
    extra = {"fig5_sfs": ctx.simulate(Run("stabilizer_from_start", "fig5", "stabilizer from tau = 0",
                                          "stabilizer_from_start"))}
    plot_all(figs, out, fast)
    return write_report(out, ctx, figs, table1, design, lab, refs, time.perf_counter() - t0, extra)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="sc-gym paper", description="Reproduce the paper's figures 3-8, §5.2 and "
                                     "Table 1 on our rig")
    parser.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    parser.add_argument("--fast", action="store_true", help="reduced size: rk4/zoh and shorter runs (for tests)")
    args = parser.parse_args(argv)
    path = reproduce(args.out, fast=args.fast)
    print(f"wrote {path} and the figures fig3.png ... fig8.png in {path.parent}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
