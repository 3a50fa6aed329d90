"""Optimal-control oracle: the env's episode as a finite-horizon optimal control problem (docs/oracle.md).

Same plant (any rig or randomized draw, ``sc_gym.oracle.model``), zero-order-hold current per
control interval bounded by ``+-current_limit``, the reward of ``SliderCrankImpact-v0`` sampled as the
env samples it (at the end of each control interval, times the interval's length dtau; or v1's
reward, below), the same horizon, reference trajectory and initial state.  Direct multiple
shooting with classical RK4 sub-steps inside each interval, IPOPT through CasADi.

The v0 cost (docs/env.md, ``sc_gym.env.reward``) of the currents ``U_k`` (A) held on ``[tau_k, tau_k+1]``::

    tracking  = sum_k dtau_k w_e (e(tau_k+1) / e_scale)^2
    vibration = sum_k dtau_k w_G (||G(tau_k+1)|| / G_scale)^2
    current   = sum_k dtau_k w_u (U_k / current_limit)^2

with ``e = theta - theta_rm`` (position) or ``e = int (theta' - omega_rm) dtau = theta - theta(0) -
int omega_rm dtau`` (speed, eq. 44); either way ``e_k = theta_k - ref_k`` with ``ref_k`` computed
with NumPy (``oracle_model.reference_offsets``: exact discretisation of the linear reference model).  The env's caps of e and
||G|| at e_max, g_max and its divergence penalty are not in the problem (they do not bind on a
sensible solution; the replay in the real env prices them).  Terms are named functions of the
problem's trajectories (:data:`COST_TERMS`).

``version=1`` is the reward of ``SliderCrankImpact-v1`` (:data:`COST_TERMS_V1`): the tracking,
vibration and (speed task) speed terms integrate their running costs over each interval
(``OracleModel.interval_quadrature``: Gauss-Legendre over each RK4 sub-step of the quintic Hermite
interpolant of its end states, with the exact reference at the nodes; the env integrates the same
running costs by the trapezoid over its own, finer sub-steps), and a current-rate term prices each
change of the held current::

    tracking     = w_e int (e / e_scale)^2 dtau
    vibration    = w_G int (||G|| / G_scale)^2 dtau
    speed        = w_v int ((theta' - omega_rm) / v_scale)^2 dtau    (speed task, v_scale = v_scale_rel theta'*)
    current      = sum_k dtau_k w_u (U_k / current_limit)^2
    current_rate = sum_k w_du ((U_k - U_k-1) / current_limit)^2     (U_-1 = u_prev, 0 at the episode's start)

(the env's cap of the speed error at v_max_rel theta'* is not in the problem either).

This module is physics layer: it imports no controller and no env module.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from sc_gym.oracle.model import OracleModel, import_casadi, reference_offsets, reference_samples

__all__ = ["OracleTask", "ContactLaw", "OracleProblem", "OracleSolution", "OracleError", "solve",
           "reference_offsets", "simulate_open_loop", "objective_terms", "COST_TERMS", "COST_TERMS_V1",
           "V0_REWARD", "V1_REWARD"]

#: the v0 reward's defaults (configs/env.yaml ``reward``)
V0_REWARD = {"e_scale": 0.05, "G_scale": 0.003, "w_e": 1.0, "w_G": 1.0, "w_u": 0.01}
#: v1's added defaults (configs/env.yaml ``reward_v1``; ``v_max_rel``, the env's cap, is not in the problem)
V1_REWARD = {"w_du": 1.0, "w_v": 1.0, "v_scale_rel": 0.1}
#: IPOPT return statuses accepted as a solution
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class OracleError(RuntimeError):
    """IPOPT did not solve the problem; ``status`` is IPOPT's return status."""

    def __init__(self, status: str, iterations: int):
        super().__init__(f"IPOPT failed: return status {status!r} after {iterations} iterations")
        self.status = status
        self.iterations = iterations


@dataclass(frozen=True)
class OracleTask:
    """The env's task: what is tracked and where the episode starts.

    Attributes
    ----------
    task : {"position", "speed"}
    theta0_rad, dtheta0_rad_per_tau : float
        Initial crank angle (rad) and speed (rad/tau).
    target : float
        theta* (rad, position) or theta'* (rad/tau, speed).
    reference_a : sequence of float
        The reference model's coefficients, as the env's ``TrackingReference.coef.a``: position
        ``th''' = -a2 th'' - a1 th' - a0 (th - target)``, speed ``w'' = -a1 w' - a0 (w - target)``.
    x_P0_m : float
        P's initial position (m).
    side : {+1, -1}
        P's side of B.
    """

    task: str
    theta0_rad: float
    dtheta0_rad_per_tau: float
    target: float
    reference_a: tuple
    x_P0_m: float
    side: int


@dataclass(frozen=True)
class ContactLaw:
    """The smoothed CFM law of the problem (``sc_gym.oracle.model``): K = m* (kappa / xi_m)^2 and
    mu = c K / kappa with kappa the closing speed held at each contact's onset (as the env's law).

    Attributes
    ----------
    effective_mass_kg : float
        m* = m_i m_P / (m_i + m_P) (kg); 0 = no contact force (impact "none").
    damping_ratio : float
        c = mu kappa / K of the law (``sc_gym.physics.impact.cfm_damping_ratio``), dimensionless.
    max_penetration_m : float
        Design penetration xi_m (m).
    smoothing_m : float
        Softplus width of the penetration (m).
    tracking_rate_per_tau : float
        Rate (1/tau) at which the held onset speed follows the closing speed while apart, in the
        contact windows (outside them it is held).
    """

    effective_mass_kg: float = 0.0
    damping_ratio: float = 0.0
    max_penetration_m: float = 1e-4
    smoothing_m: float = 2.0e-6
    tracking_rate_per_tau: float = 100.0


# ----------------------------------------------------------------------------------------
# cost terms (named; each maps the problem's trajectories ``tr`` to a CasADi expression)
# ----------------------------------------------------------------------------------------
@dataclass
class Trajectories:
    """What a cost term sees: theta (rad) and ||G||^2 (m^2) at the intervals' ends (1, N), the
    held currents U (A, (1, N)) and, with v1, the integrals ``Q`` (3) over the episode of
    ``OracleModel.interval_quadrature``'s running costs."""

    theta: object
    G2: object
    U: object
    Q: object = None


def _tracking(prob, tr):
    e = tr.theta - import_casadi().DM(prob.reference[1:]).T
    return prob.reward["w_e"] * _dsum(prob.dtau, (e / prob.reward["e_scale"]) ** 2)


def _vibration(prob, tr):
    return prob.reward["w_G"] * _dsum(prob.dtau, tr.G2 / prob.reward["G_scale"] ** 2)


def _current(prob, tr):
    return prob.reward["w_u"] * _dsum(prob.dtau, (tr.U / prob.current_limit) ** 2)


def _dsum(dtau, v):
    ca = import_casadi()
    return ca.dot(ca.DM(dtau), ca.vec(v))


def _tracking_v1(prob, tr):
    return prob.reward["w_e"] / prob.reward["e_scale"] ** 2 * tr.Q[0]


def _vibration_v1(prob, tr):
    return prob.reward["w_G"] / prob.reward["G_scale"] ** 2 * tr.Q[1]


def _current_rate(prob, tr):
    ca = import_casadi()
    prev = ca.horzcat(ca.DM(float(prob.u_prev)), tr.U[:, :-1])
    return prob.reward["w_du"] * ca.sumsqr((tr.U - prev) / prob.current_limit)


def _speed(prob, tr):
    v_scale = prob.reward["v_scale_rel"] * abs(prob.task.target)
    return prob.reward["w_v"] / v_scale**2 * tr.Q[2]


#: v0's cost terms, in ``info["reward_terms"]`` order: name -> f(problem, trajectories)
COST_TERMS = {"tracking": _tracking, "vibration": _vibration, "current": _current}
#: v1's cost terms of the position task, in ``info["reward_terms"]`` order (the speed task adds ``speed``)
COST_TERMS_V1 = {"tracking": _tracking_v1, "vibration": _vibration_v1, "current": _current,
                 "current_rate": _current_rate}


@dataclass
class OracleProblem:
    """One env episode as an optimal control problem.

    Parameters
    ----------
    model : OracleModel
        The plant.
    task : OracleTask
        Task, reference and initial state.
    impact : {"none", "gmb", "cfm", "cfm_emc"}
        The env's impact model; any model but "none" needs ``contact`` (the smoothed law standing
        in for it in the problem).
    tau_end, control_dt : float
        Horizon and control interval (tau); the grid is ``0, dt, 2 dt, ..`` with a shorter last
        interval where tau_end is not a multiple of dt (as the env's).
    current_limit : float
        Bound on the held current (A).
    contact : ContactLaw, optional
        The contact law of the intervals outside every contact window.
    substep : float
        Largest RK4 sub-step outside the contact windows (tau; the env's default is 1/60).
    contact_windows : sequence of (first, last, ContactLaw)
        Control intervals ``first..last`` (inclusive) that may hold a contact: integrated with
        ``fine_substep`` and with their own contact law (a CFM law's K and mu are fixed at each
        contact's onset, so successive contacts have their own).
    fine_substep : float
        RK4 sub-step in the contact windows (tau).
    reward : dict, optional
        ``e_scale`` (rad), ``G_scale`` (m), ``w_e``, ``w_G``, ``w_u`` (default :data:`V0_REWARD`);
        with v1 also ``w_du``, ``w_v``, ``v_scale_rel`` (missing ones from :data:`V1_REWARD`).
    terms : dict, optional
        Cost terms (default :data:`COST_TERMS`; v1: :data:`COST_TERMS_V1`, with ``speed`` in the speed task).
    version : {0, 1}
        The env version whose reward is the cost (``SliderCrankImpact-v0`` / ``-v1``).
    u_prev : float
        v1: the current held before the first interval (A; 0 at the episode's start, the previous
        stage's last current in a later stage).
    start_interval : int
        Solve only the episode's intervals from this one on (a later stage of a staged solve), from
        the state ``y_start`` at its start (tau units, the model's state layout; the held onset
        speed may be 0); the grid, reference and cost are the episode's from there on, and the
        contact windows' indices count from ``start_interval``.
    y_start : array_like, optional
    keep_apart : bool
        Constrain B to stay behind P (``xi <= 0``) at every grid point after the start: a contact-free
        stage must not touch P again.
    """

    model: OracleModel
    task: OracleTask
    impact: str
    tau_end: float
    control_dt: float
    current_limit: float
    contact: ContactLaw = field(default_factory=ContactLaw)
    substep: float = 1.0 / 60.0
    contact_windows: Sequence[tuple] = ()
    fine_substep: float = 1.0 / 600.0
    reward: Optional[dict] = None
    terms: Optional[dict] = None
    start_interval: int = 0
    y_start: Optional[np.ndarray] = None
    keep_apart: bool = False
    version: int = 0
    u_prev: float = 0.0

    def __post_init__(self):
        _check_problem(self)
        if self.version == 1:
            self.reward = {**V0_REWARD, **V1_REWARD, **(self.reward or {})}
            if self.terms is None:
                self.terms = dict(COST_TERMS_V1, **({"speed": _speed} if self.task.task == "speed" else {}))
        else:
            self.reward = dict(V0_REWARD) if self.reward is None else self.reward
            self.terms = dict(COST_TERMS) if self.terms is None else self.terms
        n = int(math.floor(self.tau_end / self.control_dt + 1e-9))
        grid = self.control_dt * np.arange(n + 1)
        if self.tau_end - grid[-1] > 1e-9 * self.control_dt:
            grid = np.append(grid, self.tau_end)
        j0 = int(self.start_interval)
        if not (0 <= j0 < len(grid) - 1):
            raise ValueError(f"start_interval = {self.start_interval!r}: must be an interval index in [0, {len(grid) - 1})")
        self.grid = grid[j0:]
        self.dtau = np.diff(self.grid)
        self.n_intervals = len(self.dtau)
        self.reference = reference_offsets(self.task, grid)[j0:]
        self.y0 = self.model.initial_state(self.task.theta0_rad, self.task.dtheta0_rad_per_tau, self.task.x_P0_m)
        if j0 > 0 or self.y_start is not None:
            ys = np.asarray(self.y_start, float).reshape(-1) if self.y_start is not None else None
            if ys is None or ys.shape != self.y0.shape or not np.all(np.isfinite(ys)):
                raise ValueError(f"y_start = {self.y_start!r}: a later stage needs a finite start state of "
                                 f"{self.y0.shape[0]} entries (tau units)")
            self.y0 = ys
        c = self.contact if self.impact != "none" else ContactLaw()
        #: contact parameters per interval, (6, n_intervals): m*, c, xi_m, w, side, lam
        self.p = np.tile(_law_vector(c, self.task.side, False), (self.n_intervals, 1)).T.copy()
        self.fine = np.zeros(self.n_intervals, bool)
        for first, last, law in self.contact_windows:
            if not (0 <= int(first) <= int(last) < self.n_intervals):
                raise ValueError(f"contact window ({first}, {last}): must satisfy 0 <= first <= last < "
                                 f"{self.n_intervals} (interval indices)")
            if self.impact != "none":
                self.p[:, int(first):int(last) + 1] = _law_vector(law, self.task.side, True)[:, None]
            self.fine[int(first):int(last) + 1] = True

    def n_sub(self, j: int) -> int:
        """RK4 sub-steps of interval j (the smallest number not longer than the sub-step)."""
        h = self.fine_substep if self.fine[j] else self.substep
        return max(1, int(math.ceil(self.dtau[j] / h - 1e-9)))

    @property
    def state_scale(self) -> np.ndarray:
        """Scale of each state (rad, m, rad/tau, m/tau, m, m/tau, m/s) for IPOPT's variables."""
        k = self.model.n_q
        s = np.ones(self.model.n_y)
        s[1:k] = 1e-3
        s[k] = 0.1
        s[k + 1:2 * k] = 1e-3
        s[2 * k] = 0.1
        s[2 * k + 1] = 0.01
        s[2 * k + 2] = 0.1
        return s


def _law_vector(law: ContactLaw, side: int, window: bool) -> np.ndarray:
    return np.array([law.effective_mass_kg, law.damping_ratio, law.max_penetration_m, law.smoothing_m, float(side),
                     law.tracking_rate_per_tau if window else 0.0])


def _check_problem(p: OracleProblem) -> None:
    for name in ("tau_end", "control_dt", "current_limit", "substep", "fine_substep"):
        v = getattr(p, name)
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} = {v!r}: must be a finite number > 0")
    if p.version not in (0, 1):
        raise ValueError(f"version = {p.version!r}: must be 0 or 1 (SliderCrankImpact-v0, -v1)")
    if not (isinstance(p.u_prev, (int, float, np.floating)) and abs(p.u_prev) <= p.current_limit):
        raise ValueError(f"u_prev = {p.u_prev!r}: must be a current (A) within +-current_limit = {p.current_limit!r}")
    if p.control_dt > p.tau_end:
        raise ValueError(f"control_dt = {p.control_dt!r}: must be <= tau_end = {p.tau_end!r}")
    if p.impact not in ("none", "gmb", "cfm", "cfm_emc"):
        raise ValueError(f"impact = {p.impact!r}: must be one of ['none', 'gmb', 'cfm', 'cfm_emc']")
    if p.task.task not in ("position", "speed"):
        raise ValueError(f"task = {p.task.task!r}: must be 'position' or 'speed'")
    if p.task.side not in (1, -1):
        raise ValueError(f"side = {p.task.side!r}: must be +1 or -1")
    laws = [p.contact] + [w[2] for w in p.contact_windows]
    if p.impact != "none" and not all(law.effective_mass_kg > 0 and law.max_penetration_m > 0 for law in laws):
        raise ValueError(f"contact.effective_mass_kg = {p.contact.effective_mass_kg!r}: impact {p.impact!r} "
                         "needs contact laws with m* > 0 (kg) and xi_m > 0 (m)")


@dataclass
class OracleSolution:
    """An optimal current sequence.

    Attributes
    ----------
    u : ndarray
        Current per control interval (A).
    cost_model : float
        The problem's cost (the model's, not the env's replay).
    terms : dict
        The cost split into its named terms.
    status : str
        IPOPT's return status.
    iterations : int
    wall_s : float
        Solve time (s), building the NLP included.
    y : ndarray
        The model's states on the grid, (n_intervals + 1, n_y), tau units.
    best_iteration : int
        The iteration whose iterate is returned (``iterations`` unless a best feasible iterate).
    """

    u: np.ndarray
    cost_model: float
    terms: dict
    status: str
    iterations: int
    wall_s: float
    y: np.ndarray
    best_iteration: int = -1


# ----------------------------------------------------------------------------------------
def checked_currents(problem: OracleProblem, u, name: str = "u_warm") -> np.ndarray:
    """``u`` as a float array of one current per interval within the limit, or a clear ValueError."""
    arr = np.asarray(u, dtype=float).reshape(-1)
    if arr.shape[0] != problem.n_intervals:
        raise ValueError(f"{name} has {arr.shape[0]} entries; the problem has {problem.n_intervals} control "
                         "intervals (one current in A per interval)")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(f"{name}[{bad[0]}] = {float(arr[bad[0]])!r}: every current must be finite (A)")
    over = np.flatnonzero(np.abs(arr) > problem.current_limit * (1 + 1e-12))
    if over.size:
        raise ValueError(f"{name}[{over[0]}] = {float(arr[over[0]])!r} A: must lie within +-current_limit = "
                         f"{problem.current_limit!r} A")
    return arr


def _interval_functions(problem: OracleProblem) -> dict:
    """CasADi interval Function per distinct sub-step count of the problem."""
    return {ns: problem.model.interval(ns) for ns in sorted({problem.n_sub(j) for j in range(problem.n_intervals)})}


def simulate_open_loop(problem: OracleProblem, u) -> np.ndarray:
    """The model's states (n_intervals + 1, n_y) under the held currents ``u`` (A): the problem's
    own discretisation (so a warm start satisfies its shooting constraints)."""
    u = checked_currents(problem, u, "u")
    fns = _interval_functions(problem)
    ys = np.empty((problem.n_intervals + 1, problem.model.n_y))
    ys[0] = problem.y0
    for j in range(problem.n_intervals):
        ys[j + 1] = np.asarray(fns[problem.n_sub(j)](ys[j], u[j], problem.p[:, j], problem.dtau[j])).ravel()
    return ys


def objective_terms(problem: OracleProblem, u) -> dict:
    """The problem's cost terms (name -> value, the NLP's objective split) of the held currents
    ``u`` (A) and the states they give on the problem's own discretisation."""
    u = checked_currents(problem, u, "u")
    _, term_fn, names, *_ = _build_nlp(problem)
    x = np.concatenate([(simulate_open_loop(problem, u) / problem.state_scale).ravel(), u / problem.current_limit])
    return {name: float(v) for name, v in zip(names, term_fn(x))}


# ----------------------------------------------------------------------------------------
# the NLP: direct multiple shooting
# ----------------------------------------------------------------------------------------
def _build_nlp(problem: OracleProblem):
    """(nlp dict, terms Function of x, bounds) of the problem, in scaled variables
    ``x = [vec(X / scale), U / current_limit]``."""
    ca = import_casadi()
    N, nx, k = problem.n_intervals, problem.model.n_y, problem.model.n_q
    S = problem.state_scale
    Xs = ca.MX.sym("X", nx, N + 1)
    A = ca.MX.sym("A", 1, N)
    X = ca.repmat(ca.DM(S), 1, N + 1) * Xs
    U = problem.current_limit * A
    defects = []
    v1 = problem.version >= 1
    if v1:
        samples = reference_samples(problem.task, problem.grid, [problem.n_sub(j) for j in range(N)])
    Q = ca.MX.zeros(3) if v1 else None
    for ns in sorted({problem.n_sub(j) for j in range(N)}):
        idx = [j for j in range(N) if problem.n_sub(j) == ns]
        nxt = [j + 1 for j in idx]
        args = [X[:, idx], U[:, idx], ca.DM(problem.p[:, idx]), ca.DM(problem.dtau[idx]).T]
        if v1:
            Y1, Qs = problem.model.interval_quadrature(ns).map(len(idx))(*args, ca.DM(np.array([samples[j] for j in idx]).T))
            Q = Q + ca.sum2(Qs)
        else:
            Y1 = problem.model.interval(ns).map(len(idx))(*args)
        defects.append(ca.vec((Y1 - X[:, nxt]) / ca.repmat(ca.DM(S), 1, len(idx))))
    theta = X[0, 1:]
    G2 = ca.sum1(X[1:k, 1:] ** 2) if k > 1 else ca.MX.zeros(1, N)
    tr = Trajectories(theta, G2, U, Q)
    terms = {name: fn(problem, tr) for name, fn in problem.terms.items()}
    x = ca.vertcat(ca.vec(Xs), ca.vec(A))
    f = sum(terms.values())
    lbx = np.full(x.shape[0], -np.inf)
    ubx = np.full(x.shape[0], np.inf)
    lbx[:nx] = ubx[:nx] = problem.y0 / S
    lbx[nx * (N + 1):] = -1.0
    ubx[nx * (N + 1):] = 1.0
    g = ca.vertcat(*defects)
    ubg = np.zeros(g.shape[0])
    if problem.keep_apart:  # xi = side (x_B - x_P) <= 0 at tau_1 .. tau_N
        xB = problem.model.terms.map(N)(X[:k, 1:], ca.DM.zeros(k, N))[3]
        gap = float(problem.task.side) * (xB - X[2 * k, 1:])
        g = ca.vertcat(g, ca.vec(gap) / 1e-3)
        ubg = np.r_[ubg, np.zeros(N)]
    lbg = np.zeros(g.shape[0])
    lbg[len(lbg) - (N if problem.keep_apart else 0):] = -np.inf
    nlp = {"x": x, "f": f, "g": g}
    term_fn = ca.Function("terms", [x], list(terms.values()))
    return nlp, term_fn, list(terms), lbx, ubx, lbg, ubg


def _cost_hessian(nlp):
    """``hess_lag`` Function of IPOPT with the cost's Hessian alone, ``lam_f d^2 f / dx^2`` (its
    upper triangle; constant for the quadratic v0 cost)."""
    ca = import_casadi()
    x = nlp["x"]
    H = ca.triu(ca.hessian(nlp["f"], x)[0])
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", nlp["g"].shape[0])
    p = ca.MX.sym("p", 0)
    return ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [lam_f * H], ["x", "p", "lam_f", "lam_g"],
                       ["hess_gamma_x_x"])


def _iteration_callback(n_x: int, n_g: int, progress: Optional[Callable], every: int, feas_tol: float,
                        n_eq: Optional[int] = None):
    """A CasADi iteration callback: calls ``progress(iteration, cost)`` every ``every`` iterations and
    keeps the best iterate whose shooting defects are all below ``feas_tol`` (``.best``: (cost,
    iteration, x) or None)."""
    ca = import_casadi()

    class _Iterations(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.it = 0
            self.best = None
            self.construct("oracle_iterations", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name == "f":
                return ca.Sparsity.scalar()
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(n_x)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(n_g)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            f = float(arg[1])
            gv = np.asarray(arg[2]).ravel()
            ne = n_g if n_eq is None else n_eq
            viol = max(float(np.max(np.abs(gv[:ne]))) if ne else 0.0,
                       float(np.max(gv[ne:])) if n_g > ne else 0.0)
            if viol < feas_tol and (self.best is None or f < self.best[0]):
                self.best = (f, self.it, np.asarray(arg[0]).ravel().copy())
            if progress is not None and self.it % every == 0:
                progress(self.it, f)
            self.it += 1
            return [0]

    return _Iterations()


def solve(problem: OracleProblem, u_warm, *, max_iter: int = 500, tol: float = 1e-8, acceptable_tol: float = 1e-4,
          progress: Optional[Callable[[int, float], None]] = None, progress_every: int = 10,
          accept_best: bool = False, feas_tol: float = 1e-6, hessian: str = "exact",
          ipopt_options: Optional[dict] = None) -> OracleSolution:
    """Solve the problem with IPOPT from the warm-start currents ``u_warm`` (A, one per interval).

    The warm-start states come from simulating ``u_warm`` on the problem's own discretisation.
    ``progress(iteration, cost)`` is called every ``progress_every`` IPOPT iterations.  Any IPOPT
    status but a solve raises OracleError, unless ``accept_best``: then the best iterate seen
    whose shooting defects (scaled states) are all below ``feas_tol`` is returned, if it is better
    than the warm start (its status says "best feasible iterate"; the long-horizon problem with
    contact is non-convex and IPOPT can wander off after a good early iterate).
    IPOPT stops at ``tol``, or "acceptably" after 5 iterations in a row with the scaled NLP error
    below ``acceptable_tol``, shooting defects below 1e-8 and a relative cost change below 1e-6
    (the long-horizon problem is non-convex: past a local optimum the cost creeps down slowly).
    ``hessian="gauss-newton"`` gives IPOPT the cost's Hessian only (constant; the
    constraints' curvature is left out: a generalised Gauss-Newton method, cheap per iteration but
    slow to converge here); ``"exact"`` (default) lets CasADi build the full Hessian of the Lagrangian.
    """
    ca = import_casadi()
    u_warm = checked_currents(problem, u_warm)
    if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
        raise ValueError(f"max_iter = {max_iter!r}: must be an integer >= 1")
    t0 = time.perf_counter()
    nlp, term_fn, names, lbx, ubx, lbg, ubg = _build_nlp(problem)
    y_warm = simulate_open_loop(problem, u_warm)
    x0 = np.concatenate([(y_warm / problem.state_scale).ravel(), u_warm / problem.current_limit])
    opts = {"ipopt.max_iter": int(max_iter), "ipopt.tol": tol, "ipopt.acceptable_tol": acceptable_tol,
            "ipopt.acceptable_iter": 5, "ipopt.acceptable_constr_viol_tol": 1e-8,
            "ipopt.acceptable_obj_change_tol": 1e-6,
            "ipopt.print_level": int(os.environ.get("ORACLE_IPOPT_PRINT", "0")), "ipopt.sb": "yes", "print_time": False}
    n_eq = int(np.sum(np.isfinite(lbg)))  # the shooting defects come first; then any xi <= 0 rows
    callback = _iteration_callback(x0.size, nlp["g"].shape[0], progress, progress_every, feas_tol, n_eq)
    opts["iteration_callback"] = callback
    opts.update({f"ipopt.{k}": v for k, v in (ipopt_options or {}).items()})
    if hessian == "gauss-newton":
        opts["hess_lag"] = _cost_hessian(nlp)
    elif hessian != "exact":
        raise ValueError(f"hessian = {hessian!r}: must be 'gauss-newton' or 'exact'")
    solver = ca.nlpsol("oracle", "ipopt", nlp, opts)
    res = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    stats = solver.stats()
    status, iters = str(stats["return_status"]), int(stats["iter_count"])
    x = np.asarray(res["x"]).ravel()
    best_iteration = iters
    if status not in SOLVED:
        best = callback.best
        if not (accept_best and best is not None and best[1] > 0):
            raise OracleError(status, iters)
        x, best_iteration = best[2], best[1]
        status = f"best feasible iterate ({best_iteration}; IPOPT: {status})"
    nx, N = problem.model.n_y, problem.n_intervals
    y = x[:nx * (N + 1)].reshape(N + 1, nx) * problem.state_scale
    u = np.clip(x[nx * (N + 1):] * problem.current_limit, -problem.current_limit, problem.current_limit)
    terms = {name: float(v) for name, v in zip(names, term_fn(x))}
    return OracleSolution(u=u, cost_model=float(sum(terms.values())), terms=terms, status=status, iterations=iters,
                          wall_s=time.perf_counter() - t0, y=y, best_iteration=best_iteration)
