"""Accuracy of the env's RK4 sub-step against the reference integrator, on the regression set.

Every episode of ``tests/data/env_regression_v0.npz`` (40 ``lab`` episodes: both tasks x 4 impact
models x nominal/randomized plant x raw/residual) is replayed with its recorded actions in
``SliderCrankImpact-v0`` at each candidate sub-step setting, and compared with
``sc_gym.simulation.simulate(..., integrator="reference", hold="zoh")`` (SciPy DOP853, rtol 1e-10, atol 1e-12,
event location) driven by exactly the same currents on the same plant:

* the plant is the episode's own (``env.unwrapped.plant_model`` after ``reset(seed)``: the
  randomized draw, the nominal omega_ref), from the env's state after reset (theta(0), x_P0);
* raw episodes: the applied current of every step recorded by the env (``info["current"]``),
  as a stateless zero-order-hold controller ``u[k]``, ``k = round(tau / dt)``;
* residual episodes: the base controller (``baselines.make(base, env.unwrapped.model,
  scenario=env.unwrapped.scenario, current_limit=20)``, its states integrated with the plant by
  the reference integrator) plus the recorded residual ``2.0 * a_k`` (A), clipped at 20 A by
  ``simulate``, as the env does.

The reference is run to the step where the recorded episode ended (raw episodes diverge and
terminate early), so both are compared on the grid tau = 0, dt, ..., K dt of that episode.

A setting is ``(substep, ENV_MAX_DDTHETA, ENV_MAX_DTHETA)``: the env's largest sub-step h (tau),
the motor-acceleration bound (rad per sub-step through K_t |U| / J; ``inf`` = off) and the
crank-speed bound (rad per sub-step through |theta'|), monkeypatched into ``sc_gym.env.single.single`` before
``gym.make`` (they are read at env construction).  The candidates are every combination of
``--substeps`` x ``--ddtheta`` x ``--max-dtheta`` (default: h in 0.005 ... 0.05 tau, the
acceleration bound off, the speed bound at today's 0.01 rad); today's default (substep 0.005,
2.5e-4 rad, 0.01 rad) is always run first as the baseline.  ``--ddtheta auto`` sets
``0.5 * acc_max * h^2 / 0.8`` with ``acc_max = K_t * 20 A / (J * omega^2)`` of the nominal rig
(12.53 rad/tau^2): it never binds below h at 20 A on any randomized plant (J >= 0.8 J_nom), so it
is the same as ``inf`` in this env.

Reported per case and setting
-----------------------------
``dth``   max |theta_env - theta_ref| over the samples (rad)
``ddth``  max |theta'_env - theta'_ref| (rad/tau)
``dg/l``  max over modes and samples |g_env - g_ref| / l
``dtau``  max over impacts (matched in order) |tau_start_env - tau_start_ref| / tau_start_ref
``dJ``    max over impacts |impulse_env - impulse_ref| / |impulse_ref|
``dU``    max |U_env - U_ref| of the applied current (A; a diagnostic: 0 for raw episodes)
``ms/step`` the env's wall time per ``env.step`` (through ``gym.make``'s wrappers; best of
          ``--repeat`` replays, the step calls only; measured in the worker processes)
``margin`` the smallest target/value ratio over the five figures (>= 1 meets every target)

Targets (the issue): 1e-5 rad, 1e-5 rad/tau, 1e-5 l, impact tau and impulse 1e-6 relative.  A
case where the env and the reference see a different number of impacts is flagged ``#imp``.

Every figure is given twice: over the whole episode (to its recorded end), and over the model's
validity window, the samples before the reference's ||G||/l first exceeds the deflection
threshold of ``configs/validity.yaml`` (0.05; docs/fidelity.md), with the impacts inside it.  Raw
episodes drive the rod to 0.14-0.5 l (the env's divergence limit), far outside linear rod theory,
where the buckled rod amplifies any integration error; the window separates that from the
accuracy inside the model's range.

Run
---
``python bench/env_substep_accuracy.py`` (all 40 cases, 8 settings: about 35 s on 2 processes,
85 s on one; the reference integrator takes 0.1-3 s a case).  ``--cases 0,3,12`` or
``--cases 'position-cfm*'`` picks cases; ``--substeps``, ``--ddtheta``, ``--max-dtheta`` the
candidates (comma-separated); ``--per-case LABEL[,LABEL]`` the per-case tables (default: the
coarsest candidates meeting every target on whole episodes and in the window; ``all``);
``--processes 1`` for quieter timings; ``--json PATH`` writes every number.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import sc_gym  # noqa: E402
import sc_gym.env.single as scenv  # noqa: E402
from sc_gym.env.episode import record_episode  # noqa: E402
from sc_gym.env.wrappers import ResidualWrapper  # noqa: E402

DATA = ROOT / "tests" / "data" / "env_regression_v0.npz"
SCALE = 2.0  # A per unit residual action (the wrapper's default, 10 % of 20 A)
LIMIT = 20.0  # A
SUBSTEPS = (0.005, 0.01, 0.0125, 0.1 / 6, 0.02, 0.025, 0.05)  # 20, 10, 8, 6, 5, 4, 2 a step
TARGETS = {"dth": 1e-5, "ddth": 1e-5, "dg": 1e-5, "dtau": 1e-6, "dJ": 1e-6}
BASELINE = "today"  # label of today's default setting (substep 0.005, the shipped bounds)


# --------------------------------------------------------------------------------------------
# settings
# --------------------------------------------------------------------------------------------
def acc_max() -> float:
    """K_t * 20 A / (J * omega^2) of the nominal rig, rad/tau^2."""
    rig = sc_gym.load_rig()
    model = sc_gym.SliderCrankModel(rig)
    return rig.torque_constant * LIMIT / (rig.crank_inertia * model.omega_ref ** 2)


def _ddtheta_value(spec: str, h: float) -> float:
    if spec == "inf":
        return math.inf
    if spec == "auto":  # never binds below h at 20 A on any randomized plant (J >= 0.8 J_nom)
        return 0.5 * acc_max() * h * h / 0.8
    return float(spec)


def make_settings(substeps, ddthetas, max_dthetas, with_baseline: bool):
    """[(label, substep, max_ddtheta, max_dtheta)]: today's default first, then every candidate
    (substep x ENV_MAX_DDTHETA x ENV_MAX_DTHETA); the label names only what is varied."""
    out = []
    if with_baseline:
        out.append((BASELINE, float(scenv.ENV_SUBSTEP), float(scenv.ENV_MAX_DDTHETA), float(scenv.ENV_MAX_DTHETA)))
    for h in substeps:
        for dd in ddthetas:
            for dth in max_dthetas:
                label = f"h={h:g}"
                if len(ddthetas) > 1:
                    label += f",dd={dd}"
                if len(max_dthetas) > 1:
                    label += f",dth={dth:g}"
                out.append((label, float(h), _ddtheta_value(dd, h), float(dth)))
    return out


# --------------------------------------------------------------------------------------------
# one case
# --------------------------------------------------------------------------------------------
class _Residual:
    """The env's residual law as a controller object: the base's states, its current plus
    ``SCALE * a_k`` (the limit is applied by ``simulate``)."""

    def __init__(self, base, actions, dt):
        self.base = base
        self.a = np.asarray(actions, dtype=np.float64).reshape(-1)
        self.dt = dt
        self.n_states = base.n_states
        self.name = f"residual({base.name})"
        self.task = getattr(base, "task", None)

    def initial_state(self, plant):
        return self.base.initial_state(plant)

    def derivative(self, tau, xc, plant, u_applied):
        return self.base.derivative(tau, xc, plant, u_applied)

    def current(self, tau, xc, plant):
        return self.base.current(tau, xc, plant) + SCALE * self.a[_index(tau, self.dt, self.a.size)]


def _index(tau, dt, n):
    """Step index k of the grid instant tau = k dt (robust to float error), clamped to [0, n-1]
    (the last grid sample is evaluated by ``simulate`` but never held)."""
    return min(max(int(math.floor(tau / dt + 0.5)), 0), n - 1)


def _make_env(case, substep, max_ddtheta, max_dtheta):
    scenv.ENV_MAX_DDTHETA = max_ddtheta
    scenv.ENV_MAX_DTHETA = max_dtheta
    env = gym.make(sc_gym.ENV_ID, task=case["task"], impact=case["impact"], randomize=case["randomize"],
                   substep=substep)
    if case["base"]:
        env = ResidualWrapper(env, base=case["base"], scale=SCALE)
    return env


def env_replay(case, actions, setting, repeat):
    """Replay the recorded actions at one setting: grid states, currents, impacts, wall time/step."""
    _, h, dd, dth = setting
    env = _make_env(case, h, dd, dth)
    core = env.unwrapped
    k = core.model.n_q
    env.reset(seed=case["seed"])
    y_reset = core._core.y(0).copy()
    t0 = time.perf_counter()
    rec = record_episode(env, actions, {"y": lambda info: core._core.y(0).copy(), "u": lambda info: info["current"]},
                         reset=False)
    steps = rec.steps
    ended = "term" if rec.terminated else ("trunc" if rec.truncated else None)
    ys, cur = [y_reset] + rec.series["y"], rec.series["u"]
    imps = [(ev.tau_start, ev.impulse) for ev in rec.impacts]
    best = time.perf_counter() - t0
    for _ in range(repeat - 1):  # timing only: the step calls
        env.reset(seed=case["seed"])
        t0 = time.perf_counter()
        for a in actions[:steps]:
            env.step(a)
        best = min(best, time.perf_counter() - t0)
    y0 = ys[0]
    out = dict(y=np.array(ys), u=np.array(cur), impacts=imps, steps=steps, ended=ended, ms=1e3 * best / steps,
               plant=core.plant_model, q0=y0[:k].copy(), dq0=y0[k:2 * k].copy(), x_P0=float(y0[2 * k]),
               side=core.side, dt=core.control_dt, grid=core.grid, model=core.model, scenario=core.scenario)
    env.close()
    return out


def reference_run(case, actions, ref_env):
    """The reference integrator on the episode's plant, same currents, to the episode's end."""
    import baselines

    K = ref_env["steps"]
    dt = ref_env["dt"]
    if case["base"]:
        base = baselines.make(case["base"], ref_env["model"], scenario=ref_env["scenario"], current_limit=LIMIT)
        ctrl = _Residual(base, actions[:K], dt)
    else:
        u = ref_env["u"].copy()

        def ctrl(tau, plant):
            return float(u[_index(tau, dt, u.size)])

    t0 = time.perf_counter()
    traj = sc_gym.simulation.simulate(ref_env["plant"], integrator="reference", hold="zoh", dt=dt,
                           tau_end=float(ref_env["grid"][K]), q0=ref_env["q0"], dq0=ref_env["dq0"],
                           impact=case["impact"], x_P0=ref_env["x_P0"], side=ref_env["side"], controller=ctrl,
                           current_limit=LIMIT)
    wall = time.perf_counter() - t0
    assert traj.tau.shape[0] == K + 1 and np.all(traj.tau == ref_env["grid"][:K + 1])
    return traj, wall


def valid_window(traj, threshold):
    """Samples up to (excluding) the first where the reference's ||G||/l exceeds ``threshold``."""
    past = np.nonzero(traj.deflection_ratio > threshold)[0]
    return int(past[0]) if past.size else traj.tau.shape[0]


def compare(run, traj, l, n_valid=None):
    """The figures of one env run against the reference trajectory (its first ``n_valid``
    samples and the impacts before them when given)."""
    n = min(run["steps"], traj.tau.shape[0] - 1) + 1
    tau_cut = math.inf
    if n_valid is not None:
        n = min(n, n_valid)
        tau_cut = float(traj.tau[n - 1]) if n > 0 else -math.inf
        if n < 2:
            return None
    k = traj.q.shape[1]
    y = run["y"][:n]
    dth = float(np.max(np.abs(y[:, 0] - traj.q[:n, 0])))
    ddth = float(np.max(np.abs(y[:, k] - traj.dq[:n, 0])))
    dg = float(np.max(np.abs(y[:, 1:k] - traj.q[:n, 1:]))) / l if k > 1 else 0.0
    dU = float(np.max(np.abs(run["u"][:n - 1] - traj.u[:n - 1]))) if n > 1 else 0.0
    ev_env = [e for e in run["impacts"] if e[0] <= tau_cut]
    ev_ref = [(e.tau_start, e.impulse) for e in traj.impacts if e.tau_start <= tau_cut]
    m = min(len(ev_env), len(ev_ref))
    dtau = max((abs(ev_env[i][0] - ev_ref[i][0]) / abs(ev_ref[i][0]) for i in range(m)), default=0.0)
    dJ = max((abs(ev_env[i][1] - ev_ref[i][1]) / abs(ev_ref[i][1]) for i in range(m)), default=0.0)
    fig = dict(dth=dth, ddth=ddth, dg=dg, dtau=dtau, dJ=dJ)
    margin = min(TARGETS[key] / v if v > 0 else math.inf for key, v in fig.items())
    return dict(fig, dU=dU, n_imp_env=len(ev_env), n_imp_ref=len(ev_ref), imp_match=len(ev_env) == len(ev_ref),
                steps=run["steps"], ended=run["ended"], ms=run["ms"], margin=margin, n=n,
                tau_end=float(traj.tau[n - 1]))


def run_case(job):
    """Worker: one case, every setting; the reference once."""
    case, actions, settings, repeat, threshold = job
    runs = [env_replay(case, actions, s, repeat) for s in settings]
    # the reference follows the recorded episode: K = the recorded number of steps (the first
    # setting is today's or the finest; a raw episode's currents do not depend on the state)
    ref_env = dict(runs[0])
    ref_env["steps"] = len(actions)
    if not case["base"] and ref_env["u"].size != len(actions):
        raise RuntimeError(f"{case['name']}: the replay ended at {ref_env['u'].size} steps, recorded {len(actions)}")
    traj, wall = reference_run(case, actions, ref_env)
    l = runs[0]["plant"].rig.rod_length
    nv = valid_window(traj, threshold)
    rows = {s[0]: compare(r, traj, l) for s, r in zip(settings, runs)}
    valid = {s[0]: compare(r, traj, l, nv) for s, r in zip(settings, runs)}
    return case["name"], rows, wall, len(actions), len(traj.impacts), valid


# --------------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------------
HEAD = (f"{'dth rad':>9s} {'ddth':>9s} {'dg/l':>9s} {'dtau rel':>9s} {'dJ rel':>9s} {'dU A':>9s} {'ms/step':>8s} "
        f"{'margin':>8s}")
FIGS = ("dth", "ddth", "dg", "dtau", "dJ", "dU")


def _fmt(r):
    return (f"{r['dth']:9.2e} {r['ddth']:9.2e} {r['dg']:9.2e} {r['dtau']:9.2e} {r['dJ']:9.2e} {r['dU']:9.2e} "
            f"{r['ms']:8.3f} {r['margin']:8.3g}")


def _passes(r):
    return r is None or (r["margin"] >= 1 and r["imp_match"])


def passing(results, settings, key):
    """Candidate settings (not today's) that meet every target on every case."""
    return [s for s in settings if s[0] != BASELINE and all(_passes(res[key][s[0]]) for res in results)]


def worst_table(results, settings, key, title):
    print(f"\nWorst over cases per setting, {title}")
    print(f"{'setting':22s} {'substep':>7s} {'MAXDDTH':>9s} {'MAXDTH':>7s} " + HEAD + "  fails")
    for label, h, dd, dthb in settings:
        rows = [(res["name"], res[key][label]) for res in results if res[key][label] is not None]
        if not rows:
            continue
        w = {f: max(r[f] for _, r in rows) for f in FIGS}
        w["ms"] = float(np.mean([r["ms"] for _, r in rows]))
        w["margin"] = min(r["margin"] for _, r in rows)
        fails = [(name, r) for name, r in rows if not _passes(r)]
        print(f"{label:22s} {h:7.4g} {dd:9.3g} {dthb:7.3g} " + _fmt(w) + f"  {len(fails)}/{len(rows)}")
        for name, r in fails:
            bad = [f for f in TARGETS if r[f] > TARGETS[f]] + ([] if r["imp_match"] else ["#imp"])
            print(f"      {name:40s} {', '.join(bad):18s} margin {r['margin']:.3g} ({r['steps']} steps, "
                  f"{r['ended'] or 'recorded end'})")


def case_table(results, label):
    print(f"\nPer case, setting {label} (whole episode; tau_v = end of the validity window, margin_v its margin)")
    print(f"{'case':42s} {'steps':>5s} {'#imp':>5s} " + HEAD + f" {'tau_v':>6s} {'margin_v':>8s}")
    for res in results:
        r = res["rows"][label]
        v = res["valid"][label]
        imp = f"{r['n_imp_env']}/{r['n_imp_ref']}"
        tv = f"{v['tau_end']:6.1f} {v['margin']:8.3g}" if v is not None else f"{'-':>6s} {'-':>8s}"
        print(f"{res['name']:42s} {r['steps']:5d} {imp:>5s} " + _fmt(r) + " " + tv)


def _recommend(results, settings, key, what):
    ok = passing(results, settings, key)
    if not ok:
        print(f"  {what}: no candidate meets every target on every case")
        return None
    ms = {s[0]: float(np.mean([res["rows"][s[0]]["ms"] for res in results])) for s in ok}
    coarse = max(ok, key=lambda s: (s[1], -ms[s[0]]))
    fast = min(ok, key=lambda s: ms[s[0]])
    for tag, s in (("coarsest substep", coarse), ("fastest", fast)):
        m = min(res[key][s[0]]["margin"] for res in results if res[key][s[0]] is not None)
        print(f"  {what}, {tag}: {s[0]} (substep {s[1]:g} tau, ENV_MAX_DDTHETA {s[2]:.4g}, ENV_MAX_DTHETA "
              f"{s[3]:g}): margin {m:.3g}x, {ms[s[0]]:.3f} ms/step")
    return coarse


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cases", default="all", help="'all', comma-separated indices, or a name pattern (fnmatch)")
    p.add_argument("--substeps", default=",".join(repr(h) for h in SUBSTEPS), help="candidate sub-steps, tau")
    p.add_argument("--ddtheta", default="inf", help="ENV_MAX_DDTHETA values of the candidates, comma-separated: "
                   "'inf', 'auto' (0.5 acc_max h^2 / 0.8: never binds at 20 A) or a number (rad)")
    p.add_argument("--max-dtheta", default=f"{float(scenv.ENV_MAX_DTHETA):g}",
                   help="ENV_MAX_DTHETA values of the candidates (rad), comma-separated")
    p.add_argument("--validity", type=float, default=None, help="||G||/l of the validity window (default: "
                   "configs/validity.yaml's deflection_ratio, 0.05)")
    p.add_argument("--no-baseline", action="store_true", help="skip today's default setting")
    p.add_argument("--repeat", type=int, default=3, help="env replays per setting for the wall time (best of)")
    p.add_argument("--processes", type=int, default=2)
    p.add_argument("--per-case", default=None, help="setting label(s) of the per-case table, comma-separated "
                   "(default: the coarsest candidates meeting every target, on whole episodes and in the validity "
                   "window; 'all' for every setting)")
    p.add_argument("--json", default=None, help="write every number to this file")
    args = p.parse_args(argv)

    from sc_gym.physics.fidelity import load_validity_thresholds

    threshold = args.validity if args.validity is not None else float(load_validity_thresholds()["deflection_ratio"])
    data = np.load(DATA)
    cases = json.loads(str(data["meta"]))["cases"]
    if args.cases != "all":
        if all(c.strip().isdigit() for c in args.cases.split(",")):
            cases = [cases[int(c)] for c in args.cases.split(",")]
        else:
            cases = [c for c in cases if fnmatch.fnmatch(c["name"], args.cases)]
    substeps = [float(x) for x in args.substeps.split(",") if x.strip()]
    ddthetas = [x.strip() for x in args.ddtheta.split(",") if x.strip()]
    dthetas = [float(x) for x in args.max_dtheta.split(",") if x.strip()]
    settings = make_settings(substeps, ddthetas, dthetas, not args.no_baseline)
    print(f"{len(cases)} case(s) of {DATA.name} (scenario lab); acc_max = K_t 20 A / (J omega^2) = {acc_max():.4g} "
          f"rad/tau^2 (nominal rig); validity window: ||G||/l <= {threshold:g}")
    print(f"targets: dth {TARGETS['dth']:g} rad, ddth {TARGETS['ddth']:g} rad/tau, dg {TARGETS['dg']:g} l, "
          f"impact tau_start and impulse {TARGETS['dtau']:g} relative")
    for s in settings:
        print(f"  setting {s[0]:22s}: substep {s[1]:g} tau, ENV_MAX_DDTHETA {s[2]:.4g} rad, "
              f"ENV_MAX_DTHETA {s[3]:g} rad")

    jobs = [(c, data[c["name"] + "/actions"], settings, args.repeat, threshold) for c in cases]
    t0 = time.perf_counter()
    got = {}

    def done(i, res):
        name, rows, wall, K, nref, valid = res
        got[i] = dict(name=name, rows=rows, reference_s=wall, steps=K, n_impacts_ref=nref, valid=valid)
        print(f"  [{len(got):2d}/{len(jobs)}] {name:42s} {K:5d} steps, reference {wall:6.1f} s", flush=True)

    if args.processes > 1 and len(jobs) > 1:
        import multiprocessing as mp

        # longest first (residual episodes: 1000 steps, Python controller in the reference)
        order = sorted(range(len(jobs)), key=lambda i: -(len(jobs[i][1]) * (3 if jobs[i][0]["base"] else 1)))
        with mp.get_context("fork").Pool(args.processes) as pool:
            for i, res in zip(order, pool.imap(run_case, [jobs[i] for i in order])):
                done(i, res)
    else:
        for i, j in enumerate(jobs):
            done(i, run_case(j))
    results = [got[i] for i in range(len(jobs))]
    print(f"total wall time {time.perf_counter() - t0:.0f} s")

    worst_table(results, settings, "rows", "whole episodes (to the recorded end)")
    worst_table(results, settings, "valid", f"validity window (samples before the reference's ||G||/l first "
                f"exceeds {threshold:g})")
    print("\nRecommendation")
    rec = _recommend(results, settings, "rows", "whole episodes")
    rec_v = _recommend(results, settings, "valid", "validity window")
    if args.per_case == "all":
        labels = [s[0] for s in settings]
    elif args.per_case:
        labels = [x.strip() for x in args.per_case.split(",")]
    else:
        labels = list(dict.fromkeys(r[0] for r in (rec, rec_v) if r is not None)) or [settings[0][0]]
    for label in labels:
        case_table(results, label)
    if args.json:
        out = dict(settings=[dict(label=s[0], substep=s[1], max_ddtheta=s[2], max_dtheta=s[3]) for s in settings],
                   targets=TARGETS, validity_threshold=threshold, recommended=rec[0] if rec else None,
                   cases=results)
        Path(args.json).write_text(json.dumps(out, indent=1, default=float))
        print(f"\nwrote {args.json}")


if __name__ == "__main__":
    main()
