"""Cross-check of the reduced model against an independent, geometrically nonlinear FE model (docs/fidelity.md).

Run ``python bench/fe_crosscheck.py [--out results/fidelity] [--elements 8 16 32] [--no-validity]``
(needs the ``bench`` extra: ``pip install -e ".[bench]"``, i.e. Exudyn).  It writes
``fe_crosscheck.png`` (overlay of the midspan deflection), ``fe_crosscheck.json`` and
``fe_crosscheck.md`` (the tables) into ``--out`` and prints the tables.  About one minute on one
core.

The motions (crank prescribed, rod initially straight and at rest, no impact)
---------------------------------------------------------------------------
* ``ramp``: the docs/fidelity.md ramp to Omega = 0.25 rad/tau with T = 5, over 20 tau
  (``sc_gym.physics.fidelity.ramp_profile``).
* ``lab``: the crank follows theta_rm of the ``lab`` position task over 100 tau: the 3rd-order
  reference model (47) with the printed coefficients,
  theta''' + (2 zeta w + lam) theta'' + 2 (zeta w lam + w^2) theta' + w^2 lam theta = w^2 lam theta*,
  zeta = 0.707, w = 2.828 kappa, lam = 2 kappa, kappa = 0.1, theta* = 2 pi, theta(0) = pi,
  theta'(0) = theta''(0) = 0, solved here as a small ODE (SciPy DOP853, rtol = atol = 1e-12, dense
  output), independent of ``baselines``.  (The lab task's impact on P is not part of this check:
  it is a check of the rod's motion-induced deflection.)

Our model: ``sc_gym.simulation.simulate(model, theta_profile=f, integrator="rk4", dt=0.02)`` on the rig of
``configs/rig.yaml`` (n_modes = 2 unless stated), with ``axial_stiffening`` false (the paper's
model) and true; its midspan deflection relative to the chord is w(l/2) = g1 - g3 + g5 - ...

The FE model (Exudyn, https://github.com/jgerstmayr/EXUDYN, from PyPI)
-------------------------------------------------------------------
* Element: ``ObjectANCFCable2D``, the planar ANCF cable (Bernoulli-Euler) element with two
  ``NodePoint2DSlope1`` nodes (position and slope vector: cubic Hermite centreline), geometrically
  exact strain measures (axial strain |r'| - 1 and the curvature), axial force EA eps, bending
  moment EI kappa, consistent mass, Gauss integration of order 9 (axial) and 5 (bending).  No
  damping.  EA = E b t = 2.0e6 N, EI = E b t^3 / 12 = 0.04167 N m^2, rhoA = 0.0785 kg/m, l = 0.30 m:
  the rig's rod, N equal elements (8, 16, 32: the mesh convergence), initially straight along the
  chord from A(0) to B(0) and stress free.
* Crank pin A (pin joint): the first node's x and y are prescribed to r (cos theta(t), sin theta(t))
  by two ``ObjectConnectorCoordinate`` constraints with ``offsetUserFunction`` (and its time
  derivative); its slope is free, so the joint transmits no moment.
* Slider B (pin joint on a frictionless guide): the last node's y is held at 0 by a coordinate
  constraint; x and the slope are free.  The slider mass m_B = 0.03 kg is an
  ``ObjectMassPoint2D`` on that node.
* No gravity (the rig is horizontal), no contact.
* Solver: Exudyn's implicit generalized-alpha integrator (index-3 constraints), spectral radius
  rho_inf = 0.9 (light numerical damping of the unresolved highest FE modes), fixed step
  h = 0.02 tau / omega_1 = 2.5e-4 s (314 steps per period of mode 1, 79 of mode 2), full Newton,
  relative / absolute tolerance 1e-8 / 1e-6, output every step.  A run of the finest mesh at h / 2
  checks the time-step convergence.
* Midspan deflection relative to the chord: the middle node (the material point at arc length
  l / 2), its distance from the line through the end nodes A, B along the chord normal
  e2 = (-c_y, c_x), c = (B - A) / |B - A| (our model's e2 = (sin phi, cos phi)).

Where each model holds: the ramp for Omega = 0.1 ... 0.75 (16 elements, 20 tau) against the
validity figures of our run.

Figure of merit: max over the run of |w_ours(tau) - w_FE(tau)| as a percentage of max |w_FE|,
against the finest mesh.  Targets (issue 4): <= 5 % for the ramp and <= 6 % for the lab
trajectory with axial_stiffening true.

Validity (``--no-validity`` skips it): the validity figures (max N/P_cr, max ||G||/l) of every
paper-figure run of ``sc_gym.apps.paper.FIGURES`` (each scenario with its controller, the paper's
reference integrator and continuous hold), of the ``lab`` and ``paper`` env scenarios with their
default controllers, and of the two prescribed motions above.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import sc_gym
from sc_gym.physics import fidelity

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------------------
# prescribed motions
# ----------------------------------------------------------------------------------------
def ramp_motion():
    return fidelity.ramp_profile(0.25, 5.0)


def lab_reference_motion(tau_end: float = 100.0):
    """theta_rm of the lab position task: the printed 3rd-order reference model (47)."""
    sc = sc_gym.load_scenario("lab")
    kappa = sc.reference_time_scale
    zeta, wn, lam = 0.707, 2.828 * kappa, 2.0 * kappa
    a2 = 2 * zeta * wn + lam
    a1 = 2 * (zeta * wn * lam + wn**2)
    a0 = wn**2 * lam
    th_star = sc.theta_star

    def rhs(t, x):
        return [x[1], x[2], a0 * th_star - a0 * x[0] - a1 * x[1] - a2 * x[2]]

    sol = solve_ivp(rhs, (0.0, tau_end + 1.0), [sc.theta0, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=True)
    dense = sol.sol

    def f(tau):
        v = dense(tau)
        if np.ndim(tau) == 0:
            return float(v[0]), float(v[1]), float(v[2])
        return v[0], v[1], v[2]

    return f


# ----------------------------------------------------------------------------------------
# our model
# ----------------------------------------------------------------------------------------
def midspan_ours(rig, f, tau_end, axial, n_modes=None, dt=0.02):
    over = {"axial_stiffening": bool(axial)}
    if n_modes is not None:
        over["n_modes"] = int(n_modes)
    m = sc_gym.SliderCrankModel(rig.replace(**over))
    tr = sc_gym.simulation.simulate(m, tau_end=tau_end, theta_profile=f, integrator="rk4", dt=dt)
    sgn = np.sin(np.arange(1, m.n_modes + 1) * np.pi / 2)
    return tr.tau, tr.g @ sgn, tr


# ----------------------------------------------------------------------------------------
# the FE model
# ----------------------------------------------------------------------------------------
def midspan_fe(rig, f, tau_end, n_el, dtau=0.02, sub=1, rho_inf=0.9):
    """Midspan deflection relative to the chord of the Exudyn ANCF model; (tau, w, wall seconds)."""
    import exudyn as exu
    from exudyn.itemInterface import (MarkerNodeCoordinate, NodePoint2DSlope1, NodePointGround, ObjectANCFCable2D,
                                      ObjectConnectorCoordinate, ObjectMassPoint2D, SensorNode)

    if n_el % 2:
        raise ValueError("n_el must be even (a node at midspan)")
    w1 = rig.omega_1
    r, l = rig.crank_length, rig.rod_length
    SC = exu.SystemContainer()
    mbs = SC.AddSystem()
    th0 = float(f(0.0)[0])
    A0 = np.array([r * math.cos(th0), r * math.sin(th0)])
    phi0 = math.asin(r * math.sin(th0) / l)
    e1 = np.array([math.cos(phi0), -math.sin(phi0)])
    le = l / n_el
    nodes = [mbs.AddNode(NodePoint2DSlope1(referenceCoordinates=[*(A0 + i * le * e1), *e1])) for i in range(n_el + 1)]
    EA = rig.rod_youngs_modulus * rig.rod_width * rig.rod_thickness
    for i in range(n_el):
        mbs.AddObject(ObjectANCFCable2D(length=le, massPerLength=rig.rho_A, bendingStiffness=rig.EI,
                                        axialStiffness=EA, nodeNumbers=[nodes[i], nodes[i + 1]]))
    mbs.AddObject(ObjectMassPoint2D(mass=rig.slider_mass, nodeNumber=nodes[-1]))
    ground = mbs.AddNode(NodePointGround(referenceCoordinates=[0, 0, 0]))
    mg = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))

    # crank pin A: the first node's displacement follows r (cos theta, sin theta) - A0
    def ux(mbs_, t, item, off):
        return r * math.cos(f(w1 * t)[0]) - A0[0]

    def ux_t(mbs_, t, item, off):
        th, thp, _ = f(w1 * t)
        return -r * math.sin(th) * thp * w1

    def uy(mbs_, t, item, off):
        return r * math.sin(f(w1 * t)[0]) - A0[1]

    def uy_t(mbs_, t, item, off):
        th, thp, _ = f(w1 * t)
        return r * math.cos(th) * thp * w1

    for coord, fn, fn_t in ((0, ux, ux_t), (1, uy, uy_t)):
        mk = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nodes[0], coordinate=coord))
        mbs.AddObject(ObjectConnectorCoordinate(markerNumbers=[mg, mk], offsetUserFunction=fn, offsetUserFunction_t=fn_t))
    # slider B on its guide: y = 0
    mk = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nodes[-1], coordinate=1))
    mbs.AddObject(ObjectConnectorCoordinate(markerNumbers=[mg, mk]))
    sens = [mbs.AddSensor(SensorNode(nodeNumber=nodes[j], outputVariableType=exu.OutputVariableType.Position,
                                     storeInternal=True, writeToFile=False)) for j in (0, n_el // 2, n_el)]
    mbs.Assemble()
    ss = exu.SimulationSettings()
    n_out = int(round(tau_end / dtau))
    T = n_out * dtau / w1
    ti = ss.timeIntegration
    ti.numberOfSteps = n_out * sub
    ti.endTime = T
    ti.generalizedAlpha.spectralRadius = rho_inf
    ti.adaptiveStep = False
    ti.verboseMode = 0
    ti.newton.useModifiedNewton = False
    ti.newton.relativeTolerance = 1e-8
    ti.newton.absoluteTolerance = 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        ss.solutionSettings.writeSolutionToFile = False
        ss.solutionSettings.sensorsWritePeriod = T / n_out
        ss.displayStatistics = False
        ss.displayComputationTime = False
    t0 = time.perf_counter()
    mbs.SolveDynamic(ss)
    wall = time.perf_counter() - t0
    P = [mbs.GetSensorStoredData(s) for s in sens]
    tau = P[0][:, 0] * w1
    A, M, B = P[0][:, 1:3], P[1][:, 1:3], P[2][:, 1:3]
    c = B - A
    c /= np.linalg.norm(c, axis=1)[:, None]
    e2 = np.stack([-c[:, 1], c[:, 0]], axis=1)
    w = np.sum((M - A) * e2, axis=1)
    # the crank pin followed theta exactly?
    th = np.array([f(t)[0] for t in tau])
    err_A = float(np.max(np.hypot(A[:, 0] - r * np.cos(th), A[:, 1] - r * np.sin(th))))
    return tau, w, wall, err_A


def pct(w, w_ref):
    return 100.0 * float(np.max(np.abs(w - w_ref))) / float(np.max(np.abs(w_ref)))


def on_grid(tau_src, w_src, tau):
    return np.interp(tau, tau_src, w_src)


# ----------------------------------------------------------------------------------------
# validity of the paper figures and the env scenarios
# ----------------------------------------------------------------------------------------
def validity_rows(extra):
    rows = []
    try:
        import baselines
        from sc_gym.apps import paper
    except ImportError as exc:  # pragma: no cover
        print(f"validity: baselines / sc_gym.apps.paper not importable ({exc}); figure runs skipped")
        paper = None
    if paper is not None:
        ctx = paper.Context(fast=False)
        for fig, runs in paper.FIGURES.items():
            for run in runs:
                res = ctx.simulate(run)
                s = fidelity.validity_summary(res["traj"])
                rows.append({"run": f"{fig} {run.key}", "what": run.label, **_v(s), "wall": res["wall"]})
        m = sc_gym.SliderCrankModel(sc_gym.load_rig())
        for name in ("lab", "paper"):
            for task in ("position", "speed"):
                sc = sc_gym.load_scenario(name, task=task)
                ctrl = baselines.make(baselines.default_for(task), m, scenario=sc)
                t0 = time.perf_counter()
                tr = sc_gym.simulation.simulate(m, scenario=sc, controller=ctrl)
                s = fidelity.validity_summary(tr)
                rows.append({"run": f"{sc.name}", "what": f"{baselines.default_for(task)}, {sc.impact}, "
                             f"{sc.resolved_current_limit(m.rig)} A limit", **_v(s), "wall": time.perf_counter() - t0})
    for key, tr, what in extra:
        s = fidelity.validity_summary(tr)
        rows.append({"run": key, "what": what, **_v(s), "wall": float("nan")})
    return rows


def _v(s):
    return {"max_N_over_Pcr": s["max_axial_load_ratio"], "max_G_over_l": s["max_deflection_ratio"],
            "tau_above_N": s["tau_above_axial_threshold"], "tau_above_G": s["tau_above_deflection_threshold"],
            "ok": s["ok"], "above_euler_load": s["above_euler_load"]}


# ----------------------------------------------------------------------------------------
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(ROOT / "results" / "fidelity"))
    ap.add_argument("--elements", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--no-validity", action="store_true")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    try:
        import exudyn as exu
    except ImportError:
        sys.exit("bench/fe_crosscheck.py needs Exudyn: pip install -e '.[bench]'")
    exu_version = getattr(exu, "__version__", None) or exu.config.Version()
    rig = sc_gym.load_rig()
    meshes = sorted(args.elements)
    fine = meshes[-1]
    cases = {"ramp": (ramp_motion(), 20.0, "ramp to Omega = 0.25 (T = 5), 20 tau"),
             "lab": (lab_reference_motion(100.0), 100.0, "lab reference theta_rm (kappa = 0.1), 100 tau")}
    results = {"exudyn": exu_version, "meshes": meshes, "cases": {}}
    curves = {}
    extra_validity = []
    for key, (f, tau_end, label) in cases.items():
        fe = {}
        for n_el in meshes:
            tau, w, wall, errA = midspan_fe(rig, f, tau_end, n_el)
            fe[n_el] = (tau, w)
            print(f"{key}: FE {n_el:2d} elements: peak |w| = {np.max(np.abs(w)) * 1e3:.4f} mm, {wall:.1f} s "
                  f"(crank pin error {errA:.1e} m)", flush=True)
        tau_h, w_h, wall_h, _ = midspan_fe(rig, f, tau_end, fine, sub=2)
        tau_f, w_f = fe[fine]
        case = {"label": label, "tau_end": tau_end, "fe_peak_mm": float(np.max(np.abs(w_f)) * 1e3), "mesh": {},
                "fe_timestep_check_pct": pct(on_grid(tau_h, w_h, tau_f), w_f)}
        ours = {}
        for axial in (False, True):
            t_o, w_o, tr = midspan_ours(rig, f, tau_end, axial)
            ours[axial] = (t_o, w_o)
            wo = on_grid(t_o, w_o, tau_f)
            case[f"ours_peak_mm_{str(axial).lower()}"] = float(np.max(np.abs(w_o)) * 1e3)
            case[f"diff_pct_{str(axial).lower()}"] = pct(wo, w_f)
            if axial is False:
                extra_validity.append((f"{key} (prescribed)", tr, label))
        t4, w4, _ = midspan_ours(rig, f, tau_end, True, n_modes=4)
        case["diff_pct_true_n_modes_4"] = pct(on_grid(t4, w4, tau_f), w_f)
        for n_el in meshes:
            tau_n, w_n = fe[n_el]
            row = {"fe_vs_finest_pct": pct(on_grid(tau_n, w_n, tau_f), w_f),
                   "peak_mm": float(np.max(np.abs(w_n)) * 1e3)}
            for axial in (False, True):
                t_o, w_o = ours[axial]
                row[f"diff_pct_{str(axial).lower()}"] = pct(on_grid(t_o, w_o, tau_n), w_n)
            case["mesh"][n_el] = row
        results["cases"][key] = case
        curves[key] = {"fe": (tau_f, w_f), "false": ours[False], "true": ours[True]}
    # where does each model hold? the ramp at several speeds (16 elements)
    sweep = []
    for Om in (0.1, 0.25, 0.35, 0.5, 0.75):
        f = fidelity.ramp_profile(Om, 5.0)
        tau_n, w_n, _, _ = midspan_fe(rig, f, 20.0, 16)
        row = {"Omega": Om, "fe_peak_mm": float(np.max(np.abs(w_n)) * 1e3)}
        for axial in (False, True):
            key = str(axial).lower()
            try:
                t_o, w_o, tr = midspan_ours(rig, f, 20.0, axial)
                row[f"diff_pct_{key}"] = pct(on_grid(t_o, w_o, tau_n), w_n)
                s = fidelity.validity_summary(tr)
                row[f"max_N_over_Pcr_{key}"] = s["max_axial_load_ratio"]
                row[f"max_G_over_l_{key}"] = s["max_deflection_ratio"]
            except RuntimeError as exc:  # the stiffened first-order model can blow up far past buckling
                row[f"diff_pct_{key}"] = float("inf")
                row[f"stopped_{key}"] = str(exc).split(":")[0]
        print(f"ramp Omega = {Om}: FE peak {row['fe_peak_mm']:.2f} mm, paper's model {row['diff_pct_false']:.1f} %, "
              f"stiffened {row['diff_pct_true']:.1f} %", flush=True)
        sweep.append(row)
    results["ramp_sweep"] = sweep
    t_fe = time.perf_counter() - t_start

    # plot
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 7), gridspec_kw={"width_ratios": [2.2, 1]})
    for row, key in enumerate(cases):
        c = curves[key]
        case = results["cases"][key]
        ax = axes[row, 0]
        ax.plot(c["fe"][0], c["fe"][1] * 1e3, "k", lw=2.2, label=f"FE (Exudyn ANCF, {fine} elements)")
        ax.plot(c["false"][0], c["false"][1] * 1e3, "C3--", lw=1.3,
                label=f"paper's model (axial_stiffening false): {case['diff_pct_false']:.1f} %")
        ax.plot(c["true"][0], c["true"][1] * 1e3, "C0", lw=1.3,
                label=f"axial_stiffening true: {case['diff_pct_true']:.1f} %")
        ax.set_ylabel("midspan deflection w(l/2) [mm]")
        ax.set_title(case["label"])
        ax.legend(fontsize=8, loc="best")
        ax.grid(alpha=0.3)
        ax2 = axes[row, 1]
        tf, wf = c["fe"]
        for k, sty, lab in (("false", "C3--", "paper's model"), ("true", "C0", "axial_stiffening")):
            ax2.plot(tf, (on_grid(c[k][0], c[k][1], tf) - wf) * 1e3, sty, lw=1.1, label=lab)
        ax2.set_title("ours - FE [mm]")
        ax2.grid(alpha=0.3)
        ax2.legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("tau = omega_1 t")
    fig.suptitle("Midspan deflection relative to the chord: reduced model vs geometrically exact FE "
                 "(% = largest difference / FE peak)", fontsize=10)
    fig.tight_layout()
    png = out / "fe_crosscheck.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)

    # validity
    vrows = [] if args.no_validity else validity_rows(extra_validity)
    results["validity"] = vrows
    results["wall_seconds"] = {"fe_crosscheck": t_fe, "total": time.perf_counter() - t_start}

    md = tables_markdown(results)
    (out / "fe_crosscheck.md").write_text(md, encoding="utf-8")
    (out / "fe_crosscheck.json").write_text(json.dumps(results, indent=2, default=float), encoding="utf-8")
    print()
    print(md)
    print(f"wrote {png}, {out / 'fe_crosscheck.md'}, {out / 'fe_crosscheck.json'}; "
          f"{results['wall_seconds']['total']:.0f} s in all ({t_fe:.0f} s for the cross-check)")
    return results


def tables_markdown(res) -> str:
    L = []
    w = L.append
    fine = res["meshes"][-1]
    w(f"Cross-check against Exudyn {res['exudyn']} ANCF cable elements: largest midspan-deflection "
      f"difference as % of the FE peak ({fine}-element FE as reference)")
    w("")
    w("| motion | FE peak | paper's model (axial_stiffening false) | axial_stiffening true | target (true) |")
    w("|---|---|---|---|---|")
    targets = {"ramp": 5.0, "lab": 6.0}
    for key, c in res["cases"].items():
        t = targets.get(key)
        ok = "met" if t is not None and c["diff_pct_true"] <= t else "missed"
        w(f"| {c['label']} | {c['fe_peak_mm']:.3f} mm | {c['diff_pct_false']:.1f} % | {c['diff_pct_true']:.1f} % "
          f"| <= {t:g} % ({ok}) |")
    w("")
    w("Mesh convergence (each column against the FE of that mesh; last column: that mesh against the finest):")
    w("")
    w("| motion | elements | FE peak | paper's model | axial_stiffening true | FE vs finest mesh |")
    w("|---|---|---|---|---|---|")
    for key, c in res["cases"].items():
        for n_el, row in c["mesh"].items():
            w(f"| {key} | {n_el} | {row['peak_mm']:.4f} mm | {row['diff_pct_false']:.2f} % | {row['diff_pct_true']:.2f} % "
              f"| {row['fe_vs_finest_pct']:.3f} % |")
    w("")
    for key, c in res["cases"].items():
        w(f"- {key}: FE time-step check ({fine} elements, h/2 vs h): {c['fe_timestep_check_pct']:.3f} % of the peak; "
          f"our model with 4 modes instead of 2 (axial_stiffening true): {c['diff_pct_true_n_modes_4']:.2f} %.")
    if res.get("ramp_sweep"):
        w("")
        w("Where each model holds: the ramp (T = 5, 20 tau) to several speeds Omega, 16-element FE; validity "
          "figures of our run (paper's model; the stiffened model's in brackets):")
        w("")
        w("| Omega (rad/tau) | FE peak | paper's model | axial_stiffening true | max N/P_cr | max ‖G‖/l |")
        w("|---|---|---|---|---|---|")
        for r in res["ramp_sweep"]:
            t = r["diff_pct_true"]
            ts = f"{t:.1f} %" if math.isfinite(t) else "blows up (past buckling)"
            gl_t = r.get("max_G_over_l_true", float("nan"))
            w(f"| {r['Omega']:g} | {r['fe_peak_mm']:.2f} mm | {r['diff_pct_false']:.1f} % | {ts} | "
              f"{r['max_N_over_Pcr_false']:.2f} | {r['max_G_over_l_false']:.3f} ({gl_t:.3g}) |")
    if res.get("validity"):
        w("")
        w("Validity figures (max over the run; thresholds N/P_cr > 0.5, ||G||/l > 0.05, configs/validity.yaml):")
        w("")
        w("| run | what | max N/P_cr | tau with N/P_cr > 0.5 | max ‖G‖/l | tau with ‖G‖/l > 0.05 | verdict |")
        w("|---|---|---|---|---|---|---|")
        for r in res["validity"]:
            verdict = "inside" if r["ok"] else ("**past the Euler load**" if r["above_euler_load"] else "**outside**")
            w(f"| {r['run']} | {r['what']} | {r['max_N_over_Pcr']:.3g} | {r['tau_above_N']:.3g} | "
              f"{r['max_G_over_l']:.3g} | {r['tau_above_G']:.3g} | {verdict} |")
    return "\n".join(L) + "\n"


if __name__ == "__main__":
    main()
