"""Nonlinear model-predictive control by real-time iteration (beyond the paper; docs/controllers.md#mpc).

``mpc`` tracks the position reference (47), ``mpc_speed`` the speed reference (46).  At each control
step (0.1 tau) the controller solves one Gauss-Newton SQP step of the receding-horizon problem

    min_U  sum_nodes w_i [w_e (e_i / e_scale)^2 + w_G (||g_i|| / G_scale)^2 (+ w_v ((theta'_i - omega_r,i) / v_scale)^2)]
           + sum_j [dtau_j w_u (U_j / U_max)^2 + w_du ((U_j - U_j-1) / U_max)^2] + V_f(x_N)
    s.t.   |U_j| <= U_max (hard bound, the env's current limit)

- **Prediction model**: :class:`sc_gym.oracle.model.OracleModel` of the controller's *nominal* model
  (never the plant draw): crank, rod modes, free slider P (its position and speed read from the
  plant) and the contact.  Integrated by classical RK4 sub-steps inside each shooting interval.
- **Contact**: the oracle's smoothed CFM law (K = m* (kappa / xi_m)^2 with the closing speed kappa
  held at onset, restitution through the law's damping ratio, m* of B and P), with the design
  penetration softened per shooting interval to the stiffest law its RK4 sub-step resolves:
  ``xi_j = max(contact_penetration_m, kappa_max h_j / (contact_resolution omega_ref))``, so the
  contact's frequency kappa / xi_j times the sub-step h_j stays below ``contact_resolution``
  (the rig's contact, 1e-4 m at ~1-2.5 m/s, lasts a few thousandths of a tau; on the fine intervals,
  1/40 tau sub-steps, the predicted one lasts ~0.1 tau; further out it is softer).  The momentum
  exchange, which is what the cost feels, is set by the masses and the restitution, not by the
  stiffness.  A GMB jump was not chosen: an event inside the prediction is non-smooth in U, which a
  Gauss-Newton step cannot use.  The same law stands in for every impact model (gmb, cfm, cfm_emc):
  the env's impact model is not known to a controller.  ``predict_contact: false`` drops the contact
  from the prediction (the impact-"none" cells, whose plant ignores P: predicting a contact that never
  comes costs there, docs/controllers.md#mpc); the contact is also dropped for the rest of the
  episode once the measured B is deeper in P than ``ABSENT_FACTOR`` times the rig's design
  penetration, which no real contact reaches.
- **Cost**: the v1 reward's terms (configs/env.yaml ``reward`` and ``reward_v1``; the oracle's
  ``COST_TERMS_V1``) with the running costs integrated by the trapezoid over the RK4 sub-step ends
  (the env integrates by the trapezoid over its own sub-steps), the current-rate term against the
  current applied at the previous step, and the terminal cost ``V_f = x' P(theta_r) x`` of the
  discrete LQR (``control.dlqr``, period ``control_dt``) of the plant linearized at rest at the
  horizon end's reference angle, with the v1 weights and the previous current as a state (so a
  horizon shorter than the first mode's period 2 pi tau still prices the rod's slow oscillation).
  P(theta) is tabulated on a grid of ``grid_deg`` (the crank-rod coupling changes along the stroke).
- **Horizon**: ``n_fine`` intervals of ``fine_dt`` (the first one is the env's step) then
  ``n_coarse`` intervals of ``coarse_dt`` (move blocking: one current per interval), RK4 sub-steps
  no longer than ``fine_substep`` / ``substep`` (defaults: 10 x 0.1 + 10 x 1 tau = 11 tau, 90 sub-steps).
- **Real-time iteration**: single shooting from the measured state; one SX-expanded RK4 sub-step with
  its Jacobians, compiled to C once (``compiled_step``: it pays, 18 us against ~0.2 ms in CasADi's
  virtual machine) and chained in a CasADi MX function into the states and their sensitivities to U;
  the residual vector of the cost (linear in them) and its Jacobian; one box-constrained Gauss-Newton
  QP per step (the condensed QP, dense in the few currents: ``min |r + J dU|^2``, solved by a
  Cholesky factorisation and, only when a bound is active, by bounded least squares), the
  previous solution shifted by one step as the warm start.  Everything is computed online from
  the plant state and the controller's states: nothing is read from ``results/oracle``.

The controller's states are its reference model's (position ``[theta_rm, theta_rm', theta_rm'']``,
speed ``[theta_0 + int omega_rm, omega_rm, omega_rm']``), so the reference over the horizon is
an exact (matrix exponential) linear function of them.  It has no compiled law: it runs on the
env's Python path (``ResidualWrapper(env, base="mpc")``, single env only; slow).
CasADi is imported by the constructor (the ``oracle`` extra).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import cho_factor, cho_solve, expm

from sc_gym.physics.params import ConfigError

from .base import TrackingController
from .lqr import plant_linearization, sampled_lqr, v1_reward

__all__ = ["MPC", "MPCSpeed"]

#: P is taken as absent (the plant ignores it) once B is deeper in P than this many design penetrations
ABSENT_FACTOR = 3.0
#: the gains of the ``mpc:`` section that must be whole numbers >= 1, >= 0 (name -> minimum)
_INTEGER_GAINS = {"n_fine": 1, "n_coarse": 0, "sqp_iterations": 1}
#: the gains that must be finite numbers > 0
_POSITIVE_GAINS = ("fine_dt", "coarse_dt", "substep", "fine_substep", "contact_penetration_m", "contact_smoothing_rel",
                   "contact_resolution", "contact_tracking_rate", "grid_deg", "regularization")


def _import_casadi():
    """``casadi``, or a ConfigError naming the extra (sc_gym.oracle.model.import_casadi's wording)."""
    from sc_gym.oracle.model import import_casadi

    try:
        return import_casadi()
    except ImportError as exc:
        raise ConfigError(f"controller 'mpc': {exc}") from None


#: terminal-cost tables (C(theta), g*(theta)) by design: deterministic, and tests and env episodes make
#: the same controller many times
_TERMINAL: dict = {}


class MPC(TrackingController):
    """Nonlinear RTI-MPC of the position task (the module's docstring; docs/controllers.md#mpc).

    Parameters
    ----------
    name : str
        Registry name (``mpc``).
    model : SliderCrankModel
        The nominal model: the prediction model and the terminal cost's linearization.
    target : float
        theta* (rad).
    n_fine, fine_dt : int, float
        Number and length (tau) of the first shooting intervals (``fine_dt`` is the env's control step).
    n_coarse, coarse_dt : int, float
        Number and length (tau) of the blocked intervals after them.
    substep : float
        Longest RK4 sub-step (tau).
    fine_substep : float
        Longest RK4 sub-step (tau) of the fine intervals (``substep``: of the blocked ones).
    contact_penetration_m : float
        Smallest design penetration xi_m (m) of the prediction's CFM contact.
    contact_resolution : float
        Largest contact frequency times RK4 sub-step (dimensionless): softens the law per interval.
    contact_smoothing_rel : float
        Softplus width of the penetration, relative to each interval's design penetration xi_j.
    contact_tracking_rate : float
        Rate (1/tau) at which the held onset speed follows the closing speed while B and P are apart.
    grid_deg : float
        Spacing (degrees) of the terminal cost's table P(theta).
    design_damping : float
        Modal damping ratio of the terminal cost's design model, in [0, 1).
    sqp_iterations : int
        Gauss-Newton steps per control step (1: real-time iteration).
    regularization : float
        Levenberg-Marquardt term added to the QP's Hessian, per A^2 of a step (dimensionless cost / A^2).
    predict_contact : bool or "auto"
        Predict the contact with P; ``"auto"`` (the default): unless ``scenario_impact`` is "none"
        (a plant without P).
    scenario_impact : str
        The impact model of the scenario the controller is made for (``baselines.make`` passes the
        scenario's; an env's residual base gets the env's own).
    reference : dict
        The reference model's parameters.
    current_limit : float
        The hard bound on the current (A); required.
    """

    task = "position"
    n_states = 3
    state_names = ["theta_rm", "dtheta_rm", "ddtheta_rm"]

    def __init__(self, name, model, target, *, reference, n_fine, fine_dt, n_coarse, coarse_dt, substep,
                 fine_substep, contact_penetration_m, contact_smoothing_rel, contact_resolution,
                 contact_tracking_rate, grid_deg, design_damping, sqp_iterations, regularization, predict_contact,
                 current_limit, scenario_impact="cfm", description=""):
        where = f"controller '{name}'"
        for g, lo in _INTEGER_GAINS.items():
            v = locals()[g]
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ConfigError(f"{where} gain {g} = {v!r}: must be a whole number >= {lo}")
        for g in _POSITIVE_GAINS:
            v = locals()[g]
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{where} gain {g} = {v!r}: must be a finite number > 0")
        if isinstance(design_damping, bool) or not isinstance(design_damping, (int, float)) or not 0 <= design_damping < 1:
            raise ConfigError(f"{where} gain design_damping = {design_damping!r}: must be in [0, 1)")
        if current_limit is None:
            raise ConfigError(f"{where} current_limit = None: the MPC needs a current limit (A) for its hard bound")
        super().__init__(name, model, self.task, target, reference, current_limit, description)
        ca = _import_casadi()
        self.n_fine, self.n_coarse = int(n_fine), int(n_coarse)
        self.dts = np.r_[np.full(self.n_fine, float(fine_dt)), np.full(self.n_coarse, float(coarse_dt))]
        h_max = np.r_[np.full(self.n_fine, float(fine_substep)), np.full(self.n_coarse, float(substep))]
        self.n_sub = np.maximum(1, np.ceil(self.dts / h_max - 1e-9)).astype(int)
        #: RK4 sub-step of each interval (tau); the contact law softens with it (see _contact_parameters)
        self.h_sub = self.dts / self.n_sub
        self.fine_dt = float(fine_dt)
        self.sqp_iterations = int(sqp_iterations)
        self.regularization = float(regularization)
        self.limit = float(current_limit)
        if predict_contact == "auto":  # the plant has P unless the scenario (the env's) has no impact
            predict_contact = scenario_impact != "none"
        if not isinstance(predict_contact, (bool, np.bool_)):
            raise ConfigError(f"{where} gain predict_contact = {predict_contact!r}: must be True, False or 'auto'")
        self.predict_contact = bool(predict_contact)
        self.contact_resolution = float(contact_resolution)
        self._smoothing_rel = float(contact_smoothing_rel)
        self._kappa_pred = 0.0
        self.reward = v1_reward()
        rig = model.rig
        m_star = rig.slider_mass * rig.free_slider_mass / (rig.slider_mass + rig.free_slider_mass)
        from sc_gym.physics.impact import cfm_damping_ratio

        xi_m = float(contact_penetration_m)
        #: contact parameters of the prediction: m*, c, xi_m, w, side (set per episode), lam
        self._p = np.array([m_star, cfm_damping_ratio(rig.restitution, rig.cfm_damping), xi_m,
                            float(contact_smoothing_rel) * xi_m, 1.0, float(contact_tracking_rate)])
        from sc_gym.oracle.model import OracleModel

        self.oracle_model = OracleModel(model)
        self._k = self.oracle_model.n_q
        self._build_reference()
        self._build_terminal(float(grid_deg), float(design_damping))
        self._build_function(ca)
        self._U = None
        self._u_applied = 0.0
        self._p_absent = False
        self.absent_factor = ABSENT_FACTOR
        self.solve_times = []
        self.failed_steps = 0

    # ------------------------------------------------------------------------------
    # the reference over the horizon: a linear function of the controller's states
    # ------------------------------------------------------------------------------
    def _reference_matrix(self):
        """A (4 x 4) of ``[ref angle, ref speed, ref acceleration, 1]' = A [..]`` (tau units)."""
        a = self.reference.a
        return np.array([[0, 1, 0, 0], [0, 0, 1, 0], [-a[0], -a[1], -a[2], a[0] * self.target], [0, 0, 0, 0]], float)

    def _build_reference(self):
        A = self._reference_matrix()
        t_nodes = []
        t = 0.0
        w = []
        for dt, ns in zip(self.dts, self.n_sub):
            h = dt / ns
            for _ in range(ns):
                t += h
                t_nodes.append(t)
                w.append(h)
        self._t_nodes = np.array(t_nodes)
        hs = np.array(w)
        # trapezoid weights of the sub-step end nodes (the start node is fixed by the measurement)
        wt = 0.5 * hs + 0.5 * np.r_[hs[1:], 0.0]
        self._w_nodes = wt
        E = np.array([expm(A * t) for t in self._t_nodes])  # (n_nodes, 4, 4)
        self._R_angle = E[:, 0, :]
        self._R_speed = E[:, 1, :]
        self._E_end = E[-1]
        self.horizon_tau = float(self._t_nodes[-1])
        self._t_start = np.r_[0.0, np.cumsum(self.dts)[:-1]]

    def reference_augmented(self, xc) -> np.ndarray:
        """``[ref angle, ref speed, ref acceleration, 1]`` (rad, rad/tau, rad/tau^2) now."""
        return np.r_[xc[0], xc[1], xc[2], 1.0]

    # ------------------------------------------------------------------------------
    def _weights_Q(self):
        """Running-cost weights of the linearized state ``[dtheta, g, dtheta', g']`` (per tau)."""
        rw, k = self.reward, self._k
        q = np.zeros(2 * k)
        q[0] = rw["w_e"] / rw["e_scale"] ** 2
        q[1:k] = rw["w_G"] / rw["G_scale"] ** 2
        if self.task == "speed":
            q[k] = rw["w_v"] / self.v_scale**2
        return np.diag(q)

    @property
    def v_scale(self) -> float:
        return self.reward["v_scale_rel"] * abs(self.target)

    def _build_terminal(self, grid_deg, design_damping):
        """The table P(theta) of the discrete LQR's cost-to-go (``control.dlqr``) on the linearized
        plant with the previous current as a state."""

        k, model, L = self._k, self.model, self.limit
        rw = self.reward
        dt = self.fine_dt
        wi = model.rig.modal_frequencies / model.omega_ref
        Dd = np.zeros((2 * k, 2 * k))
        Dd[k + 1:, k + 1:] = -2.0 * design_damping * np.diag(wi)
        Q = self._weights_Q()
        m = max(int(round(360.0 / grid_deg)), 8)
        self._grid = np.linspace(0.0, 2 * math.pi, m, endpoint=False)
        self._dth = 2 * math.pi / m
        key = (model.rig, model.omega_ref, m, dt, float(design_damping), L, self.task, tuple(sorted(rw.items())),
               self.target if self.task == "speed" else 0.0)
        if key in _TERMINAL:
            self._C_table, self._g_star = _TERMINAL[key]
            return
        n = 2 * k + 1
        Ps, self._g_star = [], []
        R = np.array([[rw["w_u"] / L**2]])
        for th in self._grid:
            A, B, qs = plant_linearization(model, th)
            try:  # the previous current as a state, the rate cost w_du per step (as lqr_reward)
                _, P, _ = sampled_lqr(A[:2 * k, :2 * k] + Dd, B[:2 * k], Q, R, dt, rw["w_du"] / L**2)
            except Exception as exc:
                raise ConfigError(f"controller '{self.name}': the terminal cost's Riccati equation failed at theta = "
                                  f"{th:.4g} rad ({exc}); give the design model some design_damping (in (0, 1))") from None
            P = 0.5 * (P + P.T)
            Ps.append(np.linalg.cholesky(P + 1e-12 * np.eye(n) * np.trace(P)).T)  # P = C' C
            self._g_star.append(qs[1:])
        self._C_table = np.array(Ps + Ps[:1])
        self._g_star = np.array(self._g_star + self._g_star[:1])
        if len(_TERMINAL) >= 8:
            _TERMINAL.pop(next(iter(_TERMINAL)))
        _TERMINAL[key] = (self._C_table, self._g_star)

    def terminal_factor(self, theta):
        """(C, g*) of the terminal cost at crank angle theta: V_f = |C x|^2 (linear interpolation)."""
        x = (theta % (2 * math.pi)) / self._dth
        i = min(int(x), len(self._grid) - 1)
        f = x - i
        return (1 - f) * self._C_table[i] + f * self._C_table[i + 1], (1 - f) * self._g_star[i] + f * self._g_star[i + 1]

    # ------------------------------------------------------------------------------
    def _build_function(self, ca):
        """The prediction: ``horizon(y0, U, p) -> (Y, S)``, the states at every RK4 sub-step end
        (n_y x n_nodes) and their sensitivities to the currents (n_y n_nodes x N), chaining one
        SX-expanded RK4 sub-step with its Jacobians (compiled C, :func:`compiled_step`)."""
        om = self.oracle_model
        ny = om.n_y
        N = len(self.dts)
        from .mpc_step import compiled_step

        step = compiled_step(ca, om)
        self.step_compiled = step[1]
        step = step[0]
        y0 = ca.MX.sym("y0", ny)
        U = ca.MX.sym("U", N)
        p = ca.MX.sym("p", 6, N)
        y, S = y0, ca.MX.zeros(ny, N)
        Ys, Ss = [], []
        for j in range(N):
            h = float(self.dts[j] / self.n_sub[j])
            ej = ca.DM.zeros(1, N)
            ej[j] = 1.0
            for _ in range(self.n_sub[j]):
                y, Ay, Bu = step(y, U[j], p[:, j], h)
                S = ca.mtimes(Ay, S) + ca.mtimes(Bu, ej)
                Ys.append(y)
                Ss.append(S)
        self._horizon = ca.Function("mpc_horizon", [y0, U, p], [ca.horzcat(*Ys), ca.vertcat(*Ss)])
        k, rw = self._k, self.reward
        n_nodes = len(self._t_nodes)
        sw = np.sqrt(self._w_nodes)
        rows = [0] + list(range(1, k)) + ([k] if self.task == "speed" else [])
        scale = [math.sqrt(rw["w_e"]) / rw["e_scale"]] + [math.sqrt(rw["w_G"]) / rw["G_scale"]] * (k - 1)
        if self.task == "speed":
            scale.append(math.sqrt(rw["w_v"]) / self.v_scale)
        self._rows = np.array(rows)
        self._W = sw[:, None] * np.array(scale)[None, :]  # (n_nodes, rows)
        self._n_nodes = n_nodes
        L = self.limit
        self._Wu = np.sqrt(rw["w_u"] * self.dts) / L
        self._wdu = math.sqrt(rw["w_du"]) / L
        D = np.eye(N) - np.eye(N, k=-1)
        self._D = self._wdu * D
        self.n_residuals = n_nodes * len(rows) + 2 * N + 2 * k + 1

    def residuals(self, y0, U, p, r_angle, r_speed, u_prev, C, x_ref):
        """The cost's residual vector (its squares sum to the predicted cost) and its Jacobian in U."""
        Y, S = self._horizon(y0, U, p)
        Y = np.asarray(Y).T  # (n_nodes, n_y)
        self._kappa_pred = float(np.max(Y[:, -1]))
        ny, N, k = Y.shape[1], len(U), self._k
        S = np.asarray(S).reshape(self._n_nodes, ny, N)
        ref = np.zeros((self._n_nodes, len(self._rows)))
        ref[:, 0] = r_angle
        if self.task == "speed":
            ref[:, -1] = r_speed
        res_n = self._W * (Y[:, self._rows] - ref)
        J_n = self._W[:, :, None] * S[:, self._rows, :]
        rate = self._D @ U
        rate[0] -= self._wdu * u_prev
        xN = np.r_[Y[-1, :2 * k], U[-1]]
        SN = np.zeros((2 * k + 1, N))
        SN[:2 * k] = S[-1, :2 * k]
        SN[2 * k, -1] = 1.0
        res = np.concatenate([res_n.ravel(), self._Wu * U, rate, C @ (xN - x_ref)])
        J = np.vstack([J_n.reshape(-1, N), np.diag(self._Wu), self._D, C @ SN])
        return res, J

    # ------------------------------------------------------------------------------
    def initial_state(self, plant):
        if len(plant.q) != self._k:
            raise ConfigError(f"controller '{self.name}' is designed on {self._k - 1} modes; the plant has "
                              f"{len(plant.q) - 1}")
        self._U = None
        self._u_applied = 0.0
        self._kappa_pred = 0.0
        self._p_absent = False
        self.solve_times = []
        self.failed_steps = 0
        return np.array([plant.q[0], 0.0, 0.0])

    def derivative(self, tau, xc, plant, u_applied):
        self._u_applied = float(u_applied)
        return np.array(self.reference.derivative(xc, self.target))

    def side(self, plant) -> float:
        """P's side of B (+1: B approaches P from below x_P) from the plant state."""
        xB = float(self.oracle_model.x_B(plant.q[0]))
        return 1.0 if plant.x_P >= xB else -1.0

    def _y0(self, plant, side):
        om, k = self.oracle_model, self._k
        y = np.empty(om.n_y)
        y[:k] = plant.q
        y[k:2 * k] = plant.dq
        y[2 * k] = plant.x_P
        y[2 * k + 1] = plant.v_P
        M, N_, JB, xB = om.terms(plant.q, om.omega_ref * np.asarray(plant.dq))
        y[2 * k + 2] = side * (float(np.dot(np.asarray(JB).ravel(), om.omega_ref * np.asarray(plant.dq)))
                               - om.omega_ref * plant.v_P)
        return y

    def _contact_parameters(self, side, y0):
        """Contact parameters (6, N) of the prediction's intervals: the CFM law with, per interval,
        the design penetration ``xi_j = max(xi_m, kappa_max h_j / (beta omega_ref))`` (m), so that the
        contact's frequency kappa / xi_j times the RK4 sub-step h_j stays below
        ``beta = contact_resolution`` and RK4 resolves it (kappa_max: the largest closing speed, m/s,
        now or along the previous prediction); or no contact (m* = 0) when the measured B is already
        deeper in P than ``absent_factor`` times the rig's design penetration ``contact_penetration_m``
        (a real contact never gets there: the plant ignores P, impact "none"; from then on until the
        next reset), or with ``predict_contact`` off."""
        p = np.tile(self._p[:, None], (1, len(self.dts)))
        p[4] = side
        k = self._k
        kappa = max(float(y0[2 * k + 2]), self._kappa_pred, 1e-3)
        xi = np.maximum(self._p[2], kappa * self.h_sub / (self.contact_resolution * self.oracle_model.omega_ref))
        p[2] = xi
        p[3] = self._smoothing_rel * xi
        gap = side * (float(self.oracle_model.x_B(y0[0])) - y0[2 * k])
        if gap > self.absent_factor * self._p[2]:
            self._p_absent = True  # B is deeper in P than any real contact goes: the plant ignores P
        if not self.predict_contact or self._p_absent:
            p[0] = 0.0
        return p

    def _shifted(self):
        """The previous solution shifted by one control step (the warm start), A."""
        if self._U is None:
            return np.zeros(len(self.dts))
        t_old = np.r_[self._t_start, self.horizon_tau]
        t_new = self._t_start + self.fine_dt
        idx = np.clip(np.searchsorted(t_old, t_new + 1e-9, side="right") - 1, 0, len(self.dts) - 1)
        return self._U[idx].copy()

    def problem(self, xc, plant):
        """The receding-horizon problem at this instant, a dict: ``y0`` (the prediction's start,
        tau units; the held closing speed in m/s), ``p`` (contact parameters per interval),
        ``r_angle`` / ``r_speed`` (the reference angle, rad, and speed, rad/tau, at the sub-step ends
        ``t_nodes``, tau after now), ``C`` and ``x_ref`` (the terminal cost ``|C (x_N - x_ref)|^2``
        of ``x_N = [q, q', U_N-1]`` at the horizon's end) and ``u_prev`` (A, the current applied at the
        previous step)."""
        if self._U is None or getattr(self, "_side", None) is None:
            self._side = self.side(plant)
        side = self._side
        y0 = self._y0(plant, side)
        xa = self.reference_augmented(xc)
        x_end = self._E_end @ xa
        C, g_star = self.terminal_factor(x_end[0])
        k = self._k
        x_ref = np.zeros(2 * k + 1)
        x_ref[0] = x_end[0]
        x_ref[1:k] = g_star
        x_ref[k] = x_end[1]
        return dict(y0=y0, p=self._contact_parameters(side, y0), r_angle=self._R_angle @ xa, r_speed=self._R_speed @ xa,
                    C=C, x_ref=x_ref, u_prev=self._u_applied, t_nodes=self._t_nodes.copy())

    def plan(self, xc, plant, iterations=None, U=None):
        """The currents (A, one per shooting interval) after ``iterations`` Gauss-Newton steps
        (default ``sqp_iterations``) from ``U`` (default: the previous plan shifted by one step)."""
        pr = self.problem(xc, plant)
        U = self._shifted() if U is None else np.clip(np.asarray(U, float).copy(), -self.limit, self.limit)
        for _ in range(self.sqp_iterations if iterations is None else int(iterations)):
            res, J = self.residuals(pr["y0"], U, pr["p"], pr["r_angle"], pr["r_speed"], pr["u_prev"], pr["C"],
                                    pr["x_ref"])
            dU = self._qp(res, J, -self.limit - U, self.limit - U)
            U = np.clip(U + dU, -self.limit, self.limit)
        return U

    def predicted_cost(self, xc, plant, U) -> float:
        """The prediction's cost (the sum of the squared residuals) of the currents U (A)."""
        pr = self.problem(xc, plant)
        res, _ = self.residuals(pr["y0"], np.asarray(U, float), pr["p"], pr["r_angle"], pr["r_speed"], pr["u_prev"],
                                pr["C"], pr["x_ref"])
        return float(res @ res)

    def current(self, tau, xc, plant):
        import time

        t0 = time.perf_counter()
        U = self.plan(xc, plant)
        self._U = U
        self.solve_times.append(time.perf_counter() - t0)
        return float(U[0])

    def _qp(self, res, J, lb, ub):
        """The Gauss-Newton QP ``min |res + J d|^2 + mu |d|^2`` s.t. ``lb <= d <= ub`` (A): the
        unconstrained minimiser by Cholesky when it is inside the bounds, else bounded least squares
        (``scipy.optimize.lsq_linear``, BVLS: the exact box-constrained minimiser).  A non-finite
        linearization gives no step (counted in ``failed_steps``)."""
        if not (np.all(np.isfinite(res)) and np.all(np.isfinite(J))):
            self.failed_steps += 1
            return np.zeros(J.shape[1])
        H = J.T @ J
        H[np.diag_indices_from(H)] += self.regularization
        g = J.T @ res
        try:
            d = -cho_solve(cho_factor(H), g)
            if np.all(d >= lb) and np.all(d <= ub):
                return d
        except np.linalg.LinAlgError:
            pass
        from scipy.optimize import lsq_linear

        n = J.shape[1]
        A = np.vstack([J, math.sqrt(self.regularization) * np.eye(n)])
        b = -np.r_[res, np.zeros(n)]
        return lsq_linear(A, b, bounds=(lb, ub), method="bvls").x

    def __repr__(self):
        return (f"<{self.name}: RTI-MPC, {self.n_fine} x {self.fine_dt:g} + {self.n_coarse} x "
                f"{self.dts[-1] if self.n_coarse else self.fine_dt:g} tau>")


class MPCSpeed(MPC):
    """Nonlinear RTI-MPC of the speed task (:class:`MPC`); states ``[theta_0 + int omega_rm, omega_rm,
    omega_rm']`` (rad, rad/tau, rad/tau^2)."""

    task = "speed"
    n_states = 3
    state_names = ["theta_r", "omega_rm", "domega_rm"]

    def _reference_matrix(self):
        a = self.reference.a
        return np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, -a[0], -a[1], a[0] * self.target], [0, 0, 0, 0]], float)

    def initial_state(self, plant):
        super().initial_state(plant)
        return np.array([plant.q[0], plant.dq[0], 0.0])

    def derivative(self, tau, xc, plant, u_applied):
        self._u_applied = float(u_applied)
        return np.array([xc[1]] + list(self.reference.derivative(xc[1:], self.target)))
