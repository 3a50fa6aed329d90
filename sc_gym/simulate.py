"""Simulation of the slider-crank under a controller and impact (SPEC §5).

Two integrators sample the run on the grid tau = 0, dt, 2 dt, ..., tau_end:

* ``"reference"``: SciPy ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12 per component) with event
  location for contact onset/offset and GMB jumps; independent Python impact code.
* ``"rk4"``: the fast path. Compiled fixed-step RK4 (``sc_gym._kernels``) with contact onset and
  end located by root-finding on the step length inside the sub-step, sub-steps refined to 64
  per contact half-period while a CFM contact lasts.

Units at this boundary: ``q = [theta (rad), g (m)]``, ``dq = dq/dtau`` (rad/tau, m/tau),
``x_P`` (m), ``v_P = dx_P/dtau`` (m/tau), ``u`` (A), ``F`` (N), tau = omega_ref t.

Controllers follow the python-control input/output convention (SPEC §5): ``n_states``,
``initial_state(plant)``, ``derivative(tau, xc, plant, u_applied)`` and
``current(tau, xc, plant)``; their states are integrated with the plant by both integrators.
A plain callable ``(tau, plant) -> amperes`` is a stateless controller.

Prescribed crank motion (``theta_profile=f``, ``f(tau) -> (theta, theta', theta'')``; SPEC §11):
theta follows f exactly and g, x_P, v_P are integrated with it (the g-rows of eq. 17);
``traj.u`` is the current the motor must supply (inverse dynamics from the theta-row).  The
reference integrator calls f at every right-hand-side and event evaluation.  The rk4 path calls
f once per run on a node grid of spacing substep/2 (the stage times of the regular sub-steps;
vectorised when f accepts an array and agrees with its scalar calls) and the compiled kernel
interpolates between nodes by quintic Hermite polynomials from (theta, theta', theta''),
exact at the nodes and O(h^6) between them (contact root-finding, refined contact sub-steps);
the grid samples hold f's own values.  An impact then meets a crank of infinite drive
stiffness: GMB gives H = (1 + r_e) m_P xi_dot^- and no jump of the mechanism's velocities (the
impulsive motor torque is not in ``traj.u``); CFM's force acts on B and, with
``axial_stiffening``, on the rod's bending through the axial force.

Validity figures (SPEC §11): every Trajectory has ``deflection_ratio`` = ||G||/l and
``axial_load_ratio`` = the largest compressive axial force along the rod over P_cr, from the
rigid-body axial force at each sample (``sc_gym.fidelity``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, List, NamedTuple, Optional, Sequence

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from . import _kernels as kern
from ._figures import sample_figures
from .dynamics import SliderCrankModel
from .impact import (
    MODEL_CODES,
    ImpactEvent,
    cfm_coefficients,
    cfm_damping_ratio,
    emc_effective_mass,
    gmb_impulse,
    gmb_jump,
)
from .params import HOLDS, IMPACT_MODELS, INTEGRATORS, ConfigError, Scenario, positive_number

__all__ = ["PlantState", "Trajectory", "simulate", "as_controller", "DEFAULT_SUBSTEP", "grid_of", "controller_rk4",
           "impact_events", "checked_current"]

#: largest RK4 sub-step in tau outside contact (the accuracy contract of SPEC §5 holds with it)
DEFAULT_SUBSTEP = 0.005
REF_RTOL = 1e-10
REF_ATOL = 1e-12


class PlantState(NamedTuple):
    """What a controller sees: tau, q (rad, m), dq (rad/tau, m/tau), x_P (m), v_P (m/tau)."""

    tau: float
    q: np.ndarray
    dq: np.ndarray
    x_P: float
    v_P: float

    @classmethod
    def from_vector(cls, tau: float, y: np.ndarray) -> "PlantState":
        """From the integrators' state vector ``y = [q (k), q' (k), x_P, v_P, I]`` (``sc_gym._kernels``)."""
        k = (len(y) - 3) // 2
        return cls(float(tau), y[:k].copy(), y[k : 2 * k].copy(), float(y[2 * k]), float(y[2 * k + 1]))

    def vector(self) -> np.ndarray:
        """The integrators' state vector of this plant state (contact impulse I = 0)."""
        return np.concatenate([self.q, self.dq, [self.x_P, self.v_P, 0.0]]).astype(float)


# ----------------------------------------------------------------------------------------
# controllers
# ----------------------------------------------------------------------------------------
class _Stateless:
    """Adapter: a plain callable ``(tau, plant) -> amperes`` as a controller with no states."""

    n_states = 0
    task = None

    def __init__(self, fn: Callable):
        self._fn = fn
        self.name = getattr(fn, "__name__", "callable")

    def initial_state(self, plant: PlantState) -> np.ndarray:
        return np.zeros(0)

    def derivative(self, tau, xc, plant, u_applied) -> np.ndarray:
        return np.zeros(0)

    def current(self, tau, xc, plant) -> float:
        return self._fn(tau, plant)


def as_controller(controller) -> Optional[Any]:
    """A controller object from a controller, a plain callable or None (no input)."""
    if controller is None:
        return None
    if hasattr(controller, "current") and hasattr(controller, "n_states"):
        return controller
    if callable(controller):
        return _Stateless(controller)
    raise ConfigError(
        f"controller = {controller!r}: must be a controller (n_states, initial_state, derivative, "
        "current), a callable (tau, plant) -> amperes, or None"
    )


# ----------------------------------------------------------------------------------------
# the result
# ----------------------------------------------------------------------------------------
@dataclass
class Trajectory:
    """A simulated run sampled on the grid ``tau`` (SPEC §5).

    Attributes
    ----------
    tau : (N,) tau grid.
    q, dq : (N, n+1) co-ordinates [theta (rad), g (m)] and their tau-derivatives.
    u : (N,) current applied (A), after the limit; ``u_cmd`` the controller's demand.
    x_P, v_P : (N,) free slider position (m) and velocity (m/tau).
    F : (N,) contact force at the samples (N); a CFM contact is far shorter than the grid,
        see ``impacts[i].trace_F``.
    impacts : list of ImpactEvent.
    xc : (N, n_states) controller states.
    deflection_ratio : (N,) ||G|| / l.
    axial_load_ratio : (N,) largest compressive |N| / P_cr along the rod (SPEC §11).
    """

    tau: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    x_P: np.ndarray
    v_P: np.ndarray
    F: np.ndarray
    impacts: List[ImpactEvent]
    xc: np.ndarray
    deflection_ratio: np.ndarray
    axial_load_ratio: np.ndarray
    impact: str = "none"
    integrator: str = "rk4"
    hold: str = "zoh"
    dt: float = 0.02
    side: Optional[int] = None
    current_limit: Optional[float] = None

    @property
    def theta(self) -> np.ndarray:
        return self.q[:, 0]

    @property
    def dtheta(self) -> np.ndarray:
        return self.dq[:, 0]

    @property
    def g(self) -> np.ndarray:
        return self.q[:, 1:]

    @property
    def G_norm(self) -> np.ndarray:
        """||G|| = sqrt(sum g_i^2) per sample, m."""
        return np.sqrt(np.sum(self.q[:, 1:] ** 2, axis=1))

    def energy(self, model: SliderCrankModel) -> np.ndarray:
        """Mechanical energy of the mechanism per sample (J; P's kinetic energy excluded)."""
        w = model.omega_ref
        return np.array([model.total_energy(q, w * dq) for q, dq in zip(self.q, self.dq)])

    def __repr__(self) -> str:
        return (
            f"Trajectory({len(self.tau)} samples to tau={self.tau[-1]:g}, impact={self.impact!r}, "
            f"integrator={self.integrator!r}, {len(self.impacts)} impact(s))"
        )


# ----------------------------------------------------------------------------------------
# argument resolution
# ----------------------------------------------------------------------------------------
def _finite_vec(v, name: str, n_q: int) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1)
    if arr.shape[0] > n_q:
        raise ConfigError(f"{name} has {arr.shape[0]} entries; at most n_modes + 1 = {n_q} allowed")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} = {arr.tolist()}: all entries must be finite")
    out = np.zeros(n_q)
    out[: arr.shape[0]] = arr
    return out




def _resolve_controller(name: str, model, scenario, current_limit):
    """A scenario names its controller; the controller library (a higher layer) registers
    itself as the resolver when imported."""
    import importlib

    try:
        baselines = importlib.import_module("baselines")
    except ImportError:  # pragma: no cover - the package ships baselines
        raise ConfigError(
            f"scenario '{scenario.name}' names controller '{name}', but the controller package "
            "'baselines' cannot be imported; pass controller= explicitly"
        ) from None
    return baselines.make(name, model, scenario=scenario, current_limit=current_limit)


def grid_of(tau_end: float, dt: float) -> np.ndarray:
    """The sample grid 0, dt, 2 dt, ..., tau_end (a last shorter interval ends exactly at tau_end)."""
    n = int(math.floor(tau_end / dt + 1e-9))
    grid = np.arange(n + 1, dtype=float) * dt
    if abs(grid[-1] - tau_end) <= 1e-9 * dt:
        grid[-1] = tau_end
    elif grid[-1] < tau_end:
        grid = np.append(grid, tau_end)
    return grid


# ----------------------------------------------------------------------------------------
# the integrators: one class each, same interface
# ----------------------------------------------------------------------------------------
class _Run:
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
        self.prm, self.a, self.b, self.kmod, self.cmod = model.kernel_args

    def plant(self, tau: float, y: np.ndarray) -> PlantState:
        k = self.k
        return PlantState(float(tau), y[:k].copy(), y[k : 2 * k].copy(), float(y[2 * k]), float(y[2 * k + 1]))

    def force(self, y) -> float:
        if self.cs[kern.CS_ACTIVE] == 0.0:
            return 0.0
        return kern.contact_force(y, self.side, self.cs[kern.CS_K], self.cs[kern.CS_MU], self.prm, self.k)

    def _event(self, code, tau0, tau1, imp, xid_in, xid_out, K, mu, m_i, tr_tau, tr_F, peak):
        self.events.append(_impact_event(code, tau0, tau1, imp, xid_in, xid_out, K, mu, m_i, tr_tau, tr_F, peak))


_MODEL_NAMES = {1: "gmb", 2: "cfm", 3: "cfm_emc"}


def _impact_event(code, tau0, tau1, imp, xid_in, xid_out, K, mu, m_i, tr_tau, tr_F, peak) -> ImpactEvent:
    return ImpactEvent(model=_MODEL_NAMES[int(code)], tau_start=float(tau0), tau_end=float(tau1), impulse=float(imp),
                       peak_force=float(peak), xi_dot_in=float(xid_in), xi_dot_out=float(xid_out),
                       trace_tau=np.asarray(tr_tau, float), trace_F=np.asarray(tr_F, float), stiffness=float(K),
                       hysteresis=float(mu), mass_i=float(m_i))


def _parabolic_peak(t: np.ndarray, F: np.ndarray) -> float:
    """Peak of sampled F refined by a parabola through the largest sample and its neighbours."""
    if F.size == 0:
        return float("nan")
    i = int(np.argmax(F))
    if 0 < i < F.size - 1:
        t0, t1, t2 = t[i - 1 : i + 2]
        f0, f1, f2 = F[i - 1 : i + 2]
        # Lagrange parabola through three (possibly unevenly spaced) points
        d = (t0 - t1) * (t0 - t2) * (t1 - t2)
        A = (t2 * (f1 - f0) + t1 * (f0 - f2) + t0 * (f2 - f1)) / d
        B = (t2 * t2 * (f0 - f1) + t1 * t1 * (f2 - f0) + t0 * t0 * (f1 - f2)) / d
        C = (t1 * t2 * (t1 - t2) * f0 + t2 * t0 * (t2 - t0) * f1 + t0 * t1 * (t0 - t1) * f2) / d
        if A < 0:
            tv = -B / (2 * A)
            if t0 <= tv <= t2:
                return float(max(f1, C - B * B / (4 * A)))
    return float(F[i])


class _RK4Run(_Run):
    """The compiled fixed-step path (zero-order hold only)."""

    STAGE_ROWS = 1 << 16
    TRACE_ROWS = 1 << 16
    EVENT_ROWS = 256

    def __init__(self, model, impact, side, ctrl, substep, prof=None):
        super().__init__(model, impact, side, ctrl)
        self.h = float(substep)
        self.prof = prof  # profile table (theta_profile) or None
        self.record = self.nc > 0
        self.rec = np.empty((self.STAGE_ROWS if self.record else 4, self.ny + 2))
        self.trace = np.empty((self.TRACE_ROWS, 2))
        self.evbuf = np.empty((self.EVENT_ROWS, kern.N_EV))
        self.counts = np.zeros(kern.N_CT, dtype=np.int64)
        self._tr_tau: list = []  # (tau, F) samples of the running contact, one array per interval
        rig = model.rig
        self.r_e = rig.restitution
        self.xi_m = rig.max_penetration
        self.m_B = rig.slider_mass

    def interval(self, t0, t1, y, xc, u):
        c = self.counts
        c[:] = 0
        if self.prof is None:
            kern.advance(
                y, t0, t1, u, self.h, self.code, self.side, self.r_e, self.c_ratio, self.xi_m, self.m_B,
                self.cs, self.prm, self.a, self.b, self.kmod, self.cmod, self.record, self.rec,
                self.trace, self.evbuf, c,
            )
        else:
            kern.advance(
                y, t0, t1, u, self.h, self.code, self.side, self.r_e, self.c_ratio, self.xi_m, self.m_B,
                self.cs, self.prm, self.a, self.b, self.kmod, self.cmod, self.record, self.rec,
                self.trace, self.evbuf, c, self.prof,
            )
        status = int(c[3])
        if status != kern.OK:
            msg = {
                kern.ERR_STAGE_BUFFER: "too many sub-steps in one control interval",
                kern.ERR_TRACE_BUFFER: "too many contact samples in one control interval",
                kern.ERR_EVENT_BUFFER: "too many impacts in one control interval",
                kern.ERR_ZENO: "more than 10000 contact onsets in one control interval (chattering contact)",
                kern.ERR_NONFINITE: "the state became non-finite",
            }[status]
            raise RuntimeError(f"rk4 integrator stopped in tau [{t0:g}, {t1:g}]: {msg}{_stiffening_hint(self.model, y)}")
        # contact traces and finished events
        nt = int(c[1])
        if nt:
            self._tr_tau.append(self.trace[:nt].copy())
        if int(c[2]):
            evs, self._tr_tau = impact_events(self.evbuf[: int(c[2])], self._tr_tau)
            self.events.extend(evs)
        if self.nc:
            xc = controller_rk4(self.ctrl, self.rec[: int(c[0])], xc, u)
        return y, xc


def controller_rk4(ctrl, rec: np.ndarray, xc: np.ndarray, u: float) -> np.ndarray:
    """A controller's states after one zero-order-hold interval: RK4 along the plant's recorded
    stage states ``rec`` (rows [tau, h, y], four per accepted sub-step; the plant does not depend
    on xc inside the interval, so this is the coupled RK4 step).  ``u``: the applied current (A)."""
    for s0 in range(0, rec.shape[0], 4):
        h = rec[s0, 1]
        ks = []
        xs = xc
        for st in range(4):
            row = rec[s0 + st]
            if st == 1 or st == 2:
                xs = xc + 0.5 * h * ks[-1]
            elif st == 3:
                xs = xc + h * ks[-1]
            ks.append(np.asarray(ctrl.derivative(row[0], xs, PlantState.from_vector(row[0], row[2:]), u), float))
        xc = xc + h / 6.0 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
    return xc


def impact_events(rows: np.ndarray, traces: list):
    """ImpactEvents from the rk4 kernel's event rows (``_kernels.EV_*`` columns) and the contact
    samples gathered since the last finished CFM event (a list of (m, 2) arrays [tau, F]).
    Returns (events, traces left for a contact still running)."""
    out = []
    for e in rows:
        code = int(e[kern.EV_CODE])
        if code == 1:
            tt = FF = np.empty(0)
            peak = float("nan")
        else:
            tr = np.concatenate(traces) if traces else np.empty((0, 2))
            sel = (tr[:, 0] >= e[kern.EV_TAU0]) & (tr[:, 0] <= e[kern.EV_TAU1])
            tt, FF = tr[sel, 0], tr[sel, 1]
            peak = _parabolic_peak(tt, FF)
            # samples after this contact's end belong to the next one (a second contact in the same interval)
            rest = tr[tr[:, 0] > e[kern.EV_TAU1]]
            traces = [rest] if rest.shape[0] else []
        out.append(_impact_event(code, e[kern.EV_TAU0], e[kern.EV_TAU1], e[kern.EV_IMP], e[kern.EV_XID_IN],
                                 e[kern.EV_XID_OUT], e[kern.EV_K], e[kern.EV_MU], e[kern.EV_MI], tt, FF, peak))
    return out, traces


class _ReferenceRun(_Run):
    """SciPy DOP853 with event location (SPEC §5)."""

    def __init__(self, model, impact, side, ctrl, limit, continuous, profile=None):
        super().__init__(model, impact, side, ctrl)
        self.limit = limit
        self.continuous = continuous
        self.profile = profile  # _Profile (theta_profile) or None
        self._contact_segments: list = []  # dense outputs of the running contact
        self._dy = np.empty(self.ny)

    # right-hand side on [y, xc]
    def _fun(self, u_hold):
        ny, nc, ctrl, side = self.ny, self.nc, self.ctrl, self.side
        cs = self.cs
        active = cs[kern.CS_ACTIVE] != 0.0
        K, mu = cs[kern.CS_K], cs[kern.CS_MU]
        args = (self.prm, self.a, self.b, self.kmod, self.cmod)

        profile = self.profile

        def fun(t, Y):
            y = Y[:ny]
            out = np.empty(ny + nc)
            u = u_hold
            if self.continuous or nc:
                plant = self.plant(t, y)
                xc = Y[ny:]
                if self.continuous:
                    u = _apply_limit(checked_current(ctrl, t, xc, plant), self.limit) if ctrl is not None else 0.0
            dy = out[:ny]
            if profile is not None:
                th, thp, thpp = profile(t)
                kern.rhs_given(np.ascontiguousarray(y), th, thp, thpp, side, active, K, mu, *args, dy)
                return out
            kern.rhs(np.ascontiguousarray(y), u, side, active, K, mu, *args, dy)
            if nc:
                out[ny:] = ctrl.derivative(t, xc, plant, u)
            return out

        return fun

    def _gap_event(self, direction):
        ny, side, prm, k = self.ny, self.side, self.prm, self.k

        def ev(t, Y):
            return kern.gap(self._pin(t, Y[:ny]), side, prm, k)

        ev.terminal = True
        ev.direction = direction
        return ev

    def _kink_event(self):
        # K + mu xi_dot = 0: where the CFM force's clamp at zero engages (a kink in F)
        k, side, prm = self.k, self.side, self.prm
        K, mu = self.cs[kern.CS_K], self.cs[kern.CS_MU]
        w = self.model.omega_ref

        def ev(t, Y):
            Y = self._pin(t, Y[: self.ny])
            _, _, _, _, dxB = kern._kinematics(Y[0], w * Y[k], prm)
            xid = side * (dxB * w * Y[k] - w * Y[2 * k + 1])
            return K + mu * xid

        ev.terminal = True
        ev.direction = -1
        return ev

    def _pin(self, t, Y):
        """Y (contiguous) with theta, theta' set to the profile's at t (a copy when pinned)."""
        Y = np.array(Y, dtype=float)
        if self.profile is None:
            return Y
        th, thp, _ = self.profile(t)
        Y[0] = th
        Y[self.k] = thp
        return Y

    def interval(self, t0, t1, y, xc, u):
        Y = np.concatenate([y, xc])
        tau = t0
        ny = self.ny
        guard = 0
        while tau < t1:
            guard += 1
            if guard > 100000:
                raise RuntimeError(f"reference integrator: too many events in tau [{t0:g}, {t1:g}]")
            active = self.cs[kern.CS_ACTIVE] != 0.0
            events = []
            if self.code != 0:
                if active:
                    events = [self._gap_event(-1), self._kink_event()]
                else:
                    events = [self._gap_event(+1)]
            sol = solve_ivp(
                self._fun(u), (tau, t1), Y, method="DOP853", rtol=REF_RTOL, atol=REF_ATOL,
                events=events or None, dense_output=active,
            )
            if not sol.success and sol.status != 1:
                raise RuntimeError(f"reference integrator failed at tau = {sol.t[-1]:g}: {sol.message}"
                                   f"{_stiffening_hint(self.model, sol.y[:, -1])}")
            t_stop = sol.t[-1]
            if active:
                self._contact_segments.append((sol.t[0], t_stop, sol.sol))
            fired = [i for i, te in enumerate(sol.t_events or []) if len(te)] if sol.status == 1 else []
            if not fired:
                Y = self._pin(t1, sol.y[:, -1])
                tau = t1
                break
            i = fired[0]
            te = float(sol.t_events[i][0])
            Y = self._pin(te, np.array(sol.y_events[i][0], dtype=float))
            tau = te
            if active and i == 1:
                continue  # kink of the force law: restart the step sequence there
            if active:
                self._end_contact(te, Y)
            else:
                Y = self._onset(te, Y)
        return Y[:ny], Y[ny:]

    def _onset(self, te, Y):
        model, k, side = self.model, self.k, self.side
        w = model.omega_ref
        y = Y[: self.ny]
        q = y[:k]
        qd = w * y[k : 2 * k]
        vP = w * y[2 * k + 1]
        xid = side * (float(model.J_B(q) @ qd) - vP)
        if xid <= 0:
            return Y
        rig = model.rig
        if self.code == 1 and self.profile is not None:
            # prescribed crank: the drive takes the impulse (m_B,eff = infinity), q' unchanged
            H = gmb_impulse(math.inf, rig.free_slider_mass, xid, rig.restitution)
            Y = Y.copy()
            Y[2 * k + 1] += side * H / rig.free_slider_mass / w
            Y[2 * k + 2] += H
            xid_out = side * (float(model.J_B(q) @ qd) - (vP + side * H / rig.free_slider_mass))
            self._event(1, te, te, H, xid, xid_out, np.nan, np.nan, math.inf, [], [], np.nan)
            return Y
        if self.code == 1:
            dqd, dvP, H = gmb_jump(model, q, qd, vP, int(side))
            Y = Y.copy()
            Y[k : 2 * k] += dqd / w
            Y[2 * k + 1] += dvP / w
            Y[2 * k + 2] += H
            xid_out = side * (float(model.J_B(q) @ (qd + dqd)) - (vP + dvP))
            self._event(1, te, te, H, xid, xid_out, np.nan, np.nan, model.effective_mass_B(q), [], [], np.nan)
            return Y
        m_i = emc_effective_mass(model, q, qd) if self.code == 3 else rig.slider_mass
        K, mu = cfm_coefficients(m_i, rig.free_slider_mass, xid, rig.max_penetration, rig.restitution, rig.cfm_damping)
        cs = self.cs
        cs[kern.CS_ACTIVE] = 1.0
        cs[kern.CS_K] = K
        cs[kern.CS_MU] = mu
        cs[kern.CS_MI] = m_i
        cs[kern.CS_TAU0] = te
        cs[kern.CS_I0] = Y[2 * k + 2]
        cs[kern.CS_XID_IN] = xid
        self._contact_segments = []
        return Y

    def _end_contact(self, te, Y):
        k, side = self.k, self.side
        w = self.model.omega_ref
        cs = self.cs
        y = Y[: self.ny]
        xid_out = side * (float(self.model.J_B(y[:k]) @ (w * y[k : 2 * k])) - w * y[2 * k + 1])
        # the contact's force history from the dense output, and its peak
        tr_t, tr_F = [], []
        best = (-1.0, None)
        for a, b, dense in self._contact_segments:
            ts = np.linspace(a, b, 129)
            Fs = np.array([self._force_of(self._pin(t, dense(t)[: self.ny])) for t in ts])
            tr_t.append(ts)
            tr_F.append(Fs)
            j = int(np.argmax(Fs))
            if Fs[j] > best[0]:
                best = (Fs[j], (dense, ts[max(j - 1, 0)], ts[min(j + 1, len(ts) - 1)]))
        peak = best[0]
        if best[1] is not None:
            dense, lo, hi = best[1]
            if hi > lo:
                r = minimize_scalar(lambda t: -self._force_of(self._pin(t, dense(t)[: self.ny])), bounds=(lo, hi),
                                    method="bounded",
                                    options={"xatol": 1e-15})
                peak = max(peak, -r.fun)
        tt = np.concatenate(tr_t) if tr_t else np.empty(0)
        FF = np.concatenate(tr_F) if tr_F else np.empty(0)
        self._event(self.code, cs[kern.CS_TAU0], te, Y[2 * k + 2] - cs[kern.CS_I0], cs[kern.CS_XID_IN], xid_out,
                    cs[kern.CS_K], cs[kern.CS_MU], cs[kern.CS_MI], tt, FF, peak)
        cs[kern.CS_ACTIVE] = 0.0
        self._contact_segments = []

    def _force_of(self, Y):
        return kern.contact_force(np.ascontiguousarray(Y[: self.ny]), self.side, self.cs[kern.CS_K],
                                  self.cs[kern.CS_MU], self.prm, self.k)


def _stiffening_hint(model, y) -> str:
    """Why a run with axial_stiffening may stop: the first-order model's acceleration matrix
    (Mhat with K_G[N_1] g in column theta of the g-rows) turns singular at large deflection."""
    if not model.rig.axial_stiffening or model.n_modes == 0:
        return ""
    G = float(np.linalg.norm(np.asarray(y, float)[1 : model.n_q]))
    return (f" (axial_stiffening: ||G||/l = {G / model.rig.rod_length:.3g} here; far past the validity range "
            "the first-order geometric-stiffness model's acceleration matrix becomes singular, see sc_gym.fidelity)")


def checked_current(ctrl, tau, xc, plant) -> float:
    """The controller's current as a finite float (A), or a clear ValueError."""
    u = ctrl.current(tau, xc, plant)
    try:
        u = float(u)
    except (TypeError, ValueError):
        raise ValueError(f"controller '{getattr(ctrl, 'name', ctrl)}' returned current {u!r} at tau = {tau:g}: "
                         "must be a real number (A)") from None
    if not math.isfinite(u):
        raise ValueError(f"controller '{getattr(ctrl, 'name', ctrl)}' returned current {u!r} at tau = {tau:g}: "
                         "must be finite (A)")
    return u


def _apply_limit(u: float, limit: Optional[float]) -> float:
    if limit is None:
        return u
    return min(max(u, -limit), limit)


# ----------------------------------------------------------------------------------------
# the public entry point
# ----------------------------------------------------------------------------------------
def simulate(
    model: SliderCrankModel,
    *,
    tau_end: Optional[float] = None,
    q0: Optional[Sequence[float]] = None,
    dq0: Optional[Sequence[float]] = None,
    impact: Optional[str] = None,
    controller=None,
    integrator: Optional[str] = None,
    dt: Optional[float] = None,
    hold: Optional[str] = None,
    scenario: Optional[Scenario] = None,
    x_P0: Optional[float] = None,
    side: Optional[int] = None,
    current_limit: Optional[float] = None,
    theta_profile: Optional[Callable] = None,
    substep: Optional[float] = None,
) -> Trajectory:
    """Simulate the mechanism on the grid tau = 0, dt, ..., tau_end.

    Every keyword left at None takes the scenario's value when ``scenario`` is given, else its
    fallback: ``tau_end`` required; ``q0``, ``dq0`` zeros; ``impact`` "none"; ``integrator``
    "rk4"; ``dt`` 0.02; ``hold`` "zoh" for rk4, "continuous" for reference; no current limit.
    A keyword given explicitly always wins.

    Parameters
    ----------
    model : SliderCrankModel
    tau_end : float
        End of the run, tau.
    q0, dq0 : array_like
        Initial [theta (rad), g (m)] and [theta' (rad/tau), g' (m/tau)]; shorter than n+1 is
        padded with zeros for the modes.
    impact : {"none", "gmb", "cfm", "cfm_emc"}
    controller : controller object, callable ``(tau, plant) -> A``, or None (no current)
    integrator : {"reference", "rk4"}
    dt : float
        Output grid and control interval, tau.
    hold : {"zoh", "continuous"}
        ``zoh``: the current is sampled at each grid instant and held; ``continuous``: evaluated
        at every right-hand-side call (reference integrator only).
    scenario : Scenario, optional
    x_P0 : float
        Initial position of P (m); with ``side`` required by any impact model.
    side : {+1, -1}
        P lies on B's +x (+1) or -x (-1) side.
    current_limit : float, optional
        Clip the applied current to +-limit (A).  A bare call applies none; a scenario applies
        its own (or the rig's rating where the scenario leaves it out).
    theta_profile : callable, optional
        ``f(tau) -> (theta, theta', theta'')``: the crank follows f exactly (inverse dynamics);
        ``traj.u`` is then the current the motor must supply.
    substep : float, optional
        rk4 only: the largest sub-step in tau (default ``DEFAULT_SUBSTEP``).

    Returns
    -------
    Trajectory
    """
    if not isinstance(model, SliderCrankModel):
        raise ConfigError(f"model = {model!r}: must be a SliderCrankModel")
    sc = scenario
    if sc is not None and not isinstance(sc, Scenario):
        raise ConfigError(f"scenario = {sc!r}: must be a Scenario (sc_gym.load_scenario(name))")
    n_q = model.n_q
    # --- resolve keywords: explicit > scenario > fallback
    if tau_end is None:
        if sc is None:
            raise ConfigError("tau_end is required (or pass scenario=)")
        tau_end = sc.tau_end
    tau_end = positive_number("tau_end", tau_end)
    theta0_given = q0 is not None and np.size(q0) > 0
    dtheta0_given = dq0 is not None and np.size(dq0) > 0
    if q0 is None:
        q0 = [sc.theta0] if sc is not None else []
    if dq0 is None:
        dq0 = [sc.dtheta0] if sc is not None else []
    q0 = _finite_vec(q0, "q0", n_q)
    dq0 = _finite_vec(dq0, "dq0", n_q)
    if impact is None:
        impact = sc.impact if sc is not None else "none"
    if impact not in IMPACT_MODELS:
        raise ConfigError(f"impact = {impact!r}: must be one of {list(IMPACT_MODELS)}")
    if integrator is None:
        integrator = sc.integrator if sc is not None else "rk4"
    if integrator not in INTEGRATORS:
        raise ConfigError(f"integrator = {integrator!r}: must be one of {list(INTEGRATORS)}")
    if dt is None:
        dt = sc.control_dt if sc is not None else 0.02
    dt = positive_number("dt", dt)
    if dt > tau_end:
        raise ConfigError(f"dt = {dt!r}: must be <= tau_end = {tau_end!r}")
    if hold is None:
        hold = sc.hold if sc is not None else None
        if hold is None or (hold == "continuous" and integrator == "rk4" and integrator != sc.integrator):
            # fallback by integrator; a scenario written for the reference integrator's
            # continuous hold, run with integrator="rk4", gets rk4's only mode
            hold = "zoh" if integrator == "rk4" else "continuous"
    if hold not in HOLDS:
        raise ConfigError(f"hold = {hold!r}: must be one of {list(HOLDS)}")
    if hold == "continuous" and integrator == "rk4":
        raise ConfigError("hold = 'continuous' needs integrator = 'reference'; the rk4 path holds the current "
                          "over each dt (hold = 'zoh')")
    if x_P0 is None and sc is not None:
        x_P0 = sc.x_P0
    if side is None and sc is not None:
        side = sc.side
    if current_limit is None and sc is not None:
        current_limit = sc.resolved_current_limit(model.rig)
    if current_limit is not None:
        current_limit = positive_number("current_limit", current_limit)
    profile = None
    if theta_profile is not None:
        if controller is not None:
            raise ConfigError("theta_profile prescribes the crank's motion; controller must be None with it "
                              f"(got {controller!r})")
        profile = _Profile(theta_profile)
        th0, thp0, _ = profile(0.0)
        for given, name, val, ref in ((theta0_given, "q0[0]", q0[0], th0), (dtheta0_given, "dq0[0]", dq0[0], thp0)):
            if given and abs(val - ref) > 1e-9 * max(1.0, abs(ref)):
                raise ConfigError(f"{name} = {val!r} disagrees with theta_profile at tau = 0 ({ref!r}); "
                                  "leave it out or make them equal")
        q0[0] = th0
        dq0[0] = thp0
    if controller is None and sc is not None and sc.controller and profile is None:
        controller = _resolve_controller(sc.controller, model, sc, current_limit)
    ctrl = as_controller(controller)
    if substep is None:
        substep = DEFAULT_SUBSTEP
    substep = positive_number("substep", substep)
    # --- impact set-up
    if impact != "none":
        if x_P0 is None or side is None:
            raise ConfigError(f"impact = {impact!r} needs x_P0 (m) and side (+1/-1), from the scenario or the call; "
                              f"got x_P0 = {x_P0!r}, side = {side!r}")
        if side not in (1, -1):
            raise ConfigError(f"side = {side!r}: must be +1 or -1")
        x_P0 = float(x_P0)
        if not math.isfinite(x_P0):
            raise ConfigError(f"x_P0 = {x_P0!r}: must be finite (m)")
        xi0 = side * (model.x_B(q0) - x_P0)
        if xi0 > 0:
            raise ConfigError(f"start in penetration: x_P0 = {x_P0!r} m puts P {xi0:.3g} m inside B "
                              f"(x_B(0) = {model.x_B(q0):.6g} m, side = {side}); P must start on its side of B")
    else:
        x_P0 = float(x_P0) if x_P0 is not None else 0.0
    # --- run
    grid = grid_of(tau_end, dt)
    if integrator == "rk4":
        prof = profile.table(tau_end, substep) if profile is not None else None
        run = _RK4Run(model, impact, side, ctrl, substep, prof)
    else:
        run = _ReferenceRun(model, impact, side, ctrl, current_limit, hold == "continuous", profile)
    return _drive(run, model, grid, q0, dq0, x_P0, ctrl, current_limit, impact, integrator, hold, dt, side, profile)


class _Profile:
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


def _drive(run, model, grid, q0, dq0, x_P0, ctrl, limit, impact, integrator, hold, dt, side, profile=None):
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
        if ctrl is not None:
            UC[i] = checked_current(ctrl, tau, xc, run.plant(tau, y))
            U[i] = _apply_limit(UC[i], limit)
        if i == N - 1:
            break
        y, xc = run.interval(tau, grid[i + 1], y, xc, U[i])
        if not np.all(np.isfinite(y)):
            raise RuntimeError(f"the state became non-finite in tau [{tau:g}, {grid[i + 1]:g}]")
    q = Y[:, :k]
    G = np.sqrt(np.sum(q[:, 1:] ** 2, axis=1))
    # validity figures and, for a prescribed crank, the current it takes (inverse dynamics)
    u_req = np.zeros(N)
    ratio = np.empty(N)
    sample_figures(Y, U, F, THPP, profile is not None, float(side) if side is not None else 1.0,
                        *model.kernel_args, u_req, ratio)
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
