"""The VSC(+stabilizer) law's compiled kernels (numba, ``cache=True``), public for the env core's
loop and the compiled laws of :mod:`baselines.compiled`: one call of the VSC(+stabilizer) law is a few
microseconds, because the env's step and the residual wrapper call it at every control instant
(and the reference integrator at every right-hand-side evaluation).

Everything is in tau units at the interface: ``q = [theta, g]``, ``dq = dq/dtau``; the nominal
model's SI terms are converted with ``omega_ref`` inside.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sc_gym.physics.fused_rhs import rhs_free
from sc_gym.physics.terms import AXIAL_, KT_, OMEGA_, effective_reduced, kinematics, reduced, solve_small

from .antiwindup import conditional_rate

# slots of the VSC parameter vector ``cp``
(
    CP_TASK,  # 0 position, 1 speed
    CP_ZETA,
    CP_OMEGA_N,
    CP_K,
    CP_EPS,
    CP_TARGET,  # theta* (rad) or theta'* (rad/tau)
    CP_TAU_SWITCH,  # tau_t of the stabilizer (inf: no stabilizer)
    CP_OMEGA_REF,  # rad/s
    CP_NQ,  # entries of q the nominal model uses (1 for a rigid design)
    CP_LIMIT,  # A (inf: none)
    CP_SHAPED,  # 1: the position command is shaped (state 4 holds the start angle)
    CP_A0,
    CP_A1,
    CP_A2,  # reference-model coefficients (A2 unused for speed)
    CP_THETA_EQ,  # theta* of the stabilizer's linearization
) = range(15)
N_CP = 15


@njit(cache=True, error_model="numpy")
def theta_terms(q, dq, nq, omega, km):
    """``(bq, cn)`` with ``theta'' = bq U - cn`` for the nominal model without contact (tau units):
    ``bq = A1 Qhat / omega^2`` (rad/tau^2 per A) and ``cn = A1 Nhat / omega^2`` (rad/tau^2), with
    ``A1`` the first row of ``Mhat^-1`` and Nhat at ``qdot = omega dq``.  Without the axial
    stiffening from two evaluations of the fused right-hand side (``sc_gym.physics.fused_rhs.rhs_free``, a
    fifth of the matrix form's time), with it from the matrix form."""
    prm, a, b, kmod, cmod = km
    if fused_theta_terms_apply(prm, omega):
        return fused_theta_terms(q, dq, nq, prm, a, b, kmod, cmod, np.empty(2 * nq + 3), np.empty(2 * nq + 3))
    qn = np.empty(nq)
    qdn = np.empty(nq)
    for i in range(nq):
        qn[i] = q[i]
        qdn[i] = omega * dq[i]
    x = np.zeros(nq)
    x[0] = 1.0
    if prm[AXIAL_] != 0.0 and nq > 1:  # the stiffened model: M is not symmetric, A1^T solves M^T x = e1
        Mh, Nh = effective_reduced(qn, qdn, km)
        solve_small(Mh.T.copy(), x, nq)
    else:
        Mh, Nh, JB, _, _ = reduced(qn, qdn, km)
        solve_small(Mh, x, nq)  # Mhat symmetric: x = A1^T
    a1n = 0.0
    for i in range(nq):
        a1n += x[i] * Nh[i]
    w2 = omega * omega
    return x[0] * prm[KT_] / w2, a1n / w2


@njit(cache=True, inline="always", error_model="numpy")
def fused_theta_terms_apply(prm, omega):
    """True when :func:`fused_theta_terms` gives :func:`theta_terms` for this design model."""
    return prm[AXIAL_] == 0.0 and omega == prm[OMEGA_]


@njit(cache=True, inline="always", error_model="numpy")
def fused_theta_terms(q, dq, nq, prm, a, b, kmod, cmod, y, dy):
    """:func:`theta_terms` of a model without the axial stiffening, from the fused right-hand side
    at U = 0 and 1 A (theta'' is affine in U): no calls and no allocation (``y``, ``dy``: work,
    at least 2 nq + 3), so the env core can run it in its loop over envs."""
    for i in range(2 * nq + 3):
        y[i] = 0.0
    for i in range(nq):
        y[i] = q[i]
        y[nq + i] = dq[i]
    rhs_free(y, 0.0, 1.0, False, 0.0, 0.0, prm, a, b, kmod, cmod, dy)
    cn = -dy[nq]
    rhs_free(y, 1.0, 1.0, False, 0.0, 0.0, prm, a, b, kmod, cmod, dy)
    return dy[nq] + cn, cn


@njit(cache=True, error_model="numpy")
def shaped_target(tau, start, target, shA, sht):
    out = start
    for i in range(shA.shape[0]):
        if tau >= sht[i]:
            out += shA[i] * (target - start)
    return out


@njit(cache=True, inline="always", error_model="numpy")
def vsc_signals(tau, xc, q, dq, cp):
    """Tracking error e, its derivative e', the reference acceleration and the sliding variable s
    (eq. 22-24 position, eq. 44 speed), tau units."""
    zeta = cp[CP_ZETA]
    wn = cp[CP_OMEGA_N]
    if cp[CP_TASK] == 0.0:
        e = q[0] - xc[0]
        de = dq[0] - xc[1]
        ref_acc = xc[2]
    else:
        e = xc[2]
        de = dq[0] - xc[0]
        ref_acc = xc[1]
    zs = xc[3]
    s = de + 2.0 * zeta * wn * e + wn * wn * zs
    return e, de, ref_acc, s


@njit(cache=True, error_model="numpy")
def vsc_current(tau, xc, q, dq, cp, L, gstar, km):
    """The VSC law (25)/(45) with sat(s/eps) (27), plus the stabilizer (28), (41), (43) for
    tau >= tau_t.  Returns the demanded current (A)."""
    bq, cn = theta_terms(q, dq, int(cp[CP_NQ]), cp[CP_OMEGA_REF], km)
    return vsc_law(tau, xc, q, dq, cp, L, gstar, bq, cn)


@njit(cache=True, inline="always", error_model="numpy")
def vsc_law(tau, xc, q, dq, cp, L, gstar, bq, cn):
    """:func:`vsc_current` given the model terms ``theta'' = bq U - cn`` (:func:`theta_terms`)."""
    zeta = cp[CP_ZETA]
    wn = cp[CP_OMEGA_N]
    k = cp[CP_K]
    eps = cp[CP_EPS]
    e, de, ref_acc, s = vsc_signals(tau, xc, q, dq, cp)
    W = 2.0 * zeta * wn * de + wn * wn * e - ref_acc - cn
    x = s / eps
    if x > 1.0:
        x = 1.0
    elif x < -1.0:
        x = -1.0
    u = -(W + k * x) / bq
    if tau >= cp[CP_TAU_SWITCH]:
        # X = (Delta e, s, Delta g, Delta g', z_s), Delta e = theta - theta*
        n = gstar.shape[0]
        sd = L[0] * (q[0] - cp[CP_THETA_EQ]) + L[1] * s
        for i in range(n):
            sd += L[2 + i] * (q[1 + i] - gstar[i]) + L[2 + n + i] * dq[1 + i]
        sd += L[2 + 2 * n] * xc[3]
        u += -sd / bq
    return u


@njit(cache=True, error_model="numpy")
def vsc_derivative(tau, xc, q, dq, u, cp, shA, sht):
    """d xc / d tau of the VSC states: reference model (46)/(47), the speed task's e (44) and
    z_s = int e dtau (24), with z_s frozen while the current is saturated and e would wind it up."""
    out = np.zeros(xc.shape[0])
    vsc_derivative_into(tau, xc, q, dq, u, cp, shA, sht, out)
    return out


@njit(cache=True, inline="always", error_model="numpy")
def vsc_derivative_into(tau, xc, q, dq, u, cp, shA, sht, out):
    """:func:`vsc_derivative` written into ``out`` (zeros where the VSC has no rate), no allocation."""
    for j in range(out.shape[0]):
        out[j] = 0.0
    a0 = cp[CP_A0]
    a1 = cp[CP_A1]
    if cp[CP_TASK] == 0.0:
        target = cp[CP_TARGET]
        if cp[CP_SHAPED] != 0.0:
            target = shaped_target(tau, xc[4], target, shA, sht)
        out[0] = xc[1]
        out[1] = xc[2]
        out[2] = -cp[CP_A2] * xc[2] - a1 * xc[1] - a0 * (xc[0] - target)
    else:
        out[0] = xc[1]
        out[1] = -a1 * xc[1] - a0 * (xc[0] - cp[CP_TARGET])
        out[2] = dq[0] - xc[0]
    out[3] = vsc_zs_rate(xc, q[0], u, cp)


@njit(cache=True, inline="always", error_model="numpy")
def vsc_zs_rate(xc, theta, u, cp):
    """d z_s / d tau (24): the tracking error e (theta - theta_rm for position, ``xc[2]`` for
    speed), frozen while the current ``u`` (A) is saturated and e would wind z_s up.  z_s enters
    U with a negative sign (U ~ -k s / (eps bq), bq > 0): its increment e pushes U by -e."""
    e = theta - xc[0] if cp[CP_TASK] == 0.0 else xc[2]
    return conditional_rate(e, u, -1.0, cp[CP_LIMIT])


@njit(cache=True, error_model="numpy")
def rigid_inverse_dynamics(theta, dtheta, ddtheta, omega, km):
    """Current (A) that drives a rigid-rod model (n_modes = 0 arrays) along theta(tau):
    ``K_t U = Mhat theta_dd + Nhat`` in SI."""
    prm, a, b, kmod, cmod = km
    q = np.empty(1)
    qd = np.empty(1)
    q[0] = theta
    qd[0] = omega * dtheta
    Mh, Nh, _, _, _ = reduced(q, qd, km)
    return (Mh[0, 0] * omega * omega * ddtheta + Nh[0]) / prm[KT_]


@njit(cache=True, error_model="numpy")
def impact_pulse(q, dq, x_P, v_P, side, restitution, m_P, dt, omega, km):
    """The current (A) that, held over a control step of ``dt`` (tau), gives the crank back the speed
    an impact of slider B on P takes, when the contact comes within that step; 0 otherwise.

    Rigid-body estimate at the step's start (tau units: ``dq`` rad/tau, ``v_P`` m/tau): B closes the
    gap ``-xi = side (x_P - x_B)`` (m) at ``xi' = side (x_B' - v_P)``; the mechanism's effective mass at
    B is ``m_e = 1 / (Mhat^-1[0, 0] (dx_B/dtheta)^2)`` (kg); the GMB exchange with restitution r takes
    ``dv_B = -(1 + r) m_P / (m_e + m_P) (v_B - v_P)``, i.e. ``dtheta' = dv_B / (dx_B/dtheta)``; the pulse
    is ``-dtheta' / (bq dt)`` with ``bq`` the input gain (rad/tau^2 per A, :func:`theta_terms`).
    ``x_P`` NaN (no P in the episode) gives 0: every comparison with the gap is false."""
    prm = km[0]
    nq = q.shape[0]
    _, _, _, xB, dxB = kinematics(q[0], omega * dq[0], prm)
    xi = side * (xB - x_P)
    vB = dxB * dq[0]
    xid = side * (vB - v_P)
    if not (xi < 0.0 and xid > 0.0 and -xi < xid * dt) or dxB == 0.0:
        return 0.0
    bq, _ = theta_terms(q, dq, nq, omega, km)
    a1 = bq * omega * omega / prm[KT_]
    m_e = 1.0 / (a1 * dxB * dxB)
    dvB = -(1.0 + restitution) * m_P / (m_e + m_P) * (vB - v_P)
    return -(dvB / dxB) / (bq * dt)
