"""The integrators' hot path: the right-hand side of a model without the axial stiffening, fused
into one pass, and the RK4 step on it (tau-unit state ``y = [q (k), q' (k), x_P, v_P, I]`` of
``sc_gym.physics.kernels``, which dispatches here when ``prm[AXIAL_] == 0``).

Written for numba's code generation: scalars, the model's arrays passed apart (not a
:class:`~sc_gym.physics.terms.KernelModel` tuple) and no calls but to ``math``.  Measured on this
project's machine (2026-12), a call in this path, even one in a branch not taken, or passing
tuples of arrays down it, cost about as much as the arithmetic: the fused form takes ~0.1 us a
right-hand side, the matrix form it replaces ~0.4 us.
"""

from __future__ import annotations

import math

from numba import njit

from sc_gym.physics.terms import BM_, GRAV_, J_, KT_, L_, MB_, MP_, OMEGA_, R_, RHOA_

__all__ = ["rhs_free", "rk4_free", "rk4_combination", "rk4_combine"]


def rk4_combination(h, k1, k2, k3, k4):
    """The classical RK4 step's increment ``h/6 (k1 + 2 k2 + 2 k3 + k4)`` from the four stage
    slopes: plain arithmetic, so it takes floats, NumPy arrays or CasADi expressions alike (the
    oracle's interval, ``sc_gym.oracle_model``; a controller's states, ``sc_gym.integrate_rk4``).
    Compiled code uses its inlined twin :func:`rk4_combine` on one component at a time.  Every
    RK4 of the project sums its slopes here, in this order (the regression data depend on it)."""
    return h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


#: :func:`rk4_combination` compiled and inlined into its callers (scalars; no call is left)
rk4_combine = njit(cache=True, inline="always", error_model="numpy")(rk4_combination)


@njit(cache=True, inline="always", error_model="numpy")
def rhs_free(y, U, side, active, K, mu, prm, a, b, kmod, cmod, dy):
    """dy/dtau of a model without the axial stiffening (``prm[AXIAL_] == 0``): the terms of
    :func:`sc_gym.physics.terms.reduced_terms` and the solve of :func:`sc_gym.physics.terms.solve_accel` fused into
    one pass (equal to them to rounding; tested).  Returns F (N).

    The modal block of Mhat is ``m_mod I`` (orthogonal modes, ``terms.full_terms``), so
    ``Mhat qdd = rhs`` is solved by the Schur complement of that block:
    ``thetadd = (rhs_0 - sum v_i rhs_i / m_mod) / (Mhat_00 - sum v_i^2 / m_mod)`` and
    ``gdd_i = (rhs_i - v_i thetadd) / m_mod``, ``v_i = Mhat_0i``; sin/cos phi from the constraint
    (no arcsine), sin/cos (theta + phi) by the angle sums.  This is the integrators' hot path, so
    it is written out in scalars with the model's arrays passed apart and no calls but to
    ``math``: under numba a call here, even one not taken, or a tuple of arrays, costs about as
    much as the arithmetic (see the module docstring).
    """
    n = a.shape[0]
    k = n + 1
    om = prm[OMEGA_]
    r = prm[R_]
    l = prm[L_]
    rA = prm[RHOA_]
    mB = prm[MB_]
    gr = prm[GRAV_]
    theta = y[0]
    thd = om * y[k]  # rad/s
    st = math.sin(theta)
    ct = math.cos(theta)
    # crank-rod kinematics (terms.kinematics_t)
    sphi = r * st / l
    cphi = math.sqrt(1.0 - sphi * sphi)
    phi_th = r * ct / (l * cphi)
    phid = phi_th * thd
    xB = r * ct + l * cphi
    dxB = -r * st - l * sphi * phi_th
    F = 0.0
    if active:
        xi = side * (xB - y[2 * k])
        if xi > 0.0:
            F = xi * (K + mu * side * (dxB * thd - om * y[2 * k + 1]))
            if F < 0.0:
                F = 0.0
    FBx = -side * F
    s = st * cphi + ct * sphi  # sin(theta + phi)
    c = ct * cphi - st * sphi  # cos(theta + phi)
    ag = 0.0
    agd = 0.0
    gg = 0.0
    ggd = 0.0
    for i in range(n):
        g = y[1 + i]
        gd = om * y[k + 1 + i]
        ag += a[i] * g
        agd += a[i] * gd
        gg += g * g
        ggd += g * gd
    mm = 0.5 * rA * l  # modal mass
    hl2 = 0.5 * l * l
    thd2 = thd * thd
    phid2 = phid * phid
    P = rA * (l * l * l / 3.0 + 0.5 * l * gg) + mB * l * l * sphi * sphi
    Rr = -rA * r * (s * ag + c * hl2) + mB * r * l * st * sphi
    Tt = prm[J_] + rA * l * r * r + mB * r * r * st * st
    R_base = -rA * r * (c * ag - s * hl2)
    N0 = mB * l * l * sphi * cphi * phid2 + phid * rA * l * ggd + (R_base + mB * r * l * ct * sphi) * thd2
    N1 = ((R_base + mB * r * l * st * cphi) * phid2 + mB * r * r * st * ct * thd2 - 2.0 * rA * r * s * phid * agd
          + prm[BM_] * thd)
    if gr != 0.0:
        N0 += gr * rA * (-hl2 * cphi - sphi * ag)
        N1 += gr * rA * l * r * ct
    phidd_c = -(r * st * thd2 - l * sphi * phid2) / (l * cphi)
    num = prm[KT_] * U + FBx * dxB - ((N1 + Rr * phidd_c) + phi_th * (N0 + P * phidd_c))
    den = Tt + 2.0 * phi_th * Rr + phi_th * phi_th * P
    for i in range(n):
        g = y[1 + i]
        v = rA * r * c * a[i] - phi_th * rA * b[i]
        rhs_i = -(-rA * r * s * a[i] * thd2 - 0.5 * rA * l * g * phid2 + kmod[i] * g + cmod[i] * om * y[k + 1 + i]
                  - rA * b[i] * phidd_c)
        if gr != 0.0:
            rhs_i -= gr * rA * cphi * a[i]
        dy[k + 1 + i] = rhs_i
        num -= v * rhs_i / mm
        den -= v * v / mm
    thdd = num / den  # rad/s^2
    w2 = om * om
    for i in range(n):
        v = rA * r * c * a[i] - phi_th * rA * b[i]
        dy[k + 1 + i] = (dy[k + 1 + i] - v * thdd) / mm / w2
    dy[k] = thdd / w2
    for i in range(k):
        dy[i] = y[k + i]
    dy[2 * k] = y[2 * k + 1]
    dy[2 * k + 1] = side * F / (prm[MP_] * w2)
    dy[2 * k + 2] = F / om
    return F


@njit(cache=True, inline="always", error_model="numpy")
def rk4_free(y, tau, h, U, side, active, K, mu, prm, a, b, kmod, cmod, yout, stages, kk, yt):
    """:func:`rk4_step` of a model without the axial stiffening on :func:`rhs_free` (the model's
    arrays passed apart; ``kk`` (4, ny) and ``yt`` (ny) work arrays)."""
    ny = y.shape[0]
    for st in range(4):  # one call site: numba inlines rhs_free once, not twice (compile time)
        c = 0.0 if st == 0 else (0.5 * h if st < 3 else h)
        for i in range(ny):
            yt[i] = y[i] + c * kk[st - 1, i] if st > 0 else y[i]
            stages[st, 1 + i] = yt[i]
        stages[st, 0] = tau + c
        rhs_free(yt, U, side, active, K, mu, prm, a, b, kmod, cmod, kk[st])
    for i in range(ny):
        yout[i] = y[i] + rk4_combine(h, kk[0, i], kk[1, i], kk[2, i], kk[3, i])
