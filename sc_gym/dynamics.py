"""Reduced dynamics of the motor-driven flexible slider-crank (paper eq. 1-6, 17; SPEC §3).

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
(``sc_gym.simulate``) work in tau = omega_ref t at their public boundary.

The compiled kernels are pure functions of arrays (numba ``cache=True``); the
:class:`SliderCrankModel` class holds the rig constants and gives NumPy-friendly wrappers.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from numba import njit

from .params import Rig

__all__ = ["SliderCrankModel"]

# indices into the packed parameter vector ``prm``
R_, L_, RHOA_, J_, MB_, KT_, BM_, GRAV_, OMEGA_, MP_, EI_, AXIAL_ = range(12)
N_PRM = 12
#: offset of the packed geometric-stiffness integrals D_0, D_1, D_2 (n x n each, row-major) that
#: follow the scalars in ``prm``: D_p[i, j] = int_0^l x^p psi_i' psi_j' dx (``sc_gym.fidelity``)
KG_ = N_PRM


# ----------------------------------------------------------------------------------------
# compiled kernels (SI units)
# ----------------------------------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def _solve_small(A, b, n):
    """Solve A x = b in place (Gaussian elimination, partial pivoting); x returned in b."""
    for k in range(n):
        piv = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                piv = i
        if piv != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[piv, j]
                A[piv, j] = tmp
            tmp = b[k]
            b[k] = b[piv]
            b[piv] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] * inv
            if f != 0.0:
                for j in range(k, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= A[k, j] * b[j]
        b[k] = s / A[k, k]


@njit(cache=True, error_model="numpy")
def _kinematics(theta, thetad, prm):
    """phi, phi_theta = dphi/dtheta, phidot, x_B, dx_B/dtheta (SI)."""
    return _kinematics_t(math.sin(theta), math.cos(theta), thetad, prm)


@njit(cache=True, inline="always", error_model="numpy")
def _kinematics_t(st, ct, thetad, prm):
    """:func:`_kinematics` from st = sin(theta), ct = cos(theta)."""
    r = prm[R_]
    l = prm[L_]
    sphi = r * st / l
    cphi = math.sqrt(1.0 - sphi * sphi)
    phi = math.asin(sphi)
    phi_th = r * ct / (l * cphi)
    phid = phi_th * thetad
    xB = r * ct + l * cphi
    dxB = -r * st - l * sphi * phi_th
    return phi, phi_th, phid, xB, dxB


@njit(cache=True, error_model="numpy")
def _full_terms(phi, q, Qd, prm, a, b, kmod, cmod, M, N):
    """Mass matrix M(Q) and vector N(Q, Qdot) of eq. (3), Q = [phi, theta, g].

    ``N`` holds the velocity (Coriolis/centrifugal) terms, the modal stiffness and damping, the
    crank friction and gravity; the input ``K_t U`` and the impact force are not in it.
    """
    theta = q[0]
    _full_terms_t(phi, q, Qd, prm, a, b, kmod, cmod, M, N, math.sin(theta), math.cos(theta), math.sin(phi),
                  math.cos(phi))


@njit(cache=True, inline="always", error_model="numpy")
def _full_terms_t(phi, q, Qd, prm, a, b, kmod, cmod, M, N, st, ct, sphi, cphi):
    """:func:`_full_terms` from the sines and cosines of theta and phi (computed once by the caller)."""
    n = a.shape[0]
    r = prm[R_]
    l = prm[L_]
    rA = prm[RHOA_]
    mB = prm[MB_]
    theta = q[0]
    phid = Qd[0]
    thd = Qd[1]
    s = math.sin(theta + phi)
    c = math.cos(theta + phi)
    ag = 0.0
    agd = 0.0
    gg = 0.0
    ggd = 0.0
    for i in range(n):
        ag += a[i] * q[1 + i]
        agd += a[i] * Qd[2 + i]
        gg += q[1 + i] * q[1 + i]
        ggd += q[1 + i] * Qd[2 + i]
    mm = 0.5 * rA * l  # modal mass
    # mass matrix ---------------------------------------------------------------------
    P = rA * (l**3 / 3.0 + 0.5 * l * gg) + mB * l * l * sphi * sphi
    Rr = -rA * r * (s * ag + c * 0.5 * l * l) + mB * r * l * st * sphi
    Tt = prm[J_] + rA * l * r * r + mB * r * r * st * st
    M[0, 0] = P
    M[0, 1] = Rr
    M[1, 0] = Rr
    M[1, 1] = Tt
    for i in range(n):
        Gi = rA * r * c * a[i]
        Bi = -rA * b[i]
        M[0, 2 + i] = Bi
        M[2 + i, 0] = Bi
        M[1, 2 + i] = Gi
        M[2 + i, 1] = Gi
        for j in range(n):
            M[2 + i, 2 + j] = 0.0
        M[2 + i, 2 + i] = mm
    # velocity terms: C = Mdot Qdot - 1/2 d(Qdot^T M Qdot)/dQ ---------------------------
    P_phi = 2.0 * mB * l * l * sphi * cphi
    R_phi = -rA * r * (c * ag - s * 0.5 * l * l) + mB * r * l * st * cphi
    R_th = -rA * r * (c * ag - s * 0.5 * l * l) + mB * r * l * ct * sphi
    T_th = 2.0 * mB * r * r * st * ct
    N[0] = 0.5 * P_phi * phid * phid + phid * rA * l * ggd + R_th * thd * thd
    N[1] = R_phi * phid * phid + 0.5 * T_th * thd * thd - 2.0 * rA * r * s * phid * agd
    for i in range(n):
        N[2 + i] = -rA * r * s * a[i] * thd * thd - 0.5 * rA * l * q[1 + i] * phid * phid
    # stiffness, damping, friction ------------------------------------------------------
    N[1] += prm[BM_] * thd
    for i in range(n):
        N[2 + i] += kmod[i] * q[1 + i] + cmod[i] * Qd[2 + i]
    # gravity along -y: V_g = grav rhoA (l r sin(theta) - l^2/2 sin(phi) + cos(phi) a.g) ------
    gr = prm[GRAV_]
    if gr != 0.0:
        N[0] += gr * rA * (-0.5 * l * l * cphi - sphi * ag)
        N[1] += gr * rA * l * r * ct
        for i in range(n):
            N[2 + i] += gr * rA * cphi * a[i]


@njit(cache=True, error_model="numpy")
def _reduced_terms(q, qd, prm, a, b, kmod, cmod, Mf, Nf, Mh, Nh, JB):
    """Mhat(q), Nhat(q, qdot) and J_B(q) of eq. (5) by co-ordinate partitioning (SI).

    ``Mf``, ``Nf`` are work arrays of size n+2; the results go into ``Mh`` ((n+1)^2), ``Nh`` and
    ``JB`` (n+1).  Returns (phi, phidot, x_B, xdot_B).
    """
    return _reduced_terms_w(q, qd, prm, a, b, kmod, cmod, Mf, Nf, Mh, Nh, JB, np.empty(a.shape[0] + 2))


@njit(cache=True, inline="always", error_model="numpy")
def _reduced_terms_w(q, qd, prm, a, b, kmod, cmod, Mf, Nf, Mh, Nh, JB, Qd):
    """:func:`_reduced_terms` with the work array ``Qd`` (n+2) given (no allocation)."""
    n = a.shape[0]
    theta = q[0]
    thd = qd[0]
    st = math.sin(theta)
    ct = math.cos(theta)
    phi, phi_th, phid, xB, dxB = _kinematics_t(st, ct, thd, prm)
    sp = math.sin(phi)
    cp = math.cos(phi)
    r = prm[R_]
    l = prm[L_]
    Qd[0] = phid
    Qd[1] = thd
    for i in range(n):
        Qd[2 + i] = qd[1 + i]
    _full_terms_t(phi, q, Qd, prm, a, b, kmod, cmod, Mf, Nf, st, ct, sp, cp)
    gamma = r * st * thd * thd - l * sp * phid * phid
    phidd_c = -gamma / (l * cp)
    # Mhat = S^T M S with S = [[phi_th, 0], [1, 0], [0, I]]
    Mh[0, 0] = Mf[1, 1] + 2.0 * phi_th * Mf[0, 1] + phi_th * phi_th * Mf[0, 0]
    for i in range(n):
        v = Mf[1, 2 + i] + phi_th * Mf[0, 2 + i]
        Mh[0, 1 + i] = v
        Mh[1 + i, 0] = v
        for j in range(n):
            Mh[1 + i, 1 + j] = Mf[2 + i, 2 + j]
    # Nhat = S^T (M[:, phi] phidd_c + N)
    Nh[0] = (Nf[1] + Mf[1, 0] * phidd_c) + phi_th * (Nf[0] + Mf[0, 0] * phidd_c)
    for i in range(n):
        Nh[1 + i] = Nf[2 + i] + Mf[2 + i, 0] * phidd_c
    JB[0] = dxB
    for i in range(n):
        JB[1 + i] = 0.0
    return phi, phid, xB, dxB * thd


@njit(cache=True, error_model="numpy")
def _axial_coeffs(theta, thd, FBx, prm):
    """Axial force of the rod from the rigid-body (g = 0) kinematics (SI; ``sc_gym.fidelity``).

    ``N(x) = (c0 + c1 x + c2 x^2) + (d0 + d1 x) thetadd`` (tension > 0) at chord distance x from
    the crank pin A, for crank angle/speed (theta, thd), crank acceleration thetadd and the
    x-force ``FBx`` on slider B: Newton-Euler of the rigid rod (moment about A for the shear at
    B), of slider B along x, and of the rod part [x, l] along the chord.
    """
    r = prm[R_]
    l = prm[L_]
    rA = prm[RHOA_]
    mB = prm[MB_]
    gr = prm[GRAV_]
    phi, phi_th, phid, xB, dxB = _kinematics(theta, thd, prm)
    st = math.sin(theta)
    ct = math.cos(theta)
    sphi = math.sin(phi)
    cphi = math.cos(phi)
    s = math.sin(theta + phi)
    c = math.cos(theta + phi)
    thd2 = thd * thd
    phid2 = phid * phid
    # phidd = phidd0 + phidd1 thetadd (twice-differentiated constraint)
    phidd0 = -(r * st * thd2 - l * sphi * phid2) / (l * cphi)
    phidd1 = phi_th
    # acceleration of A along e1 and e2
    aA1_0 = -r * c * thd2
    aA1_1 = -r * s
    aA2_0 = -r * s * thd2
    aA2_1 = r * c
    # slider acceleration
    xBdd0 = -r * ct * thd2 - l * cphi * phid2 - l * sphi * phidd0
    xBdd1 = -r * st - l * sphi * phidd1
    # pin force of the slider on the rod at B: normal part from the rod's moments about A,
    # chord part from the slider's x-balance m_B xBdd = FBx - F_B . x
    FB2_0 = rA * (0.5 * l * aA2_0 - l * l / 3.0 * phidd0) + 0.5 * rA * gr * l * cphi
    FB2_1 = rA * (0.5 * l * aA2_1 - l * l / 3.0 * phidd1)
    FB1_0 = (FBx - mB * xBdd0 - sphi * FB2_0) / cphi
    FB1_1 = (-mB * xBdd1 - sphi * FB2_1) / cphi
    # rod part [x, l] along e1: N(x) = F_B1 + int_x^l rhoA (grav sin(phi) - a(s).e1) ds,
    # a(s).e1 = aA1 - s phid^2
    p0 = gr * sphi - aA1_0
    c0 = FB1_0 + rA * l * p0 + 0.5 * rA * phid2 * l * l
    c1 = -rA * p0
    c2 = -0.5 * rA * phid2
    d0 = FB1_1 - rA * l * aA1_1
    d1 = rA * aA1_1
    return c0, c1, c2, d0, d1


@njit(cache=True, error_model="numpy")
def _geometric_forces(q, thd, FBx, prm, f0, f1):
    """K_G[N_0] g into ``f0`` and K_G[N_1] g into ``f1`` (n each; SI), K_G[N]_ij = int N psi_i' psi_j'."""
    n = q.shape[0] - 1
    c0, c1, c2, d0, d1 = _axial_coeffs(q[0], thd, FBx, prm)
    nn = n * n
    for i in range(n):
        s0 = 0.0
        s1 = 0.0
        for j in range(n):
            idx = KG_ + i * n + j
            D0 = prm[idx]
            D1 = prm[idx + nn]
            D2 = prm[idx + 2 * nn]
            gj = q[1 + j]
            s0 += (c0 * D0 + c1 * D1 + c2 * D2) * gj
            s1 += (d0 * D0 + d1 * D1) * gj
        f0[i] = s0
        f1[i] = s1


@njit(cache=True, inline="always", error_model="numpy")
def _solve_accel(q, qd, U, FBx, prm, Mh, Nh, JB, out):
    """Accelerations qdd (SI) from the reduced terms: Mhat qdd = Qhat U + J_B^T F_Bx - Nhat.

    ``Mh``, ``Nh``, ``JB`` come from :func:`_reduced_terms` at (q, qd) and are overwritten
    (``Mh`` by its factorisation).  ``U`` is the q-axis current (A), ``FBx`` the x-force on
    slider B (N).  With ``prm[AXIAL_]`` set the g-rows gain the geometric stiffness
    ``K_G[N] g`` of the rod's axial force N = N_0 + N_1 thetadd (``sc_gym.fidelity``): K_G[N_0] g
    goes to the right-hand side, K_G[N_1] g into column theta of the matrix, one solve.
    """
    k = q.shape[0]
    for i in range(k):
        out[i] = -Nh[i] + JB[i] * FBx
    out[0] += prm[KT_] * U
    if prm[AXIAL_] != 0.0 and k > 1:
        f0 = np.empty(k - 1)
        f1 = np.empty(k - 1)
        _geometric_forces(q, qd[0], FBx, prm, f0, f1)
        for i in range(k - 1):
            out[1 + i] -= f0[i]
            Mh[1 + i, 0] += f1[i]
    _solve_small(Mh, out, k)


@njit(cache=True, error_model="numpy")
def _solve_accel_prescribed(q, qd, thdd, FBx, prm, Mh, Nh, JB, out):
    """Prescribed crank: qdd (SI) with qdd[0] = ``thdd`` given, and the current U (A) it takes.

    The g-rows of eq. (17) (with the geometric stiffness when ``prm[AXIAL_]`` is set) give g'';
    the theta-row then gives the motor torque K_t U = Mhat[0] qdd + Nhat[0] - J_B[0] F_Bx.
    ``Mh`` is left intact.
    """
    k = q.shape[0]
    n = k - 1
    out[0] = thdd
    if n > 0:
        A = np.empty((n, n))
        rhs = np.empty(n)
        for i in range(n):
            rhs[i] = -Nh[1 + i] + JB[1 + i] * FBx - Mh[1 + i, 0] * thdd
            for j in range(n):
                A[i, j] = Mh[1 + i, 1 + j]
        if prm[AXIAL_] != 0.0:
            f0 = np.empty(n)
            f1 = np.empty(n)
            _geometric_forces(q, qd[0], FBx, prm, f0, f1)
            for i in range(n):
                rhs[i] -= f0[i] + f1[i] * thdd
        _solve_small(A, rhs, n)
        for i in range(n):
            out[1 + i] = rhs[i]
    torque = Nh[0] - JB[0] * FBx
    for j in range(k):
        torque += Mh[0, j] * out[j]
    return torque / prm[KT_]


@njit(cache=True, error_model="numpy")
def _reduced(q, qd, prm, a, b, kmod, cmod):
    """Allocating form of :func:`_reduced_terms`: ``(Mh, Nh, JB, x_B, xdot_B)`` at (q, qd), SI.

    ``q``, ``qd`` may be shorter than the model's n+1 only where the caller designs on fewer
    modes (the arrays a, b, kmod, cmod then have that many entries)."""
    n = a.shape[0]
    k = n + 1
    Mf = np.empty((n + 2, n + 2))
    Nf = np.empty(n + 2)
    Mh = np.empty((k, k))
    Nh = np.empty(k)
    JB = np.empty(k)
    _, _, xB, xdB = _reduced_terms(q, qd, prm, a, b, kmod, cmod, Mf, Nf, Mh, Nh, JB)
    return Mh, Nh, JB, xB, xdB


@njit(cache=True, error_model="numpy")
def _accel(q, qd, U, FBx, prm, a, b, kmod, cmod, out):
    """Accelerations qdd (SI) of eq. (17) at (q, qd) for current U (A) and x-force FBx (N)."""
    Mh, Nh, JB, _, _ = _reduced(q, qd, prm, a, b, kmod, cmod)
    _solve_accel(q, qd, U, FBx, prm, Mh, Nh, JB, out)


# ----------------------------------------------------------------------------------------
# the model
# ----------------------------------------------------------------------------------------
def _geometric_integrals(n: int, l: float) -> np.ndarray:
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


def _modal_integrals(n: int, l: float):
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
        omega_ref = float(omega_ref)
        if not (math.isfinite(omega_ref) and omega_ref > 0):
            raise ValueError(f"omega_ref = {omega_ref!r}: must be a finite number > 0 (rad/s)")
        self.omega_ref = omega_ref
        a, b = _modal_integrals(n, rig.rod_length)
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
        prm[KG_:] = _geometric_integrals(n, rig.rod_length).reshape(-1)
        self._prm = prm
        self._Mf = np.empty((n + 2, n + 2))
        self._Nf = np.empty(n + 2)

    # packed arrays for the compiled integrators --------------------------------------
    @property
    def kernel_args(self):
        """(prm, a, b, kmod, cmod): the arrays the compiled kernels take."""
        return self._prm, self._a, self._b, self._k, self._c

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
        _, _, _, _, dxB = _kinematics(q[0], 0.0, self._prm)
        out = np.zeros(self.n_q)
        out[0] = dxB
        return out

    # reduced dynamics (SI) -----------------------------------------------------------
    def _reduced(self, q, qd):
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        Mh = np.empty((self.n_q, self.n_q))
        Nh = np.empty(self.n_q)
        JB = np.empty(self.n_q)
        _reduced_terms(q, qd, self._prm, self._a, self._b, self._k, self._c, self._Mf, self._Nf, Mh, Nh, JB)
        return Mh, Nh, JB

    def M_hat(self, q) -> np.ndarray:
        """Reduced mass matrix Mhat(q) of eq. (5), SI (kg m^2, kg m, kg)."""
        return self._reduced(q, np.zeros(self.n_q))[0]

    def N_hat(self, q, qd) -> np.ndarray:
        """Reduced nonlinear vector Nhat(q, qdot) of eq. (5): velocity terms, stiffness,
        damping, friction and gravity (SI generalised forces)."""
        return self._reduced(q, qd)[1]

    def Q_hat(self, q=None) -> np.ndarray:
        """Input vector Qhat of eq. (5): generalised force per ampere, [K_t, 0, ..] (N m/A)."""
        out = np.zeros(self.n_q)
        out[0] = self.rig.torque_constant
        return out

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
        _accel(q, qd, U, float(F_Bx), self._prm, self._a, self._b, self._k, self._c, out)
        return out

    def accel_prescribed(self, q, qd, thetadd: float, F_Bx: float = 0.0):
        """Prescribed crank (inverse dynamics): ``(qdd, U)`` for crank acceleration ``thetadd``
        (rad/s^2) given; qdd[0] = thetadd, qdd[1:] from the g-rows of eq. (17) and U (A) the
        current the motor must supply (SI; the geometric stiffness is in when the rig's
        ``axial_stiffening`` is set)."""
        q = self._vec(q, "q")
        qd = self._vec(qd, "qd")
        Mh, Nh, JB = self._reduced(q, qd)
        out = np.empty(self.n_q)
        U = _solve_accel_prescribed(q, qd, float(thetadd), float(F_Bx), self._prm, Mh, Nh, JB, out)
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
        phi, phi_th, phid, xB, dxB = _kinematics(q[0], qd[0], self._prm)
        Qd = np.concatenate([[phid], qd])
        M = np.empty((n + 2, n + 2))
        N = np.empty(n + 2)
        _full_terms(phi, q, Qd, self._prm, self._a, self._b, self._k, self._c, M, N)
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
