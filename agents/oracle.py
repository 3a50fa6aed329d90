"""The optimal-control oracle of one evaluation cell (SPEC §8, §12): warm starts from classical
controllers (and the cell's no-impact oracle solution), IPOPT solves (``sc_gym.oracle``), open-loop replay in the real env, a JSON cache.

A cell is (task, impact, plant = nominal or one evaluation seed's randomized draw) on the ``lab``
scenario with the reward of one env version: ``v1`` (``SliderCrankImpact-v1``, the default) or
``v0`` (``SliderCrankImpact-v0``, whose cached cells stay as they were solved).  For each
warm-start controller the classical episode runs in that env (``ResidualWrapper`` with zero
residual, as ``agents.evaluate`` runs it); its applied currents
warm-start a solve; the optimal currents are **replayed open-loop in the real env** and the best
replayed cost is the oracle's cost.  The cache ``results/oracle/<key>.json`` (the key ends in the reward
version and the rig's hash) holds the currents,
the replayed cost and its reward terms, IPOPT's status, iterations and wall time, and the
warm starts' costs.  A failed solve writes nothing.

CLI: ``python -m agents.oracle --task position --impact cfm [--seed N | --seeds N] [--reward-version v0|v1]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Optional

import gymnasium as gym
import numpy as np

import sc_gym
from sc_gym.episode import record_episode
from sc_gym.impact import cfm_damping_ratio
from sc_gym.oracle import ContactLaw, OracleError, OracleProblem, OracleTask, solve
from sc_gym.oracle_model import OracleModel
from sc_gym.wrappers import ResidualWrapper

from .command import command_main

__all__ = ["WARM_STARTS", "cell_key", "cache_path", "run_controller", "replay", "solve_cell", "oracle_cost",
           "main"]

#: classical controllers whose episodes warm-start the solves, per task
WARM_STARTS = {"position": ("lqr", "vsc_stabilizer"), "speed": ("vsc_speed", "pid_speed")}
SCENARIO = "lab"
#: reward version -> the env whose reward the oracle minimises and whose replay prices it
ENV_IDS = {"v0": sc_gym.ENV_ID, "v1": sc_gym.ENV_ID_V1}
DEFAULT_VERSION = "v1"
CACHE_DIR = Path(__file__).resolve().parent.parent / "results" / "oracle"
#: contact window (control intervals either side of the warm start's contact onset) with fine sub-steps
WINDOW = 5
#: fine RK4 sub-steps (tau): CFM contacts last ~0.05 tau here; the GMB stand-in is 4x stiffer
FINE_SUBSTEP = {"cfm": 1.0 / 600.0, "cfm_emc": 1.0 / 600.0, "gmb": 1.0 / 1200.0}
#: shooting-defect tolerance (scaled states) of stage 1's best iterate with impact: stage 2 re-solves
#: from the env's exact state after the contacts, and the replay judges, so stage 1 may be looser
STAGE1_FEAS_TOL = 1e-4
#: stage 2 of a solve with impact starts this many intervals after the last contact's end
STAGE_MARGIN = 3
#: the GMB jump's stand-in in the smooth problem: the exact-restitution CFM law with this design penetration
GMB_PENETRATION_FACTOR = 0.25


#: one line for ``--help`` and the command tree
DESCRIPTION = __doc__.split("\n\n")[0].replace("\n", " ")


def _reset_seed(seed: Optional[int]) -> int:
    return 0 if seed is None else int(seed)


def env_id(version: str) -> str:
    """The env id of a reward version ("v0" or "v1"), or a clear ValueError."""
    if version not in ENV_IDS:
        raise ValueError(f"version = {version!r}: must be one of {list(ENV_IDS)} (the reward of {list(ENV_IDS.values())})")
    return ENV_IDS[version]


def make_env(task: str, impact: str, seed: Optional[int], version: str = DEFAULT_VERSION):
    """The raw env of the cell (randomized draw when ``seed`` is given), reset with its seed."""
    env = gym.make(env_id(version), task=task, impact=impact, scenario=SCENARIO,
                   randomize=seed is not None, disable_env_checker=True)
    env.reset(seed=_reset_seed(seed))
    return env


def rig_hash(rig) -> str:
    """Short hash of the nominal rig's fields (part of the cache key)."""
    blob = json.dumps(dataclasses.asdict(rig), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:10]


def cell_key(task: str, impact: str, seed: Optional[int] = None, version: str = DEFAULT_VERSION) -> str:
    """Cache key of a cell: task, impact, plant draw, scenario, reward version, rig."""
    env_id(version)
    plant = "nominal" if seed is None else f"seed{int(seed)}"
    return f"{task}_{impact}_{plant}_{SCENARIO}_{version}_{rig_hash(sc_gym.load_rig())}"


def cache_path(task: str, impact: str, seed: Optional[int] = None, cache_dir: Optional[Path] = None,
               version: str = DEFAULT_VERSION) -> Path:
    return Path(cache_dir or CACHE_DIR) / f"{cell_key(task, impact, seed, version)}.json"


def _episode(env, actions) -> dict:
    """Step ``env`` (reset) with the actions, collecting cost (-return), its terms and the trace."""
    core = env.unwrapped
    fields = {"current_A": lambda info: info["current"], "theta_rad": lambda info: float(core.plant_state.q[0]),
              "G_norm_m": lambda info: info["G_norm"], "tau": lambda info: info["tau"],
              "reference": lambda info: info["reference"]}
    rec = record_episode(env, actions, fields, reset=False, terms=core.spec_.term_columns)
    out = dict(rec.series)
    out["impacts"] = rec.impacts
    out["cost"] = -rec.ret
    out["terms"] = {k: -v for k, v in rec.terms.items()}
    out["diverged"] = rec.terminated
    return out


def run_controller(task: str, impact: str, seed: Optional[int], name: str, version: str = DEFAULT_VERSION) -> dict:
    """A classical controller's episode in the env (ResidualWrapper, zero residual)."""
    env = ResidualWrapper(gym.make(env_id(version), task=task, impact=impact, scenario=SCENARIO,
                                   randomize=seed is not None, disable_env_checker=True), base=name)
    env.reset(seed=_reset_seed(seed))
    zero = np.zeros(1)
    return _episode(env, (zero for _ in range(env.unwrapped.n_steps)))


def replay(task: str, impact: str, seed: Optional[int], u, version: str = DEFAULT_VERSION) -> dict:
    """Replay the currents ``u`` (A) open-loop in the raw env (action = U / current_limit)."""
    env = make_env(task, impact, seed, version)
    limit = env.unwrapped.current_limit
    return _episode(env, (np.array([float(x) / limit]) for x in u))


def _contact_law(rig, impact: str, ev) -> ContactLaw:
    """The smoothed contact law standing in for the env's impact model at one of its impacts: the
    CFM law with the env's m_i (m_B, or CFM+EMC's m_f at that onset), restitution law and design
    penetration; K and mu follow the closing speed held at onset inside the problem.  GMB's jump
    is stood in for by the exact-restitution law of a 4x smaller design penetration, m_i = m_B."""
    m_i = float(ev.mass_i) if impact == "cfm_emc" else rig.slider_mass
    m_star = m_i * rig.free_slider_mass / (m_i + rig.free_slider_mass)
    law = "exact" if impact == "gmb" else rig.cfm_damping
    xi_m = rig.max_penetration * (GMB_PENETRATION_FACTOR if impact == "gmb" else 1.0)
    return ContactLaw(m_star, cfm_damping_ratio(rig.restitution, law), xi_m)


def contact_windows(events, rig, impact: str, control_dt: float, n_steps: int) -> list:
    """(first, last, law) per impact of an episode: the intervals from WINDOW before its onset to
    WINDOW after its end, split at the midpoint between successive impacts."""
    events = sorted(events, key=lambda e: e.tau_start)
    spans = [(int(e.tau_start / control_dt), int(e.tau_end / control_dt)) for e in events]
    out = []
    for m, (ev, (j0, j1)) in enumerate(zip(events, spans)):
        first = max(0, j0 - WINDOW) if m == 0 else (spans[m - 1][1] + j0) // 2 + 1
        last = min(n_steps - 1, j1 + WINDOW) if m == len(events) - 1 else (j1 + spans[m + 1][0]) // 2
        first = max(first, out[-1][1] + 1) if out else first
        if first <= last:
            out.append((first, last, _contact_law(rig, impact, ev)))
    return out


def coarse_substep(model, control_dt: float) -> float:
    """RK4 sub-step outside contacts (tau): the control interval, or less where the highest mode
    would have omega h > 0.5 (documented coarser than the env's 1/60: on the nominal lqr episode
    one step per 0.1 tau changes theta by < 4e-7 rad against the env)."""
    n = model.n_modes
    if n == 0:
        return control_dt
    omega_n = n * n * model.rig.omega_1 / model.omega_ref  # rad/tau
    return min(control_dt, 0.5 / omega_n)


def build_problem(task: str, impact: str, seed: Optional[int], events, start_interval: int = 0,
                  y_start=None, version: str = DEFAULT_VERSION, u_prev: float = 0.0) -> OracleProblem:
    """The cell's optimal control problem (the env's plant draw, start, reference, limit, the reward
    of ``version``) with the contact windows of an episode's impacts ``events``; from
    ``start_interval`` on (with the env's state ``y_start`` there, and ``u_prev`` (A) the current
    held before it) it is the contact-free remainder of a staged solve."""
    env = make_env(task, impact, seed, version)
    raw = env.unwrapped
    sp = raw.spec_
    start = raw.plant_state
    x_P0 = float(start.x_P) if impact != "none" else float(sp.scenario.x_P0 or 0.0)
    otask = OracleTask(task, float(start.q[0]), float(start.dq[0]), sp.target, tuple(float(a) for a in sp.tracker.coef.a),
                       x_P0, sp.side)
    staged = start_interval > 0
    windows = contact_windows(events, raw.plant_rig, impact, sp.control_dt, sp.n_steps) if impact != "none" else []
    contact = windows[0][2] if windows else ContactLaw()
    if impact != "none" and not windows and not staged:
        raise OracleError(f"no impact in the warm-start episode of {task}/{impact}", 0)
    return OracleProblem(OracleModel(raw.plant_model), otask, "none" if staged else impact, sp.tau_end, sp.control_dt,
                         sp.current_limit, contact=contact, substep=coarse_substep(raw.plant_model, sp.control_dt),
                         contact_windows=[] if staged else windows, fine_substep=FINE_SUBSTEP.get(impact, 1.0 / 600.0),
                         reward=dict(sp.config["reward"], **(sp.config["reward_v1"] if raw.version >= 1 else {})),
                         start_interval=start_interval, y_start=y_start, keep_apart=staged and impact != "none",
                         version=raw.version, u_prev=u_prev)


def _record(name, sol, prob, rep) -> dict:
    return {"warm_start": name, "status": sol.status, "iterations": sol.iterations,
            "best_iteration": sol.best_iteration, "wall_s": sol.wall_s,
            "cost_model": sol.cost_model, "terms_model": sol.terms, "replayed_cost": rep["cost"],
            "replayed_terms": rep["terms"], "replay_diverged": rep["diverged"],
            "contact_windows": [[int(f), int(l), dataclasses.asdict(law)] for f, l, law in prob.contact_windows],
            "start_interval": prob.start_interval, "failed": False}


def _progress(log, tag):
    t0 = time.perf_counter()

    def progress(it, f):
        log(f"[oracle]   {tag}: IPOPT iteration {it:4d}  model cost {f:.5f}  {time.perf_counter() - t0:6.1f} s")

    return progress


def _solve_once(task, impact, seed, name, events, u0, max_iter, log, tag, version):
    """One solve of the whole episode from currents ``u0`` with the contact windows of ``events``,
    replayed in the env: (record, currents, replay) or (failure record, None, None)."""
    prob = build_problem(task, impact, seed, events, version=version)
    try:
        sol = solve(prob, u0, max_iter=max_iter, progress=_progress(log, tag), accept_best=True,
                    feas_tol=STAGE1_FEAS_TOL if impact != "none" else 1e-6)
    except OracleError as exc:
        log(f"[oracle]   {tag}: {exc}")
        return {"warm_start": name, "status": exc.status, "iterations": exc.iterations, "failed": True}, None, None
    rep = replay(task, impact, seed, sol.u, version)
    log(f"[oracle]   {tag}: {sol.status} in {sol.iterations} iterations, {sol.wall_s:.1f} s; model cost "
        f"{sol.cost_model:.4f}, replayed env cost {rep['cost']:.4f}")
    return _record(name, sol, prob, rep), sol.u, rep


def env_state_after(task, impact, seed, u, n_steps, version: str = DEFAULT_VERSION) -> np.ndarray:
    """The env's plant state vector ``[q, q', x_P, v_P]`` (tau units) after replaying the first
    ``n_steps`` currents of ``u`` (A)."""
    env = make_env(task, impact, seed, version)
    limit = env.unwrapped.current_limit
    for x in u[:n_steps]:
        _, _, term, _, _ = env.step(np.array([float(x) / limit]))
        if term:
            raise OracleError("the replay diverged before the stage cut", 0)
    return env.unwrapped.state_vector[: 2 * env.unwrapped.plant_model.n_q + 2].copy()


def _solve_staged(task, impact, seed, name, u1, rep1, max_iter, log, tag, version):
    """Stage 2: keep ``u1`` up to STAGE_MARGIN intervals past the end of the last contact of its
    replay, and re-solve the contact-free rest of the episode from the env's exact state there
    (the open-loop replay is very sensitive to the contact's momentum exchange: a 0.5 % error in it
    drifts theta by 0.03 rad by the episode's end, which the tracking term prices at ~20)."""
    n = len(u1)
    dt = build_problem(task, impact, seed, rep1["impacts"], version=version).control_dt
    cut = min(n - 1, max(int(ev.tau_end / dt) for ev in rep1["impacts"]) + STAGE_MARGIN)
    try:
        y = env_state_after(task, impact, seed, u1, cut, version)
    except OracleError as exc:
        log(f"[oracle]   {tag}: {exc}")
        return {"warm_start": name, "status": str(exc), "iterations": 0, "failed": True}, None
    prob = build_problem(task, impact, seed, [], start_interval=cut, y_start=np.r_[y, 0.0], version=version,
                         u_prev=float(u1[cut - 1]))
    try:
        sol = solve(prob, u1[cut:], max_iter=max_iter, progress=_progress(log, tag), accept_best=True)
    except OracleError as exc:
        log(f"[oracle]   {tag}: {exc}")
        return {"warm_start": name, "status": exc.status, "iterations": exc.iterations, "failed": True}, None
    u = np.r_[np.asarray(u1)[:cut], sol.u]
    rep = replay(task, impact, seed, u, version)
    log(f"[oracle]   {tag}: from interval {cut}: {sol.status} in {sol.iterations} iterations, {sol.wall_s:.1f} s; "
        f"replayed env cost {rep['cost']:.4f}")
    return _record(name, sol, prob, rep), u


def solve_cell(task: str, impact: str, seed: Optional[int] = None, *, max_iter: int = 150,
               cache_dir: Optional[Path] = None, log=print, version: str = DEFAULT_VERSION,
               warm_starts: Optional[list] = None) -> dict:
    """Solve one cell of the reward ``version`` from every warm start (or those named in
    ``warm_starts``), replay, keep the best replayed cost, write the cache.

    With an impact the solve is staged: stage 1 solves the whole episode with the smoothed
    contact; stage 2 keeps its currents through its replayed contacts and re-solves the rest from
    the env's exact state after them (:func:`_solve_staged`).
    """
    env_id(version)
    results, classical = [], {}
    for name in _warm_starts(task, impact, seed, cache_dir, version):
        warm = _warm_episode(task, impact, seed, name, cache_dir, version)
        if name in WARM_STARTS[task]:  # every classical episode's cost is recorded (cheap), solved from or not
            classical[name] = {"cost": warm["cost"], "terms": warm["terms"], "diverged": warm["diverged"]}
        if warm_starts is not None and name not in warm_starts:
            continue
        if warm["diverged"]:
            log(f"[oracle] {task}/{impact}: warm start {name} diverges in the env (cost {warm['cost']:.4g}); skipped")
            continue
        log(f"[oracle] {task}/{impact}/{'nominal' if seed is None else seed}: warm start {name}: env cost {warm['cost']:.4f}")
        run, u1, rep1 = _solve_once(task, impact, seed, name, warm["impacts"], warm["current_A"], max_iter, log,
                                    f"{name} stage 1", version)
        run.update(warm_cost=warm["cost"], warm_terms=warm["terms"], stage=1, u_A=_listed(u1))
        results.append(run)
        if impact != "none" and not run["failed"] and rep1["impacts"]:  # a replay diverging after them is re-solved
            run2, u2 = _solve_staged(task, impact, seed, name, u1, rep1, max_iter, log, f"{name} stage 2", version)
            run2.update(warm_cost=warm["cost"], warm_terms=warm["terms"], stage=2, u_A=_listed(u2))
            results.append(run2)
    # a solution counts only if its replay beats its own warm start's episode in the env
    ok = [r for r in results if not r["failed"] and not r["replay_diverged"] and r["replayed_cost"] < r["warm_cost"]]
    if not ok:
        raise OracleError("no solution whose env replay beats its warm start" if results else "no warm start", 0)
    best = min(ok, key=lambda r: r["replayed_cost"])
    per_warm = {}
    for r in ok:  # each warm start's best replayed cost
        per_warm[r["warm_start"]] = min(per_warm.get(r["warm_start"], math.inf), r["replayed_cost"])
    record = {"key": cell_key(task, impact, seed, version), "task": task, "impact": impact, "seed": seed,
              "scenario": SCENARIO, "reward_version": version, "env_id": env_id(version), "cost": best["replayed_cost"],
              "terms": best["replayed_terms"], "best_warm_start": best["warm_start"],
              "per_warm_start": per_warm,
              "spread": {"min": min(per_warm.values()), "max": max(per_warm.values())},
              "warm_costs": {r["warm_start"]: r["warm_cost"] for r in results}, "classical": classical,
              "u_A": best["u_A"], "runs": [{k: v for k, v in r.items() if k not in ("u_A", "_impacts")} for r in results]}
    path = cache_path(task, impact, seed, cache_dir, version)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1))
    log(f"[oracle] wrote {path} (oracle cost {record['cost']:.4f})")
    return record


def _warm_starts(task, impact, seed, cache_dir, version) -> list:
    """The warm starts of a cell: the task's classical controllers, and with an impact the cached
    oracle solution of the same cell without impact (``"oracle_none"``, same version) where there is one."""
    names = list(WARM_STARTS[task])
    if impact != "none" and cache_path(task, "none", seed, cache_dir, version).exists():
        names.append("oracle_none")
    return names


def _warm_episode(task, impact, seed, name, cache_dir, version) -> dict:
    """The warm start's episode in the cell's env: a controller's, or the replay of ``oracle_none``."""
    if name == "oracle_none":
        u = json.loads(cache_path(task, "none", seed, cache_dir, version).read_text())["u_A"]
        return replay(task, impact, seed, u, version)
    return run_controller(task, impact, seed, name, version)


def _listed(u):
    return None if u is None else [float(x) for x in u]


def oracle_cost(task: str, impact: str, seed: Optional[int] = None, cache_dir: Optional[Path] = None,
                version: str = DEFAULT_VERSION) -> Optional[float]:
    """The cached oracle cost of a cell under the reward ``version`` ("v1" or "v0"; its env replay),
    or None where no solution is cached."""
    path = cache_path(task, impact, seed, cache_dir, version)
    if not path.exists():
        return None
    cost = json.loads(path.read_text()).get("cost")
    return float(cost) if cost is not None and math.isfinite(cost) else None


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``sc-gym oracle``."""
    ap.add_argument("--task", choices=["position", "speed"], required=True)
    ap.add_argument("--impact", choices=["none", "gmb", "cfm", "cfm_emc"], required=True)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--seed", type=int, default=None, help="a randomized plant draw (evaluation seed); default nominal")
    g.add_argument("--seeds", type=int, default=None, help="the first N evaluation seeds' draws (1000000 up)")
    ap.add_argument("--reward-version", choices=sorted(ENV_IDS), default=DEFAULT_VERSION,
                    help=f"the env whose reward is solved and replayed: v1 = {sc_gym.ENV_ID_V1} (default), v0 = {sc_gym.ENV_ID}")
    ap.add_argument("--warm-start", action="append", default=None, metavar="NAME",
                    help="solve only from this warm start (repeatable; default all: "
                         + "; ".join(f"{t} {', '.join(n)}" for t, n in WARM_STARTS.items()) + ", oracle_none)")
    ap.add_argument("--max-iter", type=int, default=150)
    ap.add_argument("--out", type=Path, default=None, help="cache folder (default results/oracle)")


def run(args: argparse.Namespace) -> int:
    """``sc-gym oracle``: solve and cache the cell(s); 1 when a cell has no solution (nothing written)."""
    seeds = [args.seed] if args.seeds is None else [1_000_000 + i for i in range(args.seeds)]
    status = 0
    for seed in seeds:
        try:
            solve_cell(args.task, args.impact, seed, max_iter=args.max_iter, cache_dir=args.out,
                       log=lambda s: print(s, flush=True), version=args.reward_version, warm_starts=args.warm_start)
        except OracleError as exc:
            print(f"[oracle] {args.task}/{args.impact}/{seed}: no solution ({exc}); nothing written", flush=True)
            status = 1
    return status


def main(argv=None) -> int:
    """``python -m agents.oracle ...``."""
    return command_main("sc-gym oracle", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())


def summary_table(metrics_csv: Optional[Path] = None, cache_dir: Optional[Path] = None,
                  version: str = DEFAULT_VERSION) -> str:
    """Markdown table of the cached nominal cells of the reward ``version`` beside the classical
    controllers' costs: v0, the evaluation's ``metrics.csv`` (nominal rows; mean over its seeds);
    v1, the classical episodes the cache recorded (the nominal plant is deterministic)."""
    import csv

    v1 = env_id(version) != sc_gym.ENV_ID
    names = ("tracking", "vibration", "speed", "current", "current_rate") if v1 else ("tracking", "vibration", "current")
    rows = []
    if not v1:
        path = Path(metrics_csv or CACHE_DIR.parent / "eval" / "metrics.csv")
        rows = [r for r in csv.DictReader(path.open()) if r["randomized"] == "0" and not r["controller"].startswith("agent:")]
    lines = ["| task | impact | oracle cost | " + " | ".join(n.replace("_", " ") for n in names)
             + " | best classical | warm starts (oracle cost) | IPOPT (iterations, s) |",
             "|---|---|---|" + "---|" * len(names) + "---|---|---|"]
    for task in ("position", "speed"):
        for impact in ("none", "gmb", "cfm", "cfm_emc"):
            p = cache_path(task, impact, None, cache_dir, version)
            if not p.exists():
                lines.append(f"| {task} | {impact} | (not solved) |" + " |" * len(names) + " | | |")
                continue
            rec = json.loads(p.read_text())
            cls = {}
            for r in rows:
                if r["task"] == task and r["impact"] == impact:
                    cls.setdefault(r["controller"], []).append(float(r["cost"]))
            for n, c in rec.get("classical", {}).items() if v1 else ():
                cls[n] = [c["cost"]]
            name, cost = min(((n, float(np.mean(v))) for n, v in cls.items()), key=lambda t: t[1])
            t = rec["terms"]
            per = {}
            for r in rec["runs"]:
                if not r.get("failed") and not r.get("replay_diverged"):
                    per[r["warm_start"]] = min(per.get(r["warm_start"], math.inf), r["replayed_cost"])
            warm = ", ".join(f"{k} {v:.3f}" for k, v in per.items())
            ipopt = "; ".join(f"{r['warm_start']} s{r.get('stage', 1)}: {r['iterations']}, {r.get('wall_s', float('nan')):.0f}"
                              for r in rec["runs"] if not r.get("failed"))
            split = " | ".join(f"{t[n]:.3f}" if n in t else "–" for n in names)
            lines.append(f"| {task} | {impact} | {rec['cost']:.3f} | {split} | "
                         f"{name} {cost:.3f} ({100 * (1 - rec['cost'] / cost):.0f} % lower) | {warm} | {ipopt} |")
    return "\n".join(lines)
