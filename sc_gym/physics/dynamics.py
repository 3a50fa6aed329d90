"""Reduced dynamics of the motor-driven flexible slider-crank (paper eq. 1-6, 17; docs/model.md).

Co-ordinates ``Q = [phi, theta, g_1 .. g_n]``: ``p = phi`` (rod angle, dependent) and
``q = [theta, g]`` (independent).  The crank pin is ``A = r (cos theta, sin theta)``, the slider
``B = (x_B, 0)``; the rod's chord has unit vector ``e1 = (cos phi, -sin phi)`` and normal
``e2 = (sin phi, cos phi)``; the constraint (eq. 2) is ``Phi = r sin theta - l sin phi = 0``.
A rod point at chord distance ``x`` is ``R(x) = A + x e1 + w(x, t) e2`` with the assumed modes
``w = sum_i g_i sin(i pi x / l)`` (Euler-Bernoulli, pinned-pinned).

Kinetic energy ``T = 1/2 J thetadot^2 + 1/2 rhoA int_0^l |Rdot|^2 dx + 1/2 m_B xdot_B^2``,
strain energy ``V = sum_i 1/4 EI l (i pi / l)^4 g_i^2``, modal damping ``2 zeta_s omega_i m_i``,
crank friction ``B_m thetadot``, motor torque ``K_t U`` and an optional gravity ``-y``.  The
modal integrals are closed-form and computed once per model.

Lagrange's equations in ``Q`` with the multiplier give eq. (3); eliminating ``lambda`` and
``phidd`` by co-ordinate partitioning gives eq. (5)/(17)::

    Mhat(q) qdd + Nhat(q, qdot) = Qhat U + J_B^T F_Bx

where ``F_Bx`` is the x-force on slider B (the impact force) and ``J_B = dx_B/dq``.
With ``S(q) = dQdot/dqdot`` this is ``Mhat = S^T M S`` and ``Nhat = S^T (M s_c + N)`` (``s_c`` the
velocity part of ``phidd``), which is exactly the paper's elimination.

Units: everything here is SI with time-derivatives in seconds (rad/s, m/s).  The integrators
(``sc_gym.simulation.simulate``) work in tau = omega_ref t at their public boundary.

The compiled terms are pure functions of arrays in :mod:`sc_gym.physics.terms` (numba ``cache=True``);
the :class:`SliderCrankModel` class holds the rig constants and gives NumPy-friendly wrappers.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from sc_gym.physics.params import ConfigError, Rig, positive_number
from sc_gym.physics.terms import (
    AXIAL_,
    BM_,
    EI_,
    GRAV_,
    J_,
    KG_,
    KT_,
    L_,
    MB_,
    MP_,
    N_PRM,
    OMEGA_,
    R_,
    RHOA_,
    KernelModel,
    accel,
    effective_reduced,
    full_terms,
    kinematics,
    reduced_terms,
    solve_accel_prescribed,
)

__all__ = ["SliderCrankModel", "RK4_STABLE_HW", "max_stable_substep", "resolve_substep"]

#: RK4's stability interval on the imaginary axis is |h w| <= 2 sqrt(2) = 2.83; a fixed RK4 sub-step
#: h (tau) keeps h w_max <= 2.5 for the highest bending mode (w_n = n^2 in rad/tau), a 12 % margin
#: that also covers the randomized plants' stiffer rods (EI + 10 %: w + 4.9 %)
RK4_STABLE_HW = 2.5


def max_stable_substep(model) -> float:
    """The largest fixed RK4 sub-step (tau) that is stable for the model's highest bending mode,
    ``RK4_STABLE_HW / (omega_n / omega_ref)``; ``inf`` for a rigid rod (n_modes = 0).

    Mode n of the pinned-pinned rod runs at n^2 omega_1 (docs/model.md), so the bound falls as
    1/n^2: 1/60 tau (the env's default) is within it up to n_modes = 12."""
    if model.n_modes == 0:
        return math.inf
    return RK4_STABLE_HW / (float(model.rig.modal_frequencies[-1]) / model.omega_ref)


def resolve_substep(model, substep, default: float) -> float:
    """The RK4 sub-step (tau) of a run: ``default`` (``substep`` None), shortened to
    :func:`max_stable_substep` where the highest mode needs it, or the ``substep`` given.

    Raises
    ------
    ConfigError
        ``substep`` not a positive number, or past the stability bound of the highest mode (RK4
        would diverge numerically, which a run would report as physics).
    """
    bound = max_stable_substep(model)
    if substep is None:
        return min(float(default), bound)
    h = positive_number("substep", substep, "tau")
    if h > bound:
        raise ConfigError(f"substep = {substep!r} tau: RK4 is unstable for mode {model.n_modes} of this rod "
                          f"({model.rig.modal_frequencies[-1] / model.omega_ref:.4g} rad/tau); must be <= "
                          f"{bound:.4g} tau (h omega_n <= {RK4_STABLE_HW}), or leave it at None")
    return h

# ----------------------------------------------------------------------------------------
# the model
# ----------------------------------------------------------------------------------------
def geometric_integrals(n: int, l: float) -> np.ndarray:
    """D_p[i, j] = int_0^l x^p psi_i'(x) psi_j'(x) dx for p = 0, 1, 2 (closed form), shape (3, n, n).

    psi_i = sin(i pi x / l); with C_p(m) = int_0^l x^p cos(m pi x / l) dx and
    cos a cos b = (cos(a - b) + cos(a + b)) / 2.
    """

    def C(p, m):
        if m == 0:
            return l ** (p + 1) / (p + 1)
        km2 = (m * math.pi) ** 2
        sign = -1.0 if m % 2 else 1.0
        if p == 0:
            return 0.0
        if p == 1:
            return l * l * (sign - 1.0) / km2
        return 2.0 * l**3 * sign / km2

    D = np.zeros((3, n, n))
    for p in range(3):
        for i in range(1, n + 1):
            for j in range(1, n + 1):
                D[p, i - 1, j - 1] = (i * math.pi / l) * (j * math.pi / l) * 0.5 * (C(p, abs(i - j)) + C(p, i + j))
    return D


def modal_integrals(n: int, l: float):
    """a_i = int_0^l sin(i pi x/l) dx and b_i = int_0^l x sin(i pi x/l) dx (closed form)."""
    i = np.arange(1, n + 1, dtype=float)
    sign = (-1.0) ** i
    a = l / (i * np.pi) * (1.0 - sign)
    b = -(l**2) * sign / (i * np.pi)
    return a, b


class SliderCrankModel:
    """The reduced flexible slider-crank of eq. (5)/(17) for one rig.

    Parameters
    ----------
    rig : Rig
        The rig (``sc_gym.load_rig()``); any ``n_modes >= 0``.
    omega_ref : float, optional
        The time base of tau = omega_ref t in rad/s; default the rig's own ``omega_1``.  The
        env's randomized plants pass the nominal rig's value so tau means the same everywhere.

    Notes
    -----
    All methods are SI with time-derivatives in seconds: ``q = [theta (rad), g (m)]``,
    ``qd = [thetadot (rad/s), gdot (m/s)]``.  ``simulate`` converts to tau units
    (``q' = qd / omega_ref``, ``q'' = qdd / omega_ref**2``).
    """

    def __init__(self, rig: Rig, omega_ref: Optional[float] = None):
        if not isinstance(rig, Rig):
            raise TypeError(f"SliderCrankModel needs a Rig (sc_gym.load_rig()), got {type(rig).__name__}")
        self.rig = rig
        self.n_modes = n = rig.n_modes
        self.n_q = n + 1
        if omega_ref is None:
            omega_ref = rig.omega_1
        self.omega_ref = positive_number("omega_ref", omega_ref, "rad/s")
        a, b = modal_integrals(n, rig.rod_length)
        self._a = a
        self._b = b
        self._k = rig.modal_stiffness.astype(float)
        self._c = 2.0 * rig.structural_damping * rig.modal_frequencies * rig.modal_mass
        prm = np.zeros(N_PRM + 3 * n * n)
        prm[R_] = rig.crank_length
        prm[L_] = rig.rod_length
        prm[RHOA_] = rig.rho_A
        prm[J_] = rig.crank_inertia
        prm[MB_] = rig.slider_mass
        prm[KT_] = rig.torque_constant
        prm[BM_] = rig.viscous_friction
        prm[GRAV_] = rig.gravity
        prm[OMEGA_] = omega_ref
        prm[MP_] = rig.free_slider_mass
        prm[EI_] = rig.EI
        prm[AXIAL_] = 1.0 if rig.axial_stiffening else 0.0
        prm[KG_:] = geometric_integrals(n, rig.rod_length).reshape(-1)
        self._prm = prm
        self._km = KernelModel(self._prm, self._a, self._b, self._k, self._c)
        self._Mf = np.empty((n + 2, n + 2))
        self._Nf = np.empty(n + 2)

    # packed arrays for the compiled integrators --------------------------------------
    @property
    def kernel_args(self):
        """The :class:`~sc_gym.physics.terms.KernelModel` ``(prm, a, b, kmod, cmod)`` the compiled kernels take."""
        return self._km

    # argument checks ------------------------------------------------------------------
    def _vec(self, v, name: str) -> np.ndarray:
        arr = np.asarray(v, dtype=float).reshape(-1)
        if arr.shape[0] != self.n_q:
            raise ValueError(f"{name} has {arr.shape[0]} entries; this model needs n_modes + 1 = {self.n_q}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} = {arr.tolist()}: all entries must be finite")
        return arr

    # kinematics -----------------------------------------------------------------------
    def phi(self, q) -> float:
        """Rod angle phi(theta) = arcsin(r sin(theta) / l), rad."""
        return float(np.arcsin(self.rig.crank_length * np.sin(np.asarray(q, float).reshape(-1)[0]) / self.rig.rod_length))

    def x_B(self, q) -> float:
        """Slider position x_B = r cos(theta) + l cos(phi) (eq. 48), m."""
        th = float(np.asarray(q, float).reshape(-1)[0])
        r, l = self.rig.crank_length, self.rig.rod_length
        return r * math.cos(th) + math.sqrt(l * l - (r * math.sin(th)) ** 2)

    def J_B(self, q) -> np.ndarray:
        """Slider Jacobian J_B = dx_B/dq (1-D, length n+1; zero on the modes), m/rad."""
        q = self._vec(q, "q")
        _, _, _, _, dxB = kinematics(q[0], 0.0, self._prm)
        out = np.zeros(self.n_q)
        out[0] = dxB
        return out

    # reduced dynamics (SI) -----------------------------------------------------------
    def _terms(self, q, qd):
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        Mh = np.empty((self.n_q, self.n_q))
        Nh = np.empty(self.n_q)
        JB = np.empty(self.n_q)
        reduced_terms(q, qd, self._km, self._Mf, self._Nf, Mh, Nh, JB)
        return Mh, Nh, JB

    def M_hat(self, q) -> np.ndarray:
        """Reduced mass matrix Mhat(q) of eq. (5), SI (kg m^2, kg m, kg)."""
        return self._terms(q, np.zeros(self.n_q))[0]

    def N_hat(self, q, qd) -> np.ndarray:
        """Reduced nonlinear vector Nhat(q, qdot) of eq. (5): velocity terms, stiffness,
        damping, friction and gravity (SI generalised forces)."""
        return self._terms(q, qd)[1]

    def Q_hat(self, q=None) -> np.ndarray:
        """Input vector Qhat of eq. (5): generalised force per ampere, [K_t, 0, ..] (N m/A)."""
        out = np.zeros(self.n_q)
        out[0] = self.rig.torque_constant
        return out

    def effective_terms(self, q, qd):
        """``(M, N)`` of ``M qdd + N = Qhat U`` without contact, SI: Mhat and Nhat, plus the rod's
        geometric stiffness when ``axial_stiffening`` is set (then M is not symmetric).  The
        controllers design on these (:func:`sc_gym.physics.terms.effective_reduced`)."""
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        return effective_reduced(q, qd, self._km)

    def A1(self, q) -> np.ndarray:
        """First row of Mhat^-1 (the controllers' A_1, eq. 23)."""
        return np.linalg.inv(self.M_hat(q))[0]

    def accel(self, q, qd, U: float = 0.0, F_Bx: float = 0.0) -> np.ndarray:
        """Accelerations qdd (rad/s^2, m/s^2) of eq. (17) for current ``U`` (A) and an x-force
        ``F_Bx`` (N) on slider B."""
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        U = float(U)
        if not math.isfinite(U):
            raise ValueError(f"current U = {U!r}: must be finite (A)")
        out = np.empty(self.n_q)
        accel(q, qd, U, float(F_Bx), self._km, out)
        return out

    def accel_prescribed(self, q, qd, thetadd: float, F_Bx: float = 0.0):
        """Prescribed crank (inverse dynamics): ``(qdd, U)`` for crank acceleration ``thetadd``
        (rad/s^2) given; qdd[0] = thetadd, qdd[1:] from the g-rows of eq. (17) and U (A) the
        current the motor must supply (SI; the geometric stiffness is in when the rig's
        ``axial_stiffening`` is set)."""
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        Mh, Nh, JB = self._terms(q, qd)
        out = np.empty(self.n_q)
        U = solve_accel_prescribed(q, qd, float(thetadd), float(F_Bx), self._prm, Mh, Nh, JB, out)
        return out, float(U)

    # the unreduced system of eq. (3) ----------------------------------------------------
    def augmented_system(self, q, qd, U: float = 0.0, F_Bx: float = 0.0):
        """The (n+3)x(n+3) system of eq. (3) in Q = [phi, theta, g]:
        ``[[M, Phi_Q^T], [Phi_Q, 0]] [Qdd; lambda] = [B U - N + Q_F; gamma]``.

        Returns ``(A, rhs)``; ``np.linalg.solve(A, rhs)[1:n+2]`` are the accelerations qdd.
        """
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        n = self.n_modes
        r, l = self.rig.crank_length, self.rig.rod_length
        phi, phi_th, phid, xB, dxB = kinematics(q[0], qd[0], self._prm)
        Qd = np.concatenate([[phid], qd])
        M = np.empty((n + 2, n + 2))
        N = np.empty(n + 2)
        full_terms(phi, q, Qd, self._km, M, N)
        PhiQ = np.zeros(n + 2)
        PhiQ[0] = -l * math.cos(phi)
        PhiQ[1] = r * math.cos(q[0])
        gamma = r * math.sin(q[0]) * qd[0] ** 2 - l * math.sin(phi) * phid**2
        # x-force on B: x_B = r cos(theta) + l cos(phi) as a function of Q
        QF = np.zeros(n + 2)
        QF[0] = -l * math.sin(phi) * F_Bx
        QF[1] = -r * math.sin(q[0]) * F_Bx
        A = np.zeros((n + 3, n + 3))
        A[: n + 2, : n + 2] = M
        A[: n + 2, n + 2] = PhiQ
        A[n + 2, : n + 2] = PhiQ
        rhs = np.empty(n + 3)
        rhs[: n + 2] = -N + QF
        rhs[1] += self.rig.torque_constant * U
        rhs[n + 2] = gamma
        return A, rhs

    # energies ------------------------------------------------------------------------
    def kinetic_energy(self, q, qd) -> float:
        """T = 1/2 qdot^T Mhat qdot, J."""
        qd = self._vec(qd, "qd")
        return 0.5 * float(qd @ self.M_hat(q) @ qd)

    def strain_energy(self, q) -> float:
        """V = sum_i 1/2 k_i g_i^2, J."""
        q = self._vec(q, "q")
        return 0.5 * float(np.sum(self._k * q[1:] ** 2))

    def gravity_energy(self, q) -> float:
        """Potential of gravity along -y (rod only; the crank is balanced, B stays at y = 0), J."""
        gr = self.rig.gravity
        if gr == 0.0:
            return 0.0
        q = self._vec(q, "q")
        r, l, rA = self.rig.crank_length, self.rig.rod_length, self.rig.rho_A
        phi = self.phi(q)
        return gr * rA * (l * r * math.sin(q[0]) - 0.5 * l * l * math.sin(phi) + math.cos(phi) * float(self._a @ q[1:]))

    def potential_energy(self, q) -> float:
        """Strain plus gravity energy, J."""
        return self.strain_energy(q) + self.gravity_energy(q)

    def total_energy(self, q, qd) -> float:
        """Mechanical energy T + V, J."""
        return self.kinetic_energy(q, qd) + self.potential_energy(q)

    def effective_mass_B(self, q) -> float:
        """Effective mass of the mechanism at B along x, 1 / (J_B Mhat^-1 J_B^T), kg (GMB)."""
        JB = self.J_B(q)
        return 1.0 / float(JB @ np.linalg.solve(self.M_hat(q), JB))

    def __repr__(self) -> str:
        return f"SliderCrankModel(n_modes={self.n_modes}, omega_ref={self.omega_ref:.4f} rad/s)"
