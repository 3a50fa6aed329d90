"""CasADi model of the reduced flexible slider-crank for the optimal-control oracle (docs/model.md, docs/oracle.md).

The model is derived here from the energies of docs/model.md, independently of the compiled kernels of
``sc_gym.physics.dynamics`` (it shares only the equations): with ``phi(theta) = asin(r sin(theta) / l)``
substituted, the kinetic energy ``T(q, qdot)`` of crank, rod (assumed modes, closed-form modal
integrals) and slider B is a function of the independent co-ordinates ``q = [theta, g]`` alone,
so Lagrange's equations in q give the reduced form of eq. (5)/(17) directly::

    Mhat = d^2 T / dqdot^2,
    Nhat = (d/dq dT/dqdot) qdot - dT/dq + dV/dq + C qdot + [B_m thetadot, 0, ..],
    Mhat qdd + Nhat = Qhat U + J_B^T F_Bx,   Qhat = [K_t, 0, ..].

(eliminating the multiplier of eq. (3) by co-ordinate partitioning yields the same equations,
since the constraint of eq. (2) is holonomic and solved explicitly for phi).

Free slider P and the contact (docs/model.md) are part of the state: ``xi = side (x_B - x_P)``,
``xi_dot = side (xdot_B - v_P)`` (SI) and a smoothed CFM force, so that the problem is smooth::

    F = K sp(xi; w) spos(1 + c xi_dot / kappa),   K = m* (kappa / xi_m)^2   (mu = c K / kappa)

with ``sp(x; w) = w log(1 + exp(x / w))`` (softplus of width w, m), ``spos`` a softplus of width
0.02 on the dimensionless damping factor (the exact law has ``F = max(0, xi (K + mu xi_dot))`` for
xi > 0), ``c`` the law's damping ratio (``sc_gym.physics.impact.cfm_damping_ratio``) and ``kappa`` (m/s) the
closing speed at contact onset.  The env fixes K and mu at each contact's onset from its closing
speed, so a slower approach gives a softer contact; the model carries that as a smooth
sample-and-hold state ``kappa`` that follows the closing speed while B and P are apart and freezes
during contact::

    kappa' = lam (1 - s(xi)) (xi_dot - kappa),   s(xi) = (1 + tanh((xi + 3 w) / w)) / 2

(``lam`` in 1/tau; 0 holds kappa).  ``m* = 0`` turns the contact off.  The generalised force on q is
``-side J_B^T F``, on P ``+side F``.

State (tau units, tau = omega_ref t): ``y = [theta, g_1..g_n, theta', g', x_P, v_P, kappa]`` in rad,
m, rad/tau, m/tau, m, m/tau, m/s.  Contact parameters ``p = [m*, c, xi_m, w, side, lam]`` (kg, -, m,
m, +-1, 1/tau).  The task's reference model (exact discretisation) is here too: its samples are an
input of the v1 running costs (:meth:`OracleModel.interval_quadrature`).  CasADi is imported lazily
(an optional extra, ``pip install .[oracle]``).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from scipy.linalg import expm

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.fused_rhs import rk4_combination
from sc_gym.physics.params import Rig

__all__ = ["OracleModel", "import_casadi", "reference_offsets", "reference_samples", "DAMPING_SMOOTHING"]

#: width of the softplus that keeps the damping factor ``1 + (mu/K) xi_dot`` positive (dimensionless)
DAMPING_SMOOTHING = 0.02
#: width of the softplus that keeps the held onset speed kappa positive (m/s)
SPEED_SMOOTHING = 1e-3
#: floor of the held onset speed (m/s): a separating kappa (< 0) makes the softplus underflow to 0
SPEED_FLOOR = 1e-4
#: number of contact parameters
N_P = 6
#: Gauss-Legendre nodes (fractions of a sub-step) and weights of the v1 running costs' quadrature
#: (6 nodes: exact for the squared quintic interpolants, degree 10)
QUADRATURE_NODES = tuple(tuple(float(v) for v in a) for a in
                         ((np.polynomial.legendre.leggauss(6)[0] + 1) / 2, np.polynomial.legendre.leggauss(6)[1] / 2))


def _hermite5(s):
    """Quintic Hermite basis on [0, 1] at s: value, rate, acceleration at 0, then at 1."""
    return (1 - 10 * s**3 + 15 * s**4 - 6 * s**5, s - 6 * s**3 + 8 * s**4 - 3 * s**5,
            (s**2 - 3 * s**3 + 3 * s**4 - s**5) / 2, 10 * s**3 - 15 * s**4 + 6 * s**5,
            -4 * s**3 + 7 * s**4 - 3 * s**5, (s**3 - 2 * s**4 + s**5) / 2)


def _hermite5_rate(s):
    """d/ds of :func:`_hermite5`."""
    return (-30 * s**2 + 60 * s**3 - 30 * s**4, 1 - 18 * s**2 + 32 * s**3 - 15 * s**4,
            (2 * s - 9 * s**2 + 12 * s**3 - 5 * s**4) / 2, 30 * s**2 - 60 * s**3 + 30 * s**4,
            -12 * s**2 + 28 * s**3 - 15 * s**4, (3 * s**2 - 8 * s**3 + 5 * s**4) / 2)


def import_casadi():
    """The ``casadi`` module, or a clear ImportError naming the optional extra."""
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError("the optimal-control oracle needs CasADi: pip install 'sc-gym[oracle]' "
                          "(casadi>=3.6)") from exc
    return casadi


def _softplus(ca, x, width):
    """Numerically safe softplus ``width log(1 + exp(x / width))`` (same units as x)."""
    return ca.fmax(x, 0) + width * ca.log1p(ca.exp(-ca.fabs(x) / width))


class OracleModel:
    """CasADi functions of one plant (a rig, nominal or a randomized draw).

    Parameters
    ----------
    plant : Rig or SliderCrankModel
        The plant.  A ``SliderCrankModel`` also gives its ``omega_ref``.
    omega_ref : float, optional
        Time base of tau in rad/s (default: the model's, else the rig's own omega_1).  Randomized
        plants of the env use the nominal rig's omega_1.

    Raises
    ------
    NotImplementedError
        For a rig with ``axial_stiffening`` on (the geometric stiffness is not in this model).
    """

    def __init__(self, plant, omega_ref: Optional[float] = None):
        if isinstance(plant, SliderCrankModel):
            rig = plant.rig
            omega_ref = plant.omega_ref if omega_ref is None else omega_ref
        elif isinstance(plant, Rig):
            rig = plant
        else:
            raise TypeError(f"plant must be a Rig or a SliderCrankModel, got {type(plant).__name__}")
        if rig.axial_stiffening:
            raise NotImplementedError("OracleModel: axial_stiffening = true is not modelled by the oracle "
                                      "(the rod's geometric stiffness, docs/fidelity.md); use a rig with axial_stiffening false")
        self.rig = rig
        self.omega_ref = float(rig.omega_1 if omega_ref is None else omega_ref)
        if not (math.isfinite(self.omega_ref) and self.omega_ref > 0):
            raise ValueError(f"omega_ref = {omega_ref!r}: must be a finite number > 0 (rad/s)")
        self.n_modes = rig.n_modes
        self.n_q = rig.n_modes + 1
        self.n_y = 2 * self.n_q + 3
        self._build()

    # ----------------------------------------------------------------------------------
    def _energies(self, ca, q, qd):
        """(T, V) in J of the reduced co-ordinates (SI), from docs/model.md."""
        rig = self.rig
        n = self.n_modes
        r, l, rA = rig.crank_length, rig.rod_length, rig.rho_A
        th = q[0]
        g = q[1:]
        gd = qd[1:]
        i = np.arange(1, n + 1, dtype=float)
        a = l / (i * np.pi) * (1.0 - (-1.0) ** i)  # int_0^l sin(i pi x / l) dx
        b = -(l**2) * (-1.0) ** i / (i * np.pi)  # int_0^l x sin(i pi x / l) dx
        phi = ca.asin(r * ca.sin(th) / l)
        phid = ca.jtimes(phi, q, qd)
        xBd = ca.jtimes(r * ca.cos(th) + l * ca.cos(phi), q, qd)
        thd = qd[0]
        ag = ca.dot(ca.DM(a), g) if n else 0
        agd = ca.dot(ca.DM(a), gd) if n else 0
        bgd = ca.dot(ca.DM(b), gd) if n else 0
        gg = ca.dot(g, g) if n else 0
        ggd = ca.dot(gd, gd) if n else 0
        s, c = ca.sin(th + phi), ca.cos(th + phi)
        # rho A int |Rdot|^2 dx with Rdot = Adot + w phid e1 + (wdot - x phid) e2,
        # Adot.e1 = -r thd sin(th + phi), Adot.e2 = r thd cos(th + phi)
        rod = rA * (l * r * r * thd**2 + phid**2 * 0.5 * l * gg + 0.5 * l * ggd - 2 * phid * bgd
                    + phid**2 * l**3 / 3 - 2 * r * thd * s * phid * ag + 2 * r * thd * c * (agd - phid * 0.5 * l * l))
        T = 0.5 * rig.crank_inertia * thd**2 + 0.5 * rod + 0.5 * rig.slider_mass * xBd**2
        kmod = 0.5 * rig.EI * l * (i * np.pi / l) ** 4 / 2.0  # V = sum 1/4 EI l (i pi/l)^4 g_i^2
        V = ca.dot(ca.DM(kmod), g**2) if n else 0
        if rig.gravity != 0.0:
            V = V + rig.gravity * rA * (l * r * ca.sin(th) - 0.5 * l * l * ca.sin(phi) + ca.cos(phi) * ag)
        return T, V

    def _build(self):
        ca = import_casadi()
        rig = self.rig
        k, n, om = self.n_q, self.n_modes, self.omega_ref
        r, l = rig.crank_length, rig.rod_length
        q = ca.SX.sym("q", k)
        qd = ca.SX.sym("qd", k)
        T, V = self._energies(ca, q, qd)
        M = ca.hessian(T, qd)[0]
        dTdqd = ca.gradient(T, qd)
        i = np.arange(1, n + 1, dtype=float)
        omega_i = (i * np.pi) ** 2 * math.sqrt(rig.EI / (rig.rho_A * l**4))
        cmod = np.concatenate([[rig.viscous_friction], 2 * rig.structural_damping * omega_i * 0.5 * l * rig.rho_A])
        N = ca.mtimes(ca.jacobian(dTdqd, q), qd) - ca.gradient(T, q) + ca.gradient(V, q) + ca.DM(cmod) * qd
        xB = r * ca.cos(q[0]) + ca.sqrt(l * l - (r * ca.sin(q[0])) ** 2)
        JB = ca.jacobian(xB, q).T
        self.terms = ca.Function("terms", [q, qd], [M, N, JB, xB], ["q", "qd"], ["M_hat", "N_hat", "J_B", "x_B"])
        # the tau-unit right-hand side with the contact
        y = ca.SX.sym("y", self.n_y)
        U = ca.SX.sym("U")
        p = ca.SX.sym("p", N_P)  # m* (kg), c, xi_m (m), w (m), side (+1/-1), lam (1/tau)
        m_star, c, xi_m, w, side, lam = (p[j] for j in range(N_P))
        qy, qdy = y[:k], om * y[k:2 * k]
        Mq, Nq, Jq, xBq = self.terms(qy, qdy)
        xi = side * (xBq - y[2 * k])
        xi_dot = side * (ca.dot(Jq, qdy) - om * y[2 * k + 1])
        kappa = _softplus(ca, y[2 * k + 2], SPEED_SMOOTHING) + SPEED_FLOOR
        K = m_star * (kappa / xi_m) ** 2
        F = K * _softplus(ca, xi, w) * _softplus(ca, 1 + c * xi_dot / kappa, DAMPING_SMOOTHING)
        rhs = -Nq + Jq * (-side * F)
        rhs[0] += rig.torque_constant * U
        qdd = ca.solve(Mq, rhs)
        hold = 0.5 * (1 + ca.tanh((xi + 3 * w) / w))
        dkappa = lam * (1 - hold) * (xi_dot - y[2 * k + 2])
        dy = ca.vertcat(y[k:2 * k], qdd / om**2, y[2 * k + 1], side * F / (rig.free_slider_mass * om**2), dkappa)
        self.rhs = ca.Function("rhs", [y, U, p], [dy, F], ["y", "U", "p"], ["dy", "F"])

    # ----------------------------------------------------------------------------------
    def interval(self, n_sub: int):
        """CasADi Function ``(y, U, p, dtau) -> y_next``: ``n_sub`` classical RK4 steps of length
        ``dtau / n_sub`` (tau) with the current U (A) held (zero-order hold)."""
        return self._rk4(n_sub, False)

    def interval_quadrature(self, n_sub: int):
        """CasADi Function ``(y, U, p, dtau, r) -> (y_next, q)``: :meth:`interval` and the integrals
        over the interval (tau) of the running costs ``(theta - theta_r)^2`` (rad^2), ``||g||^2`` (m^2)
        and ``(theta' - omega_r)^2`` ((rad/tau)^2).  Per RK4 sub-step, theta and g follow the quintic
        Hermite interpolant of their values, rates and accelerations at its two ends (the RK4 states,
        accurate to the integrator's order; RK4's own stage states are not: their O(h^2) errors
        would swamp a small squared tracking error), integrated by Gauss-Legendre at
        :data:`QUADRATURE_NODES`.  ``r`` (``2 n_sub n_nodes``) holds ``theta_r`` (rad) at the nodes
        ``tau_0 + (i + s) h`` (sub-step i, node s), then ``omega_r`` (rad/tau) there
        (:func:`reference_samples`)."""
        return self._rk4(n_sub, True)

    def _quadrature(self, ca, xa, fa, xb, fb, h, r, off, n_r):
        """The running costs' integrals over one sub-step of length h from its end states xa, xb
        and their derivatives fa, fb; reference samples ``r[off + node]`` and ``r[n_r + off + node]``."""
        k = self.n_q
        c0, d0, a0 = xa[:k], xa[k:2 * k], fa[k:2 * k]
        c1, d1, a1 = xb[:k], xb[k:2 * k], fb[k:2 * k]
        q = 0
        for m, (sg, wg) in enumerate(zip(*QUADRATURE_NODES)):
            H = _hermite5(sg)
            dH = _hermite5_rate(sg)
            c = H[0] * c0 + h * H[1] * d0 + h * h * H[2] * a0 + H[3] * c1 + h * H[4] * d1 + h * h * H[5] * a1
            dth = (dH[0] * c0[0] + h * dH[1] * d0[0] + h * h * dH[2] * a0[0] + dH[3] * c1[0] + h * dH[4] * d1[0]
                   + h * h * dH[5] * a1[0]) / h
            L = ca.vertcat((c[0] - r[off + m]) ** 2, ca.sumsqr(c[1:k]) if k > 1 else 0, (dth - r[n_r + off + m]) ** 2)
            q = q + wg * h * L
        return q

    def _rk4(self, n_sub: int, quadrature: bool):
        ca = import_casadi()
        if int(n_sub) < 1:
            raise ValueError(f"n_sub = {n_sub!r}: must be an integer >= 1")
        n_sub = int(n_sub)
        n_r = n_sub * len(QUADRATURE_NODES[0])
        y = ca.SX.sym("y", self.n_y)
        U = ca.SX.sym("U")
        p = ca.SX.sym("p", N_P)
        dtau = ca.SX.sym("dtau")
        r = ca.SX.sym("r", 2 * n_r)
        h = dtau / n_sub
        x = y
        xs, fs = [y], []
        for _ in range(n_sub):
            k1 = self.rhs(x, U, p)[0]
            k2 = self.rhs(x + 0.5 * h * k1, U, p)[0]
            k3 = self.rhs(x + 0.5 * h * k2, U, p)[0]
            k4 = self.rhs(x + h * k3, U, p)[0]
            x = x + rk4_combination(h, k1, k2, k3, k4)
            xs.append(x)
            fs.append(k1)
        if not quadrature:
            return ca.Function(f"interval_{n_sub}", [y, U, p, dtau], [x], ["y", "U", "p", "dtau"], ["y_next"])
        fs.append(self.rhs(x, U, p)[0])  # the end's accelerations under the held current
        ng = len(QUADRATURE_NODES[0])
        q = sum(self._quadrature(ca, xs[i], fs[i], xs[i + 1], fs[i + 1], h, r, i * ng, n_r) for i in range(n_sub))
        return ca.Function(f"interval_q_{n_sub}", [y, U, p, dtau, r], [x, q], ["y", "U", "p", "dtau", "r"],
                           ["y_next", "q"])

    def initial_state(self, theta0: float, dtheta0: float, x_P0: float) -> np.ndarray:
        """The state vector at tau = 0: crank at theta0 (rad), theta0' (rad/tau), rod undeflected, P
        at rest at x_P0 (m), the held closing speed kappa at 0 m/s."""
        y0 = np.zeros(self.n_y)
        y0[0] = theta0
        y0[self.n_q] = dtheta0
        y0[2 * self.n_q] = x_P0
        return y0

    def x_B(self, theta: float) -> float:
        """Slider position x_B (m) at crank angle theta (rad)."""
        return float(self.terms(np.r_[theta, np.zeros(self.n_modes)], np.zeros(self.n_q))[3])


# ----------------------------------------------------------------------------------------
# the task's reference (``task``: an ``sc_gym.oracle.problem.problem.OracleTask``)
# ----------------------------------------------------------------------------------------
def _reference_system(task):
    """(A, x0) of the task's reference model as a linear system ``x' = A x`` (the last state is 1):
    position ``[theta_rm, theta_rm', theta_rm'', 1]``, speed ``[theta0 + int omega_rm, omega_rm, omega_rm', 1]``."""
    a = np.asarray(task.reference_a, float)
    if task.task == "position":
        A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [-a[0], -a[1], -a[2], a[0] * task.target], [0, 0, 0, 0]], float)
        return A, np.array([task.theta0_rad, 0.0, 0.0, 1.0])
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, -a[0], -a[1], a[0] * task.target], [0, 0, 0, 0]], float)
    return A, np.array([task.theta0_rad, task.dtheta0_rad_per_tau, 0.0, 1.0])


def reference_offsets(task, grid_tau: np.ndarray) -> np.ndarray:
    """``ref_k`` (rad) with the env's tracking error ``e_k = theta(tau_k) - ref_k`` on ``grid_tau``.

    Position: ``ref = theta_rm`` of (47) with ``theta_rm(0) = theta0``, ``theta_rm'(0) = theta_rm''(0) = 0``.
    Speed: ``ref = theta0 + int_0^tau omega_rm dtau`` of (46) with ``omega_rm(0) = theta0'``,
    ``omega_rm'(0) = 0``.  Exact (matrix exponential) on each grid step.
    """
    A, x = _reference_system(task)
    out = np.empty(len(grid_tau))
    out[0] = x[0]
    for j in range(1, len(grid_tau)):
        x = expm(A * (grid_tau[j] - grid_tau[j - 1])) @ x
        out[j] = x[0]
    return out


def reference_samples(task, grid_tau: np.ndarray, n_sub) -> list:
    """Per interval j of ``grid_tau`` (absolute tau, from any start >= 0) with ``n_sub[j]`` RK4
    sub-steps: the ``r`` input of :meth:`OracleModel.interval_quadrature`, the reference angle of
    :func:`reference_offsets` (rad) at its quadrature nodes, then the reference speed there
    (rad/tau; theta_rm' for position).  Exact (matrix exponential)."""
    A, x = _reference_system(task)
    x = expm(A * grid_tau[0]) @ x
    cache = {}

    def prop(dt):
        key = round(float(dt), 13)
        if key not in cache:
            cache[key] = expm(A * dt)
        return cache[key]

    out = []
    for j in range(len(grid_tau) - 1):
        h = (grid_tau[j + 1] - grid_tau[j]) / int(n_sub[j])
        xs = []
        for i in range(int(n_sub[j])):
            x_i = prop(i * h) @ x
            xs += [prop(sg * h) @ x_i for sg in QUADRATURE_NODES[0]]
        xs = np.array(xs)
        out.append(np.r_[xs[:, 0], xs[:, 1]])
        x = prop(grid_tau[j + 1] - grid_tau[j]) @ x
    return out
