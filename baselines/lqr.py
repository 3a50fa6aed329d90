"""LQR position tracking on the linearized plant, with rigid-model reference feed-forward
(beyond the paper).

The plant (eq. 5, tau units) linearized at rest at ``(theta_0, g*)`` with the current as input::

    x = [theta - theta_rm, g - g*, theta' - theta_rm', g', z],   z = int (theta - theta_rm) dtau
    x' = A(theta_0) x + B(theta_0) dU

(``z`` adds integral action).  ``K = control.lqr(A, B, Q, R)`` with Bryson's rule:
``Q = diag(1/x_max^2)``, ``R = 1/u_max^2`` (``theta_max``, ``g_max``, ``dtheta_max``,
``dg_max``, ``z_max``, ``u_max`` in ``configs/controllers.yaml``).  The current is::

    U = U_ff(theta_rm, theta_rm', theta_rm'') - K(theta) x

``U_ff`` is the inverse dynamics of the rigid-rod (n_modes = 0) model of the rig along the
reference (47).  Why K depends on theta (``schedule: true``, the default): the crank-rod
coupling Mhat_{theta, g_i} changes sign along a half revolution (it is +rhoA r l/pi at theta = 0 and
the opposite at theta = pi), and the input gain A1 Qhat varies about 4x, so a single LQR designed at
theta* = 2 pi drives the rod's modes unstable when it starts from theta = pi.  K(theta) is therefore
designed on a grid of frozen-theta linearizations (every ``grid_deg`` degrees, linear interpolation,
periodic in theta).  Where a mode decouples from the crank (mode 2 at theta = pi/2, 3pi/2) the pair is
not stabilizable in the undamped model, so the design model carries a small modal damping ratio
``design_damping`` (the plant keeps its own).  ``schedule: false`` gives the plain LQR designed at
theta* alone.

Anti-windup: conditional integration of z (frozen while the applied current sits at the limit and
integrating would push the demand further past it).
"""

from __future__ import annotations

import math

import numpy as np

from sc_gym.physics.params import ConfigError

from baselines import vsc_kernels as F
from baselines import compiled as C
from .antiwindup import conditional_rate, limit_value
from .base import TrackingController, check_positive
from .stabilizer import equilibrium, jacobians
from .vsc import rigid_model

__all__ = ["LQR", "plant_linearization"]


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


#: gain tables K(theta) by (rig, omega_ref, grid, weights): the design is deterministic, and env
#: episodes or test runs make the same controller many times
_TABLES: dict = {}


def _lqr_gain(name, A, B, Q, R, where):
    import control

    try:
        K, _, E = control.lqr(A, B[:, None], Q, R)
    except Exception as exc:  # the Riccati solver fails on an unstabilizable pair
        raise ConfigError(f"controller '{name}': LQR design failed at {where} ({exc}); the linearized plant is "
                          "not stabilizable there") from None
    E = np.asarray(E)
    marginal = E.real >= -1e-9 * np.maximum(1.0, np.abs(E))
    if np.any(marginal):
        raise ConfigError(f"controller '{name}': LQR design at {where} leaves closed-loop poles "
                          f"{[complex(np.round(e, 6)) for e in E[marginal]]} on or right of the imaginary axis; the "
                          "linearized plant is not stabilizable there (a mode does not couple to the crank; give the "
                          "design model some design_damping)")
    return np.asarray(K, float).reshape(-1), E


class LQR(TrackingController):
    """LQR tracking of the reference model (47); states ``[theta_rm, theta_rm', theta_rm'', z]``.
    Anti-windup: ``derivative`` freezes z while ``u_applied`` is at ``current_limit`` with the same
    sign as the integral's push -K_z e."""

    task = "position"
    n_states = 4
    state_names = ["theta_rm", "dtheta_rm", "ddtheta_rm", "z"]

    def __init__(self, name, model, target, *, reference, theta_max, g_max, dtheta_max, dg_max, z_max, u_max,
                 schedule, grid_deg, design_damping, current_limit, description=""):
        check_positive(f"controller '{name}'", theta_max=theta_max, g_max=g_max, dtheta_max=dtheta_max,
                       dg_max=dg_max, z_max=z_max, u_max=u_max, grid_deg=grid_deg)
        if not (isinstance(design_damping, (int, float)) and 0 <= design_damping < 1):
            raise ConfigError(f"controller '{name}' design_damping = {design_damping!r}: must be in [0, 1)")
        super().__init__(name, model, "position", target, reference, current_limit, description)
        n = model.n_modes
        k = model.n_q
        self._k = k
        xmax = np.concatenate([[theta_max], np.full(n, g_max), [dtheta_max], np.full(n, dg_max), [z_max]])
        Q = np.diag(1.0 / xmax**2)
        R = np.array([[1.0 / u_max**2]])
        # modal damping of the design model (2 zeta omega_i on the g' columns, tau units)
        wi = model.rig.modal_frequencies / model.omega_ref
        Dd = np.zeros((2 * k + 1, 2 * k + 1))
        Dd[k + 1 : 2 * k, k + 1 : 2 * k] = -2.0 * design_damping * np.diag(wi)

        def design(theta0):
            A, B, qs = plant_linearization(model, theta0)
            return (*_lqr_gain(name, A + Dd, B, Q, R, f"theta = {theta0:.4g} rad"), qs)

        self.K, self.closed_loop_poles, qs = design(self.target)
        self.A, self.B = plant_linearization(model, self.target)[:2]
        self.g_star = qs[1:].copy()
        self.schedule = bool(schedule)
        if self.schedule:
            m = max(int(round(360.0 / grid_deg)), 8)
            self._grid = np.linspace(0.0, 2.0 * math.pi, m, endpoint=False)
            key = (model.rig, model.omega_ref, m, tuple(xmax), float(u_max), float(design_damping))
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
        self.gains = dict(K_at_target=self.K.tolist())

    def gain(self, theta: float) -> np.ndarray:
        """K used at crank angle theta."""
        if not self.schedule:
            return self.K
        x = (theta % (2.0 * math.pi)) / self._dth
        i = int(x)
        if i >= len(self._grid):
            i = len(self._grid) - 1
        f = x - i
        return (1.0 - f) * self._Ks[i] + f * self._Ks[i + 1]

    def initial_state(self, plant):
        if len(plant.q) < self._k:
            raise ConfigError(f"controller '{self.name}' is designed on {self._k - 1} modes; the plant has "
                              f"{len(plant.q) - 1}")
        return np.array([plant.q[0], 0.0, 0.0, 0.0])

    def derivative(self, tau, xc, plant, u_applied):
        # U depends on z through -K_z z: the increment e pushes U by -K_z e
        dz = conditional_rate(plant.q[0] - xc[0], u_applied, -self.gain(plant.q[0])[-1],
                              limit_value(self.current_limit))
        return np.array(self.reference.derivative(xc, self.target) + [dz])

    def current(self, tau, xc, plant):
        k = self._k
        q, dq = plant.q, plant.dq
        x = np.empty(2 * k + 1)
        x[0] = q[0] - xc[0]
        x[1:k] = q[1:k] - self.g_star
        x[k] = dq[0] - xc[1]
        x[k + 1 : 2 * k] = dq[1:k]
        x[2 * k] = xc[3]
        u_ff = F.rigid_inverse_dynamics(xc[0], xc[1], xc[2], self._w, self._rargs)
        return u_ff - float(self.gain(q[0]) @ x)

    def compiled(self) -> C.CompiledLaw:
        """The compiled law (:mod:`baselines.compiled`, ``LAW_LQR``): ``vec`` = g*, ``table`` the
        periodic K(theta) table (scheduled) or the single row K(theta*)."""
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
        cp[C.LQR_A0], cp[C.LQR_A1], cp[C.LQR_A2] = self.reference.a
        return C.make_law(C.LAW_LQR, cp, self.g_star, table, self.model.kernel_args, self._rargs, self.n_states, 3,
                          self.reference.a, self.target)

    def __repr__(self):
        return f"<{self.name}: LQR K(theta*)={np.array2string(self.K, precision=4)}>"
