"""The validity figures of docs/fidelity.md in compiled form: the largest compressive axial force of the
rod over P_cr at a state (and, for a prescribed crank, the current the motor must supply), per
sample of a run (``simulate``) or per env step (the env core)."""

from __future__ import annotations

import math

from numba import njit

from sc_gym.physics.contact import contact_force
from sc_gym.physics.kernels import workspace
from sc_gym.physics.fused_rhs import rhs_free
from sc_gym.physics.terms import (
    AXIAL_,
    EI_,
    L_,
    OMEGA_,
    KernelModel,
    axial_coeffs,
    reduced_terms,
    solve_accel,
    solve_accel_prescribed,
)

__all__ = ["axial_ratio", "axial_ratio_w", "axial_ratio_state", "sample_figures"]


@njit(cache=True, error_model="numpy")
def _axial_figures(q, qd, U, FBx, thdd_given, prescribed, km, Mf, Nf, Mh, Nh, JB, qdd):
    """(largest compressive axial force / P_cr, current the motor supplies) at one state (SI qd).

    The axial force is N(x) = N_0 + N_1 theta_tt of the rigid-body kinematics (SI,
    ``dynamics._axial_coeffs``) with theta_tt from the acceleration solve (current ``U``, x-force
    ``FBx`` on B) or, for a prescribed crank, ``thdd_given`` (then the current is the one it takes;
    else U); N is concave in x, so its minimum over the rod is at an end.
    """
    prm, a, b, kmod, cmod = km
    l = prm[L_]
    Pcr = math.pi * math.pi * prm[EI_] / (l * l)
    reduced_terms(q, qd, km, Mf, Nf, Mh, Nh, JB)
    u = U
    if prescribed:
        thdd = thdd_given
        u = solve_accel_prescribed(q, qd, thdd, FBx, prm, Mh, Nh, JB, qdd)
    else:
        solve_accel(q, qd, U, FBx, prm, Mh, Nh, JB, qdd)
        thdd = qdd[0]
    c0, c1, c2, d0, d1 = axial_coeffs(q[0], qd[0], FBx, prm)
    N0 = c0 + d0 * thdd
    Nl = c0 + c1 * l + c2 * l * l + (d0 + d1 * l) * thdd
    Nmin = N0 if N0 < Nl else Nl
    return (-Nmin / Pcr if Nmin < 0.0 else 0.0), u


@njit(cache=True, error_model="numpy")
def axial_ratio(y, U, F, side, km):
    """Largest compressive axial force over P_cr at the tau-unit state y with current U (A) and
    contact force F (N) (the validity figure of docs/fidelity.md)."""
    prm, a, b, kmod, cmod = km
    return axial_ratio_w(y, U, F, side, km, workspace(a.shape[0]))


@njit(cache=True, error_model="numpy")
def axial_ratio_w(y, U, F, side, km, w):
    """:func:`axial_ratio` with the work arrays ``w`` given: no allocation."""
    prm, a, b, kmod, cmod = km
    k = a.shape[0] + 1
    om = prm[OMEGA_]

    qd = w.qd
    for i in range(k):
        qd[i] = om * y[k + i]
    ratio, _ = _axial_figures(y[:k], qd, U, -side * F, 0.0, False, km, w.Mf, w.Nf, w.Mh, w.Nh, w.JB,
                              w.qdd)
    return ratio


@njit(cache=True, inline="always", error_model="numpy")
def axial_ratio_state(y, U, side, active, K, mu, prm, a, b, kmod, cmod, dy):
    """:func:`axial_ratio` at the tau-unit state y with current U (A) and the CFM contact
    (``active``, K, mu) as the integrator sees it; the env's per-step validity figure.  The
    model's arrays are passed apart and ``dy`` (ny) is work: each array passed to a function
    with branches costs a reference count here.  Without the axial stiffening theta_tt comes from
    the fused right-hand side (``fused_rhs.rhs_free``; the matrix form costs about 4x as much),
    with it from :func:`axial_ratio_w`."""
    k = a.shape[0] + 1
    ratio = 0.0
    if prm[AXIAL_] != 0.0:
        F = contact_force(y, side, K, mu, prm, k) if active else 0.0
        ratio = axial_ratio(y, U, F, side, KernelModel(prm, a, b, kmod, cmod))
    else:
        om = prm[OMEGA_]
        l = prm[L_]
        F = rhs_free(y, U, side, active, K, mu, prm, a, b, kmod, cmod, dy)
        thdd = dy[k] * om * om
        c0, c1, c2, d0, d1 = axial_coeffs(y[0], om * y[k], -side * F, prm)
        N0 = c0 + d0 * thdd
        Nl = c0 + c1 * l + c2 * l * l + (d0 + d1 * l) * thdd
        Nmin = N0 if N0 < Nl else Nl
        if Nmin < 0.0:
            ratio = -Nmin / (math.pi * math.pi * prm[EI_] / (l * l))
    return ratio  # one exit: numba inlines only such functions


@njit(cache=True, error_model="numpy")
def sample_figures(Y, U, F, thpp, prescribed, side, km, u_req, ratio):
    """Per grid sample: the largest compressive axial force over P_cr (into ``ratio``) and, for a
    prescribed crank (``prescribed``; theta'' per sample in ``thpp``, tau units), the current the
    motor must supply (into ``u_req``); see :func:`_axial_figures`."""
    prm, a, b, kmod, cmod = km
    k = a.shape[0] + 1
    om = prm[OMEGA_]
    w = workspace(a.shape[0])
    qd = w.qd
    for s in range(Y.shape[0]):
        q = Y[s, :k]
        for i in range(k):
            qd[i] = om * Y[s, k + i]
        ratio[s], u = _axial_figures(q, qd, U[s], -side * F[s], thpp[s] * om * om, prescribed, km,
                                     w.Mf, w.Nf, w.Mh, w.Nh, w.JB, w.qdd)
        if prescribed:
            u_req[s] = u
