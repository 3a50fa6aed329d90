"""The compiled terms of the reduced dynamics (paper eq. 1-6, 17; docs/model.md), SI units.

Pure functions of arrays (numba ``cache=True``): the kinematics of the crank-rod-slider, the full
and reduced mass matrices and force vectors, the rod's axial force and geometric stiffness, and
the solve for the accelerations.  :class:`sc_gym.physics.dynamics.SliderCrankModel` packs a rig into the
arrays these take (``model.kernel_args``, a :class:`KernelModel`) and documents the
equations; the integrators (``sc_gym.physics.kernels``), the validity figures and the compiled control
laws (``baselines``) call them.  Slots of ``prm`` are the constants ``R_ .. AXIAL_`` below.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class KernelModel(NamedTuple):
    """One plant model as the compiled kernels take it (``SliderCrankModel.kernel_args``).

    ``prm``: the packed constants (slots ``R_ .. AXIAL_`` below, then the geometric-stiffness
    integrals from ``KG_``); ``a``, ``b``: the modal integrals int psi_i dx and int x psi_i dx (m, m^2);
    ``kmod``, ``cmod``: the modal stiffnesses (N/m) and damping coefficients (N s/m), SI.
    """

    prm: np.ndarray
    a: np.ndarray
    b: np.ndarray
    kmod: np.ndarray
    cmod: np.ndarray


# indices into the packed parameter vector ``prm``
R_, L_, RHOA_, J_, MB_, KT_, BM_, GRAV_, OMEGA_, MP_, EI_, AXIAL_ = range(12)
N_PRM = 12
#: offset of the packed geometric-stiffness integrals D_0, D_1, D_2 (n x n each, row-major) that
#: follow the scalars in ``prm``: D_p[i, j] = int_0^l x^p psi_i' psi_j' dx (``sc_gym.physics.fidelity``)
KG_ = N_PRM


# ----------------------------------------------------------------------------------------
# compiled kernels (SI units)
# ----------------------------------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def solve_small(A, b, n):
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
def kinematics(theta, thetad, prm):
    """phi, phi_theta = dphi/dtheta, phidot, x_B, dx_B/dtheta (SI)."""
    return kinematics_t(math.sin(theta), math.cos(theta), thetad, prm)


@njit(cache=True, inline="always", error_model="numpy")
def kinematics_t(st, ct, thetad, prm):
    """:func:`kinematics` from st = sin(theta), ct = cos(theta)."""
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


@njit(cache=True, inline="always", error_model="numpy")
def kinematics_s(st, ct, thetad, prm):
    """sin phi, cos phi, phi_theta, phidot, x_B, dx_B/dtheta (SI) from st = sin(theta),
    ct = cos(theta): :func:`kinematics_t` without phi itself (no arcsine)."""
    r = prm[R_]
    l = prm[L_]
    sphi = r * st / l
    cphi = math.sqrt(1.0 - sphi * sphi)
    phi_th = r * ct / (l * cphi)
    return sphi, cphi, phi_th, phi_th * thetad, r * ct + l * cphi, -r * st - l * sphi * phi_th


@njit(cache=True, error_model="numpy")
def full_terms(phi, q, Qd, km, M, N):
    """Mass matrix M(Q) and vector N(Q, Qdot) of eq. (3), Q = [phi, theta, g].

    ``N`` holds the velocity (Coriolis/centrifugal) terms, the modal stiffness and damping, the
    crank friction and gravity; the input ``K_t U`` and the impact force are not in it.
    """
    prm, a, b, kmod, cmod = km
    theta = q[0]
    full_terms_t(phi, q, Qd, km, M, N, math.sin(theta), math.cos(theta), math.sin(phi),
                  math.cos(phi))


@njit(cache=True, inline="always", error_model="numpy")
def full_terms_t(phi, q, Qd, km, M, N, st, ct, sphi, cphi):
    """:func:`full_terms` from the sines and cosines of theta and phi (computed once by the caller)."""
    prm, a, b, kmod, cmod = km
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
def reduced_terms(q, qd, km, Mf, Nf, Mh, Nh, JB):
    """Mhat(q), Nhat(q, qdot) and J_B(q) of eq. (5) by co-ordinate partitioning (SI).

    ``Mf``, ``Nf`` are work arrays of size n+2; the results go into ``Mh`` ((n+1)^2), ``Nh`` and
    ``JB`` (n+1).  Returns (phi, phidot, x_B, xdot_B).
    """
    prm, a, b, kmod, cmod = km
    return reduced_terms_w(q, qd, km, Mf, Nf, Mh, Nh, JB, np.empty(a.shape[0] + 2))


@njit(cache=True, inline="always", error_model="numpy")
def reduced_terms_w(q, qd, km, Mf, Nf, Mh, Nh, JB, Qd):
    """:func:`reduced_terms` with the work array ``Qd`` (n+2) given (no allocation)."""
    prm, a, b, kmod, cmod = km
    n = a.shape[0]
    theta = q[0]
    thd = qd[0]
    st = math.sin(theta)
    ct = math.cos(theta)
    phi, phi_th, phid, xB, dxB = kinematics_t(st, ct, thd, prm)
    sp = math.sin(phi)
    cp = math.cos(phi)
    r = prm[R_]
    l = prm[L_]
    Qd[0] = phid
    Qd[1] = thd
    for i in range(n):
        Qd[2 + i] = qd[1 + i]
    full_terms_t(phi, q, Qd, km, Mf, Nf, st, ct, sp, cp)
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


@njit(cache=True, inline="always", error_model="numpy")
def axial_coeffs(theta, thd, FBx, prm):
    """Axial force of the rod from the rigid-body (g = 0) kinematics (SI; ``sc_gym.physics.fidelity``).

    ``N(x) = (c0 + c1 x + c2 x^2) + (d0 + d1 x) thetadd`` (tension > 0) at chord distance x from
    the crank pin A, for crank angle/speed (theta, thd), crank acceleration thetadd and the
    x-force ``FBx`` on slider B: Newton-Euler of the rigid rod (moment about A for the shear at
    B), of slider B along x, and of the rod part [x, l] along the chord.
    """
    st = math.sin(theta)
    ct = math.cos(theta)
    sphi, cphi, phi_th, phid, _, _ = kinematics_s(st, ct, thd, prm)
    return axial_coeffs_t(st, ct, sphi, cphi, phi_th, phid, thd, FBx, prm)


@njit(cache=True, inline="always", error_model="numpy")
def axial_coeffs_t(st, ct, sphi, cphi, phi_th, phid, thd, FBx, prm):
    """:func:`axial_coeffs` from sin/cos theta and the crank-rod kinematics (:func:`kinematics_s`)."""
    r = prm[R_]
    l = prm[L_]
    rA = prm[RHOA_]
    mB = prm[MB_]
    gr = prm[GRAV_]
    s = st * cphi + ct * sphi  # sin(theta + phi)
    c = ct * cphi - st * sphi  # cos(theta + phi)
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
def geometric_forces(q, thd, FBx, prm, f0, f1):
    """K_G[N_0] g into ``f0`` and K_G[N_1] g into ``f1`` (n each; SI), K_G[N]_ij = int N psi_i' psi_j'."""
    n = q.shape[0] - 1
    c0, c1, c2, d0, d1 = axial_coeffs(q[0], thd, FBx, prm)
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
def solve_accel(q, qd, U, FBx, prm, Mh, Nh, JB, out):
    """Accelerations qdd (SI) from the reduced terms: Mhat qdd = Qhat U + J_B^T F_Bx - Nhat.

    ``Mh``, ``Nh``, ``JB`` come from :func:`reduced_terms` at (q, qd) and are overwritten
    (``Mh`` by its factorisation).  ``U`` is the q-axis current (A), ``FBx`` the x-force on
    slider B (N).  With ``prm[AXIAL_]`` set the g-rows gain the geometric stiffness
    ``K_G[N] g`` of the rod's axial force N = N_0 + N_1 thetadd (``sc_gym.physics.fidelity``): K_G[N_0] g
    goes to the right-hand side, K_G[N_1] g into column theta of the matrix, one solve.
    """
    k = q.shape[0]
    for i in range(k):
        out[i] = -Nh[i] + JB[i] * FBx
    out[0] += prm[KT_] * U
    if prm[AXIAL_] != 0.0 and k > 1:
        f0 = np.empty(k - 1)
        f1 = np.empty(k - 1)
        geometric_forces(q, qd[0], FBx, prm, f0, f1)
        for i in range(k - 1):
            out[1 + i] -= f0[i]
            Mh[1 + i, 0] += f1[i]
    solve_small(Mh, out, k)


@njit(cache=True, error_model="numpy")
def solve_accel_prescribed(q, qd, thdd, FBx, prm, Mh, Nh, JB, out):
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
            geometric_forces(q, qd[0], FBx, prm, f0, f1)
            for i in range(n):
                rhs[i] -= f0[i] + f1[i] * thdd
        solve_small(A, rhs, n)
        for i in range(n):
            out[1 + i] = rhs[i]
    torque = Nh[0] - JB[0] * FBx
    for j in range(k):
        torque += Mh[0, j] * out[j]
    return torque / prm[KT_]


@njit(cache=True, error_model="numpy")
def reduced(q, qd, km):
    """Allocating form of :func:`reduced_terms`: ``(Mh, Nh, JB, x_B, xdot_B)`` at (q, qd), SI.

    ``q``, ``qd`` may be shorter than the model's n+1 only where the caller designs on fewer
    modes (the arrays a, b, kmod, cmod then have that many entries)."""
    prm, a, b, kmod, cmod = km
    n = a.shape[0]
    k = n + 1
    Mf = np.empty((n + 2, n + 2))
    Nf = np.empty(n + 2)
    Mh = np.empty((k, k))
    Nh = np.empty(k)
    JB = np.empty(k)
    _, _, xB, xdB = reduced_terms(q, qd, km, Mf, Nf, Mh, Nh, JB)
    return Mh, Nh, JB, xB, xdB


@njit(cache=True, error_model="numpy")
def effective_reduced(q, qd, km):
    """``(M, N)`` with ``M qdd + N = Qhat U`` the model's equations without contact (SI): Mhat,
    Nhat and, with ``prm[AXIAL_]`` set, the geometric stiffness of the rod's axial force as
    :func:`solve_accel` applies it (K_G[N_0] g in N, K_G[N_1] g in M's theta column; M is then
    not symmetric).  What a controller designs on.  Without the stiffening: Mhat, Nhat."""
    prm, a, b, kmod, cmod = km
    Mh, Nh, _, _, _ = reduced(q, qd, km)
    k = q.shape[0]
    if prm[AXIAL_] != 0.0 and k > 1:
        f0 = np.empty(k - 1)
        f1 = np.empty(k - 1)
        geometric_forces(q, qd[0], 0.0, prm, f0, f1)
        for i in range(k - 1):
            Nh[1 + i] += f0[i]
            Mh[1 + i, 0] += f1[i]
    return Mh, Nh


@njit(cache=True, error_model="numpy")
def accel(q, qd, U, FBx, km, out):
    """Accelerations qdd (SI) of eq. (17) at (q, qd) for current U (A) and x-force FBx (N)."""
    prm, a, b, kmod, cmod = km
    Mh, Nh, JB, _, _ = reduced(q, qd, km)
    solve_accel(q, qd, U, FBx, prm, Mh, Nh, JB, out)
