"""LQR tracking on the linearized plant with rigid-model feed-forward (beyond the paper):
``lqr`` (position) and ``lqr_speed`` (speed); docs/controllers.md.

**Position** (``lqr``).  The plant (eq. 5, tau units) linearized at rest at ``(theta_0, g*)`` with
the current as input::

    x = [theta - theta_rm, g - g*, theta' - theta_rm', g', z],   z = int (theta - theta_rm) dtau
    x' = A(theta_0) x + B(theta_0) dU

(``z`` adds integral action).  ``U = U_ff(theta_rm, theta_rm', theta_rm'') - K(theta) x`` with
``U_ff`` the inverse dynamics of the rigid-rod (n_modes = 0) model of the rig along the reference (47).

**Speed** (``lqr_speed``).  The plant linearized along the constant-speed motion ``theta' = theta'*``
(:func:`motion_linearization`, the velocity terms included) with the angle error of eq. (44), the
integral of the speed error::

    x = [e, g, theta' - omega_rm, g'],   e = int (theta' - omega_rm) dtau = theta - theta_ref

``U = U_ff(theta - e, omega_rm, omega_rm') - K(theta) x``: the rigid model's inverse dynamics along the
reference angle and speed (46).  ``e`` is the env tracker's own state (the plant's angle lag), so it
needs no anti-windup.

**Weights** (``weights``).  ``bryson``: ``Q = diag(1/x_max^2)``, ``R = 1/u_max^2`` (the ``*_max`` of
``configs/controllers.yaml``).  ``reward``: Q and R from the terms of the v1 reward
(``configs/env.yaml``, :func:`reward_weights`): ``w_e / e_scale^2`` on the tracking error,
``w_G / G_scale^2`` on every modal co-ordinate (``||G||^2 = sum g_i^2``), for speed ``w_v / v_scale^2``
on the speed error, ``w_u / limit^2`` on the current above the feed-forward, and the current-rate
term ``w_du ((U_k - U_{k-1}) / limit)^2`` exactly as the env prices it: the design is sampled-data
(``control.dlqr`` on the zero-order-hold plant at the control step ``dt``, running costs times dt)
with the previous step's current as a state, ``p = u_prev - U_ff`` (``PlantState.u_prev``, the
current applied over the previous step), and the input-rate cost ``w_du/limit^2 (u - p)^2`` per step
(its cross term in dlqr's N).  Then ``U = U_ff - K(theta) [x; p]``: the law answers a sudden error in
the same step, and a saturated step feeds the applied current back (no windup through p).  The
position task's ``z`` has no reward term and keeps its Bryson weight ``1/z_max^2``.

**Scheduling** (``schedule: true``, the default).  The crank-rod coupling Mhat_{theta, g_i} changes
sign along a half revolution (+rhoA r l/pi at theta = 0, the opposite at theta = pi), and the input
gain A1 Qhat varies about 4x, so one LQR designed at theta* = 2 pi drives the rod's modes unstable
from theta = pi.  K(theta) is designed on a grid of frozen-theta linearizations (every
``grid_deg`` degrees, linear interpolation, periodic in theta).  Where a mode decouples from the
crank (mode 2 at theta = pi/2, 3pi/2) the pair is not stabilizable in the undamped model, so the
design model carries a small modal damping ratio ``design_damping`` (the plant keeps its own).
``schedule: false`` gives the plain LQR designed at theta* (position) or theta = 0 (speed).

Anti-windup: conditional integration of z (frozen while the applied current sits at the limit and
integrating would push the demand further past it).
"""

from __future__ import annotations

import math

import numpy as np

from sc_gym.physics.params import ConfigError, config_dir, read_yaml

from baselines import vsc_kernels as F
from baselines import compiled as C
from .antiwindup import conditional_rate, limit_value
from .base import TrackingController, check_positive
from .stabilizer import equilibrium, jacobians
from .vsc import rigid_model

__all__ = ["LQR", "LQRSpeed", "plant_linearization", "motion_linearization", "v1_reward", "reward_weights",
           "sampled_lqr", "WEIGHTS"]

#: the ``weights`` options of lqr and lqr_speed
WEIGHTS = ("bryson", "reward")


def plant_linearization(model, theta_star):
    """(A, B) of the plant linearized at rest at (theta*, g*), tau units, for
    ``x = [dq (n+1), dq' (n+1), z]`` with z' = x[0]."""
    k = model.n_q
    w = model.omega_ref
    qs = equilibrium(model, theta_star)
    Mh = model.effective_terms(qs, np.zeros(k))[0]
    Nq, Nd = jacobians(model, qs)
    Mi = np.linalg.inv(Mh)
    A = np.zeros((2 * k + 1, 2 * k + 1))
    A[:k, k : 2 * k] = np.eye(k)
    A[k : 2 * k, :k] = -Mi @ Nq / w**2
    A[k : 2 * k, k : 2 * k] = -Mi @ Nd / w
    A[2 * k, 0] = 1.0
    B = np.zeros(2 * k + 1)
    B[k : 2 * k] = Mi @ model.Q_hat() / w**2
    return A, B, qs


def motion_linearization(model, theta0: float, speed: float):
    """(A, B) of the plant linearized along the constant-speed motion through ``theta0`` (rad) at
    ``theta' = speed`` (rad/tau), g = g' = 0, with the current that holds the rigid model at that
    speed; tau units, ``x = [dq (n+1), dq' (n+1)]``.

    Central differences of the model's accelerations (eq. 17) in q, q' and U: the velocity
    (Coriolis and centripetal) terms and the current's q-dependent input gain are in A.
    """
    k = model.n_q
    w = model.omega_ref
    q0 = np.zeros(k)
    q0[0] = theta0
    qd0 = np.zeros(k)
    qd0[0] = speed * w  # rad/s
    rig0 = rigid_model(model)
    u0 = F.rigid_inverse_dynamics(float(theta0), float(speed), 0.0, w, rig0.kernel_args)
    l = model.rig.rod_length
    A = np.zeros((2 * k, 2 * k))
    A[:k, k:] = np.eye(k)
    for j in range(k):
        h = 1e-6 if j == 0 else 1e-6 * l
        dq = np.zeros(k)
        dq[j] = h
        A[k:, j] = (model.accel(q0 + dq, qd0, u0) - model.accel(q0 - dq, qd0, u0)) / (2 * h) / w**2
        hv = 1e-3 * w * (1.0 if j == 0 else l)
        dv = np.zeros(k)
        dv[j] = hv
        A[k:, k + j] = (model.accel(q0, qd0 + dv, u0) - model.accel(q0, qd0 - dv, u0)) / (2 * hv) / w
    hu = 1e-3
    B = np.zeros(2 * k)
    B[k:] = (model.accel(q0, qd0, u0 + hu) - model.accel(q0, qd0, u0 - hu)) / (2 * hu) / w**2
    return A, B


def v1_reward() -> dict:
    """The v1 reward's weights and scales as floats: ``configs/env.yaml``'s sections ``reward`` and
    ``reward_v1`` (docs/env.md), read where a controller prices its design by the reward."""
    cfg = read_yaml(config_dir() / "env.yaml", "env settings")
    return {**{k: float(v) for k, v in cfg["reward"].items()}, **{k: float(v) for k, v in cfg["reward_v1"].items()}}


def reward_weights(task: str, control_dt: float, current_limit) -> dict:
    """LQR weights (tau units) from the terms of the v1 reward in ``configs/env.yaml`` (docs/env.md).

    Returns
    -------
    dict
        Per tau: ``q_e`` (1/rad^2) on the tracking error, ``q_G`` (1/m^2) on each modal
        co-ordinate, ``r_u`` (1/A^2) on the current; per control step: ``r_du`` (1/A^2) on the
        current's change ``U_k - U_{k-1}``; for speed also ``w_v`` and ``v_scale_rel`` (the speed
        error's weight is ``w_v / (v_scale_rel theta'*)^2``).  ``control_dt`` (tau) is checked
        here and used by the design.
    """
    if current_limit is None:
        raise ConfigError("weights = 'reward' prices the current relative to the current limit; this controller "
                          "has none (give a current_limit)")
    rw = v1_reward()
    lim2 = float(current_limit) ** 2
    out = dict(q_e=rw["w_e"] / rw["e_scale"] ** 2, q_G=rw["w_G"] / rw["G_scale"] ** 2,
               r_u=rw["w_u"] / lim2, r_du=rw["w_du"] / lim2)
    if task == "speed":
        out["v_scale_rel"] = rw["v_scale_rel"]
        out["w_v"] = rw["w_v"]
    return out


def sampled_lqr(A, B, Q, R, dt: float, r_du: float = 0.0):
    """``control.dlqr`` of the plant ``x' = A x + B u`` (1-D ``B``) held over steps of ``dt`` (tau):
    the zero-order-hold discretisation, the running costs ``Q dt``, ``R dt`` per step and, with
    ``r_du > 0`` (1/A^2 per step), the previous step's input p appended to the state with the cost
    ``r_du (u - p)^2`` (dlqr's cross term N; the last entry of K multiplies p).  Returns
    ``(K, P, E)``: the gain, the cost-to-go matrix and the closed-loop poles (z-plane).  The sampled
    design of ``lqr_reward`` / ``lqr_speed`` and the terminal cost of the MPC (docs/controllers.md)."""
    import control

    sys_d = control.c2d(control.ss(A, B[:, None], np.eye(A.shape[0]), 0.0), dt, method="zoh")
    Ad, Bd, Qd, Rd = sys_d.A, sys_d.B, Q * dt, R * dt
    N = np.zeros((A.shape[0], 1))
    if r_du > 0:  # z = [x; p], p_{k+1} = u_k
        n = A.shape[0]
        Ad = np.block([[Ad, np.zeros((n, 1))], [np.zeros((1, n + 1))]])
        Bd = np.vstack([Bd, [[1.0]]])
        Qd = np.block([[Qd, np.zeros((n, 1))], [np.zeros((1, n)), np.array([[r_du]])]])
        Rd = Rd + r_du
        N = np.zeros((n + 1, 1))
        N[n, 0] = -r_du
    return control.dlqr(Ad, Bd, Qd, Rd, N)


def _lqr_gain(name, A, B, Q, R, where, dt=None, r_du=0.0):
    """K and the closed-loop poles of ``control.lqr`` (continuous), or with ``dt`` (tau) of
    :func:`sampled_lqr` (poles then in the z-plane)."""
    import control

    try:
        if dt is None:
            K, _, E = control.lqr(A, B[:, None], Q, R)
        else:
            K, _, E = sampled_lqr(A, B, Q, R, dt, r_du)
    except Exception as exc:  # the Riccati solver fails on an unstabilizable pair
        raise ConfigError(f"controller '{name}': LQR design failed at {where} ({exc}); the linearized plant is "
                          "not stabilizable there") from None
    E = np.asarray(E)
    if dt is None:
        marginal = E.real >= -1e-9 * np.maximum(1.0, np.abs(E))
    else:
        marginal = np.abs(E) >= 1.0 - 1e-9
    if np.any(marginal):
        raise ConfigError(f"controller '{name}': LQR design at {where} leaves closed-loop poles "
                          f"{[complex(np.round(e, 6)) for e in E[marginal]]} on or right of the imaginary axis; the "
                          "linearized plant is not stabilizable there (a mode does not couple to the crank; give the "
                          "design model some design_damping)")
    return np.asarray(K, float).reshape(-1), E


#: gain tables K(theta) by design key: the design is deterministic, and env episodes or test runs
#: make the same controller many times
_TABLES: dict = {}


class _ScheduledLQR(TrackingController):
    """The design shared by :class:`LQR` and :class:`LQRSpeed`: the weights, the previous-current
    state, K(theta) on a periodic grid of frozen-theta designs.  A subclass gives ``_linearization(theta)``
    -> (A, B) of its state ``x``, the Bryson scales ``_bryson_scales()`` of x and U, the reward's
    diagonal ``_reward_diagonal(w)`` of x and where the unscheduled design is made."""

    def _setup(self, name, model, weights, schedule, grid_deg, design_damping, control_dt, key):
        if weights not in WEIGHTS:
            raise ConfigError(f"controller '{name}' weights = {weights!r}: must be one of {list(WEIGHTS)}")
        if not (isinstance(design_damping, (int, float)) and 0 <= design_damping < 1):
            raise ConfigError(f"controller '{name}' design_damping = {design_damping!r}: must be in [0, 1)")
        check_positive(f"controller '{name}'", grid_deg=grid_deg, control_dt=control_dt)
        self.weights = weights
        self.control_dt = float(control_dt)
        k = model.n_q
        self._k = k
        xscale, u_max = self._bryson_scales()
        r_du = 0.0
        if weights == "bryson":
            Q = np.diag(1.0 / xscale**2)
            R = np.array([[1.0 / u_max**2]])
        else:
            w = reward_weights(self.task, control_dt, self.current_limit)
            Q = np.diag(self._reward_diagonal(w, xscale))
            R = np.array([[w["r_u"]]])
            r_du = w["r_du"]
            if not (w["r_u"] > 0 or r_du > 0):
                raise ConfigError(f"controller '{name}' weights = 'reward': the v1 reward prices neither the "
                                  "current nor its rate (w_u = w_du = 0); the LQR needs one of them")
        self.Q, self.R, self.r_du = Q, R, r_du
        self.rate = r_du > 0  # the law reads the previous step's current (PlantState.u_prev)
        # sampled-data design (the current is held over each control step of the env): always with the
        # reward's weights and for lqr_speed; lqr's Bryson design stays the continuous one its agents were
        # trained on
        self.sampled = weights == "reward" or self.task == "speed"
        # modal damping of the design model (2 zeta omega_i on the g' columns, tau units)
        wi = model.rig.modal_frequencies / model.omega_ref
        nx = len(xscale)
        Dd = np.zeros((nx, nx))
        Dd[k + 1 : 2 * k, k + 1 : 2 * k] = -2.0 * design_damping * np.diag(wi)

        def design(theta0):
            A, B = self._linearization(theta0)
            return _lqr_gain(name, A + Dd, B, Q, R, f"theta = {theta0:.4g} rad",
                             dt=self.control_dt if self.sampled else None, r_du=r_du)

        self.K, self.closed_loop_poles = design(self._design_angle)
        self.schedule = bool(schedule)
        if self.schedule:
            m = max(int(round(360.0 / grid_deg)), 8)
            self._grid = np.linspace(0.0, 2.0 * math.pi, m, endpoint=False)
            key = (type(self).__name__, model.rig, model.omega_ref, m, tuple(np.diag(Q)), float(R[0, 0]),
                   float(design_damping), r_du, self.sampled, self.control_dt) + tuple(key)
            if key not in _TABLES:
                Ks = np.array([design(th)[0] for th in self._grid])
                if len(_TABLES) >= 16:
                    _TABLES.pop(next(iter(_TABLES)))
                _TABLES[key] = np.vstack([Ks, Ks[:1]])  # periodic
            self._Ks = _TABLES[key]
            self._dth = 2.0 * math.pi / m
        self._rigid = rigid_model(model)
        self._rargs = self._rigid.kernel_args
        self._w = model.omega_ref
        self.gains = dict(K_at_design_angle=self.K.tolist(), weights=weights)

    def gain(self, theta: float) -> np.ndarray:
        """K used at crank angle theta (on the design state x, then on p = u_prev - U_ff when the
        law prices the current rate)."""
        if not self.schedule:
            return self.K
        x = (theta % (2.0 * math.pi)) / self._dth
        i = int(x)
        if i >= len(self._grid):
            i = len(self._grid) - 1
        f = x - i
        return (1.0 - f) * self._Ks[i] + f * self._Ks[i + 1]

    def _check_plant(self, plant):
        if len(plant.q) < self._k:
            raise ConfigError(f"controller '{self.name}' is designed on {self._k - 1} modes; the plant has "
                              f"{len(plant.q) - 1}")

    def _feedback(self, u_ff, xc, plant) -> float:
        """``U_ff - K(theta) x`` (A), x ending in ``plant.u_prev - U_ff`` when the law prices the
        current rate."""
        x = self._state(xc, plant)
        if self.rate:
            x = np.r_[x, getattr(plant, "u_prev", 0.0) - u_ff]
        return u_ff - float(self.gain(plant.q[0]) @ x)

    def compiled(self) -> C.CompiledLaw:
        """The compiled law (:mod:`baselines.compiled`, ``LAW_LQR``): ``vec`` = g*, ``table`` the
        periodic K(theta) table (scheduled) or the single row K at the design angle."""
        cp = np.zeros(C.N_LQR)
        cp[C.LQR_NQ] = self._k
        cp[C.LQR_SCHEDULE] = 1.0 if self.schedule else 0.0
        if self.schedule:
            cp[C.LQR_DTH], cp[C.LQR_M] = self._dth, len(self._grid)
            table = self._Ks
        else:
            cp[C.LQR_DTH], cp[C.LQR_M] = 2.0 * math.pi, 1.0
            table = self.K[None, :]
        cp[C.LQR_OMEGA] = self._w
        cp[C.LQR_LIMIT] = limit_value(self.current_limit)
        cp[C.LQR_TARGET] = self.target
        cp[C.LQR_A0], cp[C.LQR_A1] = self.reference.a[:2]
        if self.task == "position":
            cp[C.LQR_A2] = self.reference.a[2]
        cp[C.LQR_TASK] = 0.0 if self.task == "position" else 1.0
        pulse = getattr(self, "impact", None)
        if pulse is not None:  # the impact feed-forward (lqr_speed)
            cp[C.LQR_IMPACT] = 1.0
            cp[C.LQR_SIDE], cp[C.LQR_RESTITUTION], cp[C.LQR_MP], cp[C.LQR_DT] = pulse
        cp[C.LQR_PREV] = 1.0 if self.rate else 0.0
        n_shared = 3  # the reference model's states (position), or (46)'s two and e (speed)
        return C.make_law(C.LAW_LQR, cp, self.g_star, table, self.model.kernel_args, self._rargs, self.n_states,
                          n_shared, self.reference.a, self.target)

    def __repr__(self):
        return f"<{self.name}: LQR ({self.weights}) K={np.array2string(self.K, precision=4)}>"


class LQR(_ScheduledLQR):
    """LQR position tracking of the reference model (47); states ``[theta_rm, theta_rm',
    theta_rm'', z]``.  Anti-windup: ``derivative`` freezes
    z while ``u_applied`` is at ``current_limit`` with the same sign as the integral's push."""

    task = "position"

    def __init__(self, name, model, target, *, reference, theta_max, g_max, dtheta_max, dg_max, z_max, u_max,
                 schedule, grid_deg, design_damping, current_limit, weights="bryson", control_dt=0.1,
                 description=""):
        check_positive(f"controller '{name}'", theta_max=theta_max, g_max=g_max, dtheta_max=dtheta_max,
                       dg_max=dg_max, z_max=z_max, u_max=u_max)
        super().__init__(name, model, "position", target, reference, current_limit, description)
        n = model.n_modes
        self._scales = (np.concatenate([[theta_max], np.full(n, g_max), [dtheta_max], np.full(n, dg_max), [z_max]]),
                        float(u_max))
        self._design_angle = self.target
        self.A, self.B, qs = plant_linearization(model, self.target)
        self.g_star = qs[1:].copy()
        self._setup(name, model, weights, schedule, grid_deg, design_damping, control_dt, (self.target,))
        self.n_states = 4
        self.state_names = ["theta_rm", "dtheta_rm", "ddtheta_rm", "z"]

    def _bryson_scales(self):
        return self._scales

    def _reward_diagonal(self, w, xscale):
        k = self.model.n_q
        d = np.zeros(2 * k + 1)
        d[0] = w["q_e"]
        d[1:k] = w["q_G"]
        d[2 * k] = 1.0 / xscale[2 * k] ** 2  # z: no reward term, its Bryson weight
        return d

    def _linearization(self, theta0):
        return plant_linearization(self.model, theta0)[:2]

    def _state(self, xc, plant):
        k = self._k
        q, dq = plant.q, plant.dq
        x = np.empty(2 * k + 1)
        x[0] = q[0] - xc[0]
        x[1:k] = q[1:k] - self.g_star
        x[k] = dq[0] - xc[1]
        x[k + 1 : 2 * k] = dq[1:k]
        x[2 * k] = xc[3]
        return x

    def initial_state(self, plant):
        self._check_plant(plant)
        x = np.zeros(self.n_states)
        x[0] = plant.q[0]
        return x

    def derivative(self, tau, xc, plant, u_applied):
        # U depends on z through -K_z z: the increment e pushes U by -K_z e
        dz = conditional_rate(plant.q[0] - xc[0], u_applied, -self.gain(plant.q[0])[2 * self._k],
                              limit_value(self.current_limit))
        return np.array(self.reference.derivative(xc, self.target) + [dz])

    def current(self, tau, xc, plant):
        return self._feedback(F.rigid_inverse_dynamics(xc[0], xc[1], xc[2], self._w, self._rargs), xc, plant)


class LQRSpeed(_ScheduledLQR):
    """LQR speed tracking of the reference model (46) that damps the rod: states ``[omega_rm,
    omega_rm', e]`` (the env tracker's, e the angle error of eq. 44).  ``impact_feedforward``
    (``auto``: unless the scenario's impact is "none") adds, in the control step in which B will
    reach P, the current that gives the crank back the speed the impact takes
    (:func:`baselines.vsc_kernels.impact_pulse`, a rigid-body GMB estimate from P's state with the
    nominal restitution and masses)."""

    task = "speed"

    def __init__(self, name, model, target, *, reference, e_max, g_max, dtheta_max, dg_max, u_max,
                 schedule, grid_deg, design_damping, current_limit, weights="reward", control_dt=0.1,
                 impact_feedforward="auto", scenario_impact="cfm", side=1.0, description=""):
        check_positive(f"controller '{name}'", e_max=e_max, g_max=g_max, dtheta_max=dtheta_max, dg_max=dg_max,
                       u_max=u_max)
        super().__init__(name, model, "speed", target, reference, current_limit, description)
        n = model.n_modes
        self._scales = (np.concatenate([[e_max], np.full(n, g_max), [dtheta_max], np.full(n, dg_max)]), float(u_max))
        self._design_angle = 0.0
        self.g_star = np.zeros(n)
        self._setup(name, model, weights, schedule, grid_deg, design_damping, control_dt, (self.target,))
        if impact_feedforward == "auto":  # on unless the scenario (the env's) has no impact
            impact_feedforward = scenario_impact != "none"
        if not isinstance(impact_feedforward, (bool, np.bool_)):
            raise ConfigError(f"controller '{name}' gain impact_feedforward = {impact_feedforward!r}: must be True, "
                              "False or 'auto'")
        if side not in (1, -1, 1.0, -1.0):
            raise ConfigError(f"controller '{name}' side = {side!r}: must be +1 or -1 (the side of P)")
        #: (side, restitution, m_P (kg), dt (tau)) of the impact feed-forward, None when it is off
        self.impact = ((float(side), float(model.rig.restitution), float(model.rig.free_slider_mass),
                        float(control_dt)) if impact_feedforward else None)
        self.n_states = 3
        self.state_names = ["omega_rm", "domega_rm", "e"]

    def _bryson_scales(self):
        return self._scales

    def _reward_diagonal(self, w, xscale):
        k = self.model.n_q
        d = np.zeros(2 * k)
        d[0] = w["q_e"]
        d[1:k] = w["q_G"]
        d[k] = w["w_v"] / (w["v_scale_rel"] * abs(self.target)) ** 2
        return d

    def _linearization(self, theta0):
        return motion_linearization(self.model, theta0, self.target)

    def _state(self, xc, plant):
        k = self._k
        q, dq = plant.q, plant.dq
        x = np.empty(2 * k)
        x[0] = xc[2]
        x[1:k] = q[1:k] - self.g_star
        x[k] = dq[0] - xc[0]
        x[k + 1 : 2 * k] = dq[1:k]
        return x

    def initial_state(self, plant):
        self._check_plant(plant)
        x = np.zeros(self.n_states)
        x[0] = plant.dq[0]
        return x

    def derivative(self, tau, xc, plant, u_applied):
        return np.array(self.reference.derivative(xc, self.target) + [plant.dq[0] - xc[0]])

    def current(self, tau, xc, plant):
        u_ff = F.rigid_inverse_dynamics(plant.q[0] - xc[2], xc[0], xc[1], self._w, self._rargs)
        u = self._feedback(u_ff, xc, plant)
        if self.impact is not None:
            side, r, m_P, dt = self.impact
            u += F.impact_pulse(np.ascontiguousarray(plant.q, float), np.ascontiguousarray(plant.dq, float),
                                float(plant.x_P), float(plant.v_P), side, r, m_P, dt, self._w, self.model.kernel_args)
        return u
