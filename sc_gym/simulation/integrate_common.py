"""What both integrators of ``simulate`` share: the run's contact state and impact events, the
prescribed crank profile, and the loop over the sample grid (zero-order hold or continuous)."""

from __future__ import annotations

import math
from typing import List

import numpy as np

from sc_gym.physics import kernels as kern
from sc_gym.physics.validity import sample_figures
from sc_gym.simulation.controller import PlantState, apply_limit, checked_current
from sc_gym.physics.impact import MODEL_CODES, ImpactEvent, cfm_damping_ratio
from sc_gym.physics.dynamics import max_stable_substep
from sc_gym.physics.params import ConfigError
from sc_gym.simulation.trajectory import Trajectory

__all__ = ["Run", "impact_event", "parabolic_peak", "stiffening_hint", "nonfinite_hint", "CrankProfile", "drive"]


class Run:
    """Shared state of one simulation: model, impact set-up and the contact state."""

    def __init__(self, model, impact, side, ctrl):
        self.model = model
        self.k = model.n_q
        self.ny = 2 * self.k + 3
        self.impact = impact
        self.code = MODEL_CODES[impact]
        self.side = float(side) if side is not None else 1.0
        self.ctrl = ctrl
        self.nc = ctrl.n_states if ctrl is not None else 0
        rig = model.rig
        self.c_ratio = cfm_damping_ratio(rig.restitution, rig.cfm_damping)
        self.cs = np.zeros(kern.N_CS)
        self.events: List[ImpactEvent] = []
        self.km = model.kernel_args
        self.prm = self.km.prm
        self.u_prev = 0.0  # A, the current applied over the previous control step

    def plant(self, tau: float, y: np.ndarray) -> PlantState:
        """The controller's view at tau, with ``u_prev`` (A) the current applied over the previous control
        step (set by the control loop)."""
        k = self.k
        return PlantState(float(tau), y[:k].copy(), y[k : 2 * k].copy(), float(y[2 * k]), float(y[2 * k + 1]),
                          self.u_prev)

    def force(self, y) -> float:
        if self.cs[kern.CS_ACTIVE] == 0.0:
            return 0.0
        return kern.contact_force(y, self.side, self.cs[kern.CS_K], self.cs[kern.CS_MU], self.prm, self.k)

    def _event(self, code, tau0, tau1, imp, xid_in, xid_out, K, mu, m_i, tr_tau, tr_F, peak):
        self.events.append(impact_event(code, tau0, tau1, imp, xid_in, xid_out, K, mu, m_i, tr_tau, tr_F, peak))


MODEL_NAMES = {1: "gmb", 2: "cfm", 3: "cfm_emc"}


def impact_event(code, tau0, tau1, imp, xid_in, xid_out, K, mu, m_i, tr_tau, tr_F, peak) -> ImpactEvent:
    return ImpactEvent(model=MODEL_NAMES[int(code)], tau_start=float(tau0), tau_end=float(tau1), impulse=float(imp),
                       peak_force=float(peak), xi_dot_in=float(xid_in), xi_dot_out=float(xid_out),
                       trace_tau=np.asarray(tr_tau, float), trace_F=np.asarray(tr_F, float), stiffness=float(K),
                       hysteresis=float(mu), mass_i=float(m_i))


def parabolic_peak(t: np.ndarray, F: np.ndarray) -> float:
    """Peak of sampled F refined by a parabola through the largest sample and its neighbours.

    The parabola is written about the largest sample's time (x = t - t_i): in absolute times the
    Lagrange coefficients cancel catastrophically (terms ~ t^3 F / dt^2 at t ~ 7 tau and
    dt ~ 1e-4 tau left about 1e-4 relative of the peak).
    """
    if F.size == 0:
        return float("nan")
    i = int(np.argmax(F))
    if 0 < i < F.size - 1:
        x0 = float(t[i - 1] - t[i])
        x2 = float(t[i + 1] - t[i])
        f0, f1, f2 = (float(v) for v in F[i - 1 : i + 2])
        s0 = (f0 - f1) / x0  # slopes of the chords to the neighbours
        s2 = (f2 - f1) / x2
        A = (s0 - s2) / (x0 - x2)  # f(x) = A x^2 + B x + f1
        B = s0 - A * x0
        if A < 0:
            xv = -B / (2 * A)
            if x0 <= xv <= x2:
                return max(f1, f1 - B * B / (4 * A))
    return float(F[i])


def stiffening_hint(model, y) -> str:
    """Why a run with axial_stiffening may stop: the first-order model's acceleration matrix
    (Mhat with K_G[N_1] g in column theta of the g-rows) turns singular at large deflection."""
    if not model.rig.axial_stiffening or model.n_modes == 0:
        return ""
    G = float(np.linalg.norm(np.asarray(y, float)[1 : model.n_q]))
    return (f" (axial_stiffening: ||G||/l = {G / model.rig.rod_length:.3g} here; far past the validity range "
            "the first-order geometric-stiffness model's acceleration matrix becomes singular, see sc_gym.physics.fidelity)")


def nonfinite_hint(model, y, substep=None) -> str:
    """Why a state became non-finite, for the error message: the last finite state's deflection and
    crank speed, whether the RK4 sub-step (tau) was within the highest mode's stability bound
    (:func:`sc_gym.physics.dynamics.max_stable_substep`) and, past the rod's validity range, that the
    model itself diverged (docs/fidelity.md)."""
    y = np.asarray(y, float)
    k = model.n_q
    l = model.rig.rod_length
    parts = []
    if np.all(np.isfinite(y[: 2 * k])):
        G = float(np.linalg.norm(y[1:k]))
        parts.append(f"last finite state: ||G||/l = {G / l:.3g}, theta' = {y[k]:.4g} rad/tau")
        if G > 0.1 * l:
            parts.append("the rod is far outside the linear rod model's range (docs/fidelity.md): the model "
                         "itself diverges")
    if substep is not None and model.n_modes:
        bound = max_stable_substep(model)
        where = "within" if substep <= bound else "past"
        parts.append(f"the RK4 sub-step {substep:.4g} tau is {where} the stability bound {bound:.4g} tau of mode "
                     f"{model.n_modes}")
    return (" (" + "; ".join(parts) + ")" if parts else "") + stiffening_hint(model, y)


class CrankProfile:
    """A prescribed crank motion f(tau) -> (theta, theta', theta''), checked at every call."""

    def __init__(self, f):
        if not callable(f):
            raise ConfigError(f"theta_profile = {f!r}: must be a callable tau -> (theta, theta', theta'')")
        self.f = f

    def __call__(self, tau: float):
        v = self.f(float(tau))
        try:
            th, thp, thpp = (float(c) for c in v)
        except (TypeError, ValueError):
            raise ConfigError(f"theta_profile({tau:g}) returned {v!r}: must return three numbers "
                              "(theta (rad), theta' (rad/tau), theta'' (rad/tau^2))") from None
        if not (math.isfinite(th) and math.isfinite(thp) and math.isfinite(thpp)):
            raise ValueError(f"theta_profile({tau:g}) = {(th, thp, thpp)!r}: must be finite")
        return th, thp, thpp

    def table(self, tau_end: float, substep: float) -> np.ndarray:
        """Rows [tau_j, theta, theta', theta''] on a uniform grid of spacing <= substep / 2 over
        [0, tau_end] (one node past the end), for the compiled rk4 path."""
        m = int(math.ceil(tau_end / (0.5 * substep) - 1e-9))
        delta = tau_end / m
        nodes = np.arange(m + 2, dtype=float) * delta
        vals = None
        try:  # vectorised, if f takes an array and agrees with its scalar calls
            with np.errstate(all="ignore"):
                v = self.f(nodes)
            if len(v) == 3:
                arr = np.array([np.broadcast_to(np.asarray(c, dtype=float), nodes.shape) for c in v])
                if arr.shape == (3, nodes.size) and np.all(np.isfinite(arr)):
                    probe = [0, nodes.size // 2, nodes.size - 1]
                    ok = all(np.allclose(arr[:, j], self(nodes[j]), rtol=1e-12, atol=1e-12) for j in probe)
                    if ok:
                        vals = arr
        except Exception:  # noqa: BLE001 - any failure of the vectorised call: fall back to scalar calls
            vals = None
        if vals is None:
            vals = np.array([self(t) for t in nodes]).T
        tab = np.empty((nodes.size, 4))
        tab[:, 0] = nodes
        tab[:, 1:] = vals.T
        return tab


def drive(run, model, grid, q0, dq0, x_P0, ctrl, limit, impact, integrator, hold, dt, side, profile=None):
    k = model.n_q
    ny = run.ny
    N = grid.shape[0]
    y = np.zeros(ny)
    y[:k] = q0
    y[k : 2 * k] = dq0
    y[2 * k] = x_P0
    nc = run.nc
    if ctrl is not None:
        xc = np.asarray(ctrl.initial_state(run.plant(0.0, y)), dtype=float).reshape(-1).copy()
        if xc.shape[0] != nc:
            raise ConfigError(f"controller '{ctrl.name}': initial_state has {xc.shape[0]} entries, n_states = {nc}")
    else:
        xc = np.zeros(0)
    Y = np.empty((N, ny))
    XC = np.empty((N, nc))
    U = np.zeros(N)
    UC = np.zeros(N)
    F = np.zeros(N)
    THPP = np.zeros(N)
    for i in range(N):
        tau = grid[i]
        if profile is not None:  # the samples hold f's own values
            y[0], y[k], THPP[i] = profile(tau)
        Y[i] = y
        XC[i] = xc
        F[i] = run.force(y)
        run.u_prev = U[i - 1] if i else 0.0
        if ctrl is not None:
            UC[i] = checked_current(ctrl, tau, xc, run.plant(tau, y))
            U[i] = apply_limit(UC[i], limit)
        if i == N - 1:
            break
        y, xc = run.interval(tau, grid[i + 1], y, xc, U[i])
        if not np.all(np.isfinite(y)):
            raise RuntimeError(f"the state became non-finite in tau [{tau:g}, {grid[i + 1]:g}]"
                               f"{nonfinite_hint(run.model, Y[i], getattr(run, 'h', None))}")
    q = Y[:, :k]
    G = np.sqrt(np.sum(q[:, 1:] ** 2, axis=1))
    # validity figures and, for a prescribed crank, the current it takes (inverse dynamics)
    u_req = np.zeros(N)
    ratio = np.empty(N)
    sample_figures(Y, U, F, THPP, profile is not None, float(side) if side is not None else 1.0,
                        model.kernel_args, u_req, ratio)
    if profile is not None:
        U = u_req
        UC = u_req.copy()
    return Trajectory(
        tau=grid,
        q=q.copy(),
        dq=Y[:, k : 2 * k].copy(),
        u=U,
        u_cmd=UC,
        x_P=Y[:, 2 * k].copy(),
        v_P=Y[:, 2 * k + 1].copy(),
        F=F,
        impacts=run.events,
        xc=XC,
        deflection_ratio=G / model.rig.rod_length,
        axial_load_ratio=ratio,
        impact=impact,
        integrator=integrator,
        hold=hold,
        dt=dt,
        side=side,
        current_limit=limit,
    )
