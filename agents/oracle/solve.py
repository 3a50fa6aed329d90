"""The staged solve of a cell: IPOPT from every warm start, with impact a second stage from the env's exact state after the contacts, the best replayed cost cached (see ``docs/oracle.md``)."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np

from agents.oracle.cache import DEFAULT_VERSION, SCENARIO, WARM_STARTS, cache_path, cell_key, env_id, listed
from agents.oracle.episodes import env_state_after, replay, run_controller
from agents.oracle.problem import build_problem
from sc_gym.oracle.problem import OracleError, solve

__all__ = ["STAGE1_FEAS_TOL", "STAGE_MARGIN", "solve_cell", "warm_start_names", "warm_episode"]


#: shooting-defect tolerance (scaled states) of stage 1's best iterate with impact: stage 2 re-solves
#: from the env's exact state after the contacts, and the replay judges, so stage 1 may be looser
STAGE1_FEAS_TOL = 1e-4


#: stage 2 of a solve with impact starts this many intervals after the last contact's end
STAGE_MARGIN = 3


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
    for name in warm_start_names(task, impact, seed, cache_dir, version):
        warm = warm_episode(task, impact, seed, name, cache_dir, version)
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
        run.update(warm_cost=warm["cost"], warm_terms=warm["terms"], stage=1, u_A=listed(u1))
        results.append(run)
        if impact != "none" and not run["failed"] and rep1["impacts"]:  # a replay diverging after them is re-solved
            run2, u2 = _solve_staged(task, impact, seed, name, u1, rep1, max_iter, log, f"{name} stage 2", version)
            run2.update(warm_cost=warm["cost"], warm_terms=warm["terms"], stage=2, u_A=listed(u2))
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
    tmp = path.with_name(path.name + ".part")  # atomic: a job killed mid-write leaves no half file behind
    tmp.write_text(json.dumps(record, indent=1))
    tmp.replace(path)
    log(f"[oracle] wrote {path} (oracle cost {record['cost']:.4f})")
    return record


def warm_start_names(task, impact, seed, cache_dir, version) -> list:
    """The warm starts of a cell: the task's classical controllers, and with an impact the cached
    oracle solution of the same cell without impact (``"oracle_none"``, same version) where there is one."""
    names = list(WARM_STARTS[task])
    if impact != "none" and cache_path(task, "none", seed, cache_dir, version).exists():
        names.append("oracle_none")
    return names


def warm_episode(task, impact, seed, name, cache_dir, version) -> dict:
    """The warm start's episode in the cell's env: a controller's, or the replay of ``oracle_none``."""
    if name == "oracle_none":
        u = json.loads(cache_path(task, "none", seed, cache_dir, version).read_text())["u_A"]
        return replay(task, impact, seed, u, version)
    return run_controller(task, impact, seed, name, version)

