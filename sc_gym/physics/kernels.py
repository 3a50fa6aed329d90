"""Compiled right-hand side and the fixed-step RK4 integrator with impact handling.

State vector in tau units (``ny = 2k + 3``, ``k = n_modes + 1``)::

    y = [q (k), q' (k), x_P, v_P, I]

with ``q' = dq/dtau``, ``v_P = dx_P/dtau`` (m/tau) and ``I = int F dt`` (N s), the contact impulse
accumulator.  Everything is a pure function of arrays (numba, ``cache=True``); the contact
state lives in a small array ``cs`` owned by the caller:

    cs = [active, K, mu, m_i, tau_start, I_start, xi_dot_in, h_contact]

Impact model codes: 0 none, 1 GMB, 2 CFM, 3 CFM+EMC.

Prescribed crank motion (``simulate(..., theta_profile=f)``): the integrator takes an optional
table ``prof`` (rows ``[tau_j, theta, theta', theta'']`` on a uniform node grid, sampled from f in
Python once per run).  Between nodes theta is the quintic Hermite interpolant of the node values
and derivatives (exact at the nodes; the nodes are the RK4 stage times of the regular sub-steps),
so every stage, the contact root-finding and the refined contact sub-steps see theta, theta',
theta'' consistently without a Python call.  ``theta`` and ``theta'`` in the state are set from the
profile at every stage and step end; the g-rows give g'' (``solve_accel_prescribed``).  Without
``prof`` (``None``, the default) numba prunes the branch at compile time: the free path is
unchanged.

Array copies on the env's path are written element by element: one array-to-array slice
assignment (``y[:] = y1``) makes numba compile its shape-mismatch error message, about 37
functions (string formatting, ``repr``) that add seconds to a cold first step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from sc_gym.physics.contact import cfm_force, closing_speed, contact_force, gap  # noqa: F401 - re-exported (kern.closing_speed)
from sc_gym.physics.profile import profile_eval
from sc_gym.physics.fused_rhs import rhs_free, rk4_combine, rk4_free
from sc_gym.physics.terms import (
    AXIAL_,
    J_,
    KT_,
    MP_,
    OMEGA_,
    KernelModel,
    kinematics,
    reduced_terms,
    reduced_terms_w,
    solve_accel,
    solve_accel_prescribed,
    solve_small,
)

# contact-state slots
CS_ACTIVE, CS_K, CS_MU, CS_MI, CS_TAU0, CS_I0, CS_XID_IN, CS_H = range(8)
N_CS = 8
# event record columns
EV_CODE, EV_TAU0, EV_TAU1, EV_IMP, EV_XID_IN, EV_XID_OUT, EV_K, EV_MU, EV_MI = range(9)
N_EV = 9
# slots of the per-interval counters ``counts``
CT_REC, CT_TRACE, CT_EVENTS, CT_STATUS, CT_JUMPS = range(5)
N_CT = 5
# status codes
OK, ERR_STAGE_BUFFER, ERR_TRACE_BUFFER, ERR_EVENT_BUFFER, ERR_ZENO, ERR_NONFINITE = range(6)

#: sub-steps per contact half-period pi sqrt(m*/K) (docs/simulation.md asks for >= 50)
STEPS_PER_HALF_PERIOD = 64.0
#: sub-step refinement for fast crank motion, so that the accuracy contract holds through the
#: violent stabilizer switch of the paper-timing runs (hundreds of amperes): the crank may turn at
#: most MAX_DTHETA_PER_STEP (rad) per sub-step through its speed, and at most MAX_DDTHETA_PER_STEP
#: (rad) through the motor's acceleration bound K_t |U| / J (tau units)
MAX_DTHETA_PER_STEP = 0.01
MAX_DDTHETA_PER_STEP = 2.5e-4


class Work(NamedTuple):
    """Work arrays of the right-hand side and the RK4 step (one set per integrating thread)."""

    Mf: np.ndarray
    Nf: np.ndarray
    Mh: np.ndarray
    Nh: np.ndarray
    JB: np.ndarray
    qdd: np.ndarray
    qd: np.ndarray
    Qd: np.ndarray
    kk: np.ndarray  # (4, ny): the RK4 stage slopes
    yt: np.ndarray


@njit(cache=True, error_model="numpy")
def workspace(n):
    """A :class:`Work` for a model with n modes."""
    k = n + 1
    ny = 2 * k + 3
    return Work(np.empty((n + 2, n + 2)), np.empty(n + 2), np.empty((k, k)), np.empty(k), np.empty(k), np.empty(k),
                np.empty(k), np.empty(n + 2), np.empty((4, ny)), np.empty(ny))


@njit(cache=True, error_model="numpy")
def rhs(y, U, side, active, K, mu, km, dy):
    """dy/dtau for current U (A); a CFM contact force acts when ``active``. Returns F (N)."""
    prm, a, b, kmod, cmod = km
    return rhs_w(y, U, side, active, K, mu, km, dy, workspace(a.shape[0]))


@njit(cache=True, error_model="numpy")
def rhs_w(y, U, side, active, K, mu, km, dy, w):
    """:func:`rhs` with the work arrays ``w`` (:func:`workspace`) given: no allocation.  Without the
    axial stiffening the fused one-pass form :func:`rhs_free`, with it the matrix form
    (:func:`sc_gym.physics.terms.reduced_terms_w` and :func:`sc_gym.physics.terms.solve_accel`)."""
    prm, a, b, kmod, cmod = km
    if prm[AXIAL_] == 0.0:
        return rhs_free(y, U, side, active, K, mu, prm, a, b, kmod, cmod, dy)
    n = a.shape[0]
    k = n + 1
    om = prm[OMEGA_]
    qd = w.qd
    for i in range(k):
        qd[i] = om * y[k + i]
    phi, phid, xB, xdB = reduced_terms_w(y[:k], qd, km, w.Mf, w.Nf, w.Mh, w.Nh, w.JB, w.Qd)
    F = cfm_force(xB, xdB, y[2 * k], om * y[2 * k + 1], side, K, mu) if active else 0.0
    qdd = w.qdd
    solve_accel(y[:k], qd, U, -side * F, prm, w.Mh, w.Nh, w.JB, qdd)
    w2 = om * om
    for i in range(k):
        dy[i] = y[k + i]
        dy[k + i] = qdd[i] / w2
    dy[2 * k] = y[2 * k + 1]
    dy[2 * k + 1] = side * F / (prm[MP_] * w2)
    dy[2 * k + 2] = F / om
    return F


@njit(cache=True, error_model="numpy")
def rhs_given(y, th, thp, thpp, side, active, K, mu, km, dy):
    """dy/dtau with the crank prescribed: theta = th, theta' = thp, theta'' = thpp (tau units)
    replace the state's; g'' from the g-rows, dy[0] = thp, dy[k] = thpp.  Returns (F (N), U (A)),
    U the current the motor must supply."""
    prm, a, b, kmod, cmod = km
    n = a.shape[0]
    k = n + 1
    w = prm[OMEGA_]
    q = np.empty(k)
    qd = np.empty(k)
    q[0] = th
    qd[0] = w * thp
    for i in range(1, k):
        q[i] = y[i]
        qd[i] = w * y[k + i]
    Mf = np.empty((n + 2, n + 2))
    Nf = np.empty(n + 2)
    Mh = np.empty((k, k))
    Nh = np.empty(k)
    JB = np.empty(k)
    qdd = np.empty(k)
    phi, phid, xB, xdB = reduced_terms(q, qd, km, Mf, Nf, Mh, Nh, JB)
    F = cfm_force(xB, xdB, y[2 * k], w * y[2 * k + 1], side, K, mu) if active else 0.0
    w2 = w * w
    U = solve_accel_prescribed(q, qd, thpp * w2, -side * F, prm, Mh, Nh, JB, qdd)
    dy[0] = thp
    dy[k] = thpp
    for i in range(1, k):
        dy[i] = y[k + i]
        dy[k + i] = qdd[i] / w2
    dy[2 * k] = y[2 * k + 1]
    dy[2 * k + 1] = side * F / (prm[MP_] * w2)
    dy[2 * k + 2] = F / w
    return F, U


@njit(cache=True, error_model="numpy")
def rk4_step(y, tau, h, U, side, active, K, mu, km, yout, stages):
    """One classical RK4 step of length h (tau); the 4 stage states go to ``stages`` rows
    (column 0 the stage time)."""
    prm, a, b, kmod, cmod = km
    rk4_step_w(y, tau, h, U, side, active, K, mu, km, yout, stages, workspace(a.shape[0]))


@njit(cache=True, error_model="numpy")
def rk4_step_w(y, tau, h, U, side, active, K, mu, km, yout, stages, w):
    """:func:`rk4_step` with the work arrays ``w`` given: no allocation."""
    prm, a, b, kmod, cmod = km
    if prm[AXIAL_] == 0.0:
        rk4_free(y, tau, h, U, side, active, K, mu, prm, a, b, kmod, cmod, yout, stages, w.kk, w.yt)
        return
    ny = y.shape[0]
    kk = w.kk
    yt = w.yt
    stages[0, 0] = tau
    for i in range(ny):  # element by element (module docstring)
        stages[0, 1 + i] = y[i]
    rhs_w(y, U, side, active, K, mu, km, kk[0], w)
    for st in range(1, 4):
        c = 0.5 * h if st < 3 else h
        for i in range(ny):
            yt[i] = y[i] + c * kk[st - 1, i]
            stages[st, 1 + i] = yt[i]
        stages[st, 0] = tau + c
        rhs_w(yt, U, side, active, K, mu, km, kk[st], w)
    for i in range(ny):
        yout[i] = y[i] + rk4_combine(h, kk[0, i], kk[1, i], kk[2, i], kk[3, i])


@njit(cache=True, error_model="numpy")
def _rk4_stage_profile(y, t, side, active, K, mu, km, dy, prof):
    """Right-hand side with the crank on the profile at t; y's theta, theta' are set to it."""
    prm, a, b, kmod, cmod = km
    k = a.shape[0] + 1
    th, thp, thpp = profile_eval(prof, t)
    y[0] = th
    y[k] = thp
    rhs_given(y, th, thp, thpp, side, active, K, mu, km, dy)


@njit(cache=True, error_model="numpy")
def rk4_step_profile(y, tau, h, side, active, K, mu, km, yout, stages, prof):
    """:func:`rk4_step` with the crank on the profile table: each stage's theta, theta' are the
    profile's at the stage time (so the g-rows see the prescribed motion), and so are yout's."""
    prm, a, b, kmod, cmod = km
    ny = y.shape[0]
    k = a.shape[0] + 1
    k1 = np.empty(ny)
    k2 = np.empty(ny)
    k3 = np.empty(ny)
    k4 = np.empty(ny)
    yt = np.empty(ny)
    y0 = y.copy()
    _rk4_stage_profile(y0, tau, side, active, K, mu, km, k1, prof)
    stages[0, 0] = tau
    stages[0, 1:] = y0
    for i in range(ny):
        yt[i] = y0[i] + 0.5 * h * k1[i]
    _rk4_stage_profile(yt, tau + 0.5 * h, side, active, K, mu, km, k2, prof)
    stages[1, 0] = tau + 0.5 * h
    stages[1, 1:] = yt
    for i in range(ny):
        yt[i] = y0[i] + 0.5 * h * k2[i]
    _rk4_stage_profile(yt, tau + 0.5 * h, side, active, K, mu, km, k3, prof)
    stages[2, 0] = tau + 0.5 * h
    stages[2, 1:] = yt
    for i in range(ny):
        yt[i] = y0[i] + h * k3[i]
    _rk4_stage_profile(yt, tau + h, side, active, K, mu, km, k4, prof)
    stages[3, 0] = tau + h
    stages[3, 1:] = yt
    for i in range(ny):
        yout[i] = y0[i] + rk4_combine(h, k1[i], k2[i], k3[i], k4[i])
    th, thp, thpp = profile_eval(prof, tau + h)
    yout[0] = th
    yout[k] = thp


@njit(cache=True, error_model="numpy")
def _step(y, tau, h, U, side, active, K, mu, km, yout, stages, prof, w):
    """rk4_step, or rk4_step_profile when a profile table is given (chosen at compile time)."""
    prm, a, b, kmod, cmod = km
    if prof is None:
        rk4_step_w(y, tau, h, U, side, active, K, mu, km, yout, stages, w)
    else:
        rk4_step_profile(y, tau, h, side, active, K, mu, km, yout, stages, prof)


@njit(cache=True, error_model="numpy")
def _locate(y, tau, h, U, side, active, K, mu, km, k, ytmp, stg, prof, w):
    """Step lengths (lo, hi) in [0, h] that bracket the gap's crossing of 0 (Illinois regula falsi
    on the RK4 step length) to 1e-13: ``lo`` is on the non-penetrating side (xi <= 0) of an onset,
    ``hi`` on the non-penetrating side of a contact's end.

    Every caller passes ``active`` as a run-time bool: a literal True or False (as in
    ``_locate(..., False, ...)``) makes numba compile one more specialization of the stepping chain
    below it (``_step``, ``rk4_step_w``, ``rhs_w``), about a fifth of the env core's cold compile."""
    prm, a, b, kmod, cmod = km
    lo = 0.0
    hi = h
    g_lo = gap(y, side, prm, k)
    _step(y, tau, h, U, side, active, K, mu, km, ytmp, stg, prof, w)
    g_hi = gap(ytmp, side, prm, k)
    # orientation: f(lo) <= 0 side is "outside" for upward, f(hi) <= 0 for downward
    side_lo = 0
    for it in range(200):
        if hi - lo <= 1e-13 * max(1.0, abs(tau)):
            break
        if g_hi != g_lo:
            m = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        else:
            m = 0.5 * (lo + hi)
        if not (lo < m < hi):
            m = 0.5 * (lo + hi)
        _step(y, tau, m, U, side, active, K, mu, km, ytmp, stg, prof, w)
        g_m = gap(ytmp, side, prm, k)
        if (g_m > 0.0) == (g_hi > 0.0):
            hi = m
            g_hi = g_m
            if side_lo == -1:
                g_lo *= 0.5
            side_lo = -1
        else:
            lo = m
            g_lo = g_m
            if side_lo == 1:
                g_hi *= 0.5
            side_lo = 1
    return lo, hi


@njit(cache=True, error_model="numpy")
def record_stages(stages, h, rec, nrec, cap):
    """Append the 4 stage rows [tau, h, y] of an accepted step to ``rec``; -1 when it is full."""
    if nrec + 4 > cap:
        return -1
    for s in range(4):
        rec[nrec + s, 0] = stages[s, 0]
        rec[nrec + s, 1] = h
        for j in range(stages.shape[1] - 1):  # element by element (module docstring)
            rec[nrec + s, 2 + j] = stages[s, 1 + j]
    return nrec + 4


@njit(cache=True, inline="always", error_model="numpy")
def motor_substep(U, h_free, prm, max_ddtheta):
    """Largest sub-step (tau) for which the motor's acceleration bound K_t |U| / J turns the crank by
    at most ``max_ddtheta`` rad in one sub-step (``h_free`` when that bound allows it)."""
    w = prm[OMEGA_]
    acc_U = abs(U) * prm[KT_] / (prm[J_] * w * w)  # rad/tau^2, bound of the motor's acceleration
    h = h_free
    if 0.5 * acc_U * h_free * h_free > max_ddtheta:
        h = math.sqrt(2.0 * max_ddtheta / acc_U)
    return h


@njit(cache=True, error_model="numpy")
def _push_trace(trace, counts, tau, F):
    """Append a (tau, F) contact sample; False (and the status set) when the buffer is full."""
    nt = counts[CT_TRACE]
    if nt >= trace.shape[0]:
        counts[CT_STATUS] = ERR_TRACE_BUFFER
        return False
    trace[nt, 0] = tau
    trace[nt, 1] = F
    counts[CT_TRACE] = nt + 1
    return True


@njit(cache=True, error_model="numpy")
def _gmb_jump(y, tau, xid, side, r_e, prm, Mh, JB, k, prescribed, events, ne):
    """Apply the GMB impulse H = (1 + r_e) xid / (1/m_eff + 1/m_P) to y (tau units) and record it."""
    w = prm[OMEGA_]
    m_P = prm[MP_]
    from_solve = JB.copy()
    if not prescribed:
        solve_small(Mh.copy(), from_solve, k)  # Mhat^-1 J_B^T
    else:
        from_solve[:] = 0.0  # prescribed crank: no velocity jump, 1/m_eff = 0
    jmj = 0.0
    for i in range(k):
        jmj += JB[i] * from_solve[i]
    H = (1.0 + r_e) * xid / (jmj + 1.0 / m_P)
    for i in range(k):
        y[k + i] -= side * from_solve[i] * H / w
    y[2 * k + 1] += side * H / (m_P * w)
    y[2 * k + 2] += H
    xdB2 = 0.0
    for i in range(k):
        xdB2 += JB[i] * w * y[k + i]
    events[ne, EV_CODE] = 1.0
    events[ne, EV_TAU0] = tau
    events[ne, EV_TAU1] = tau
    events[ne, EV_IMP] = H
    events[ne, EV_XID_IN] = xid
    events[ne, EV_XID_OUT] = side * (xdB2 - w * y[2 * k + 1])
    events[ne, EV_K] = np.nan
    events[ne, EV_MU] = np.nan
    events[ne, EV_MI] = 1.0 / jmj if jmj != 0.0 else np.inf


@njit(cache=True, error_model="numpy")
def _cfm_start(y, tau, xid, xdB, qd, model, c_ratio, xi_m, m_B, prm, Mh, JB, k, prescribed, cs):
    """Open a CFM contact in ``cs``: K from m* (m_i = m_B, or the EMC mass of eq. 19), mu from the
    damping law, and the refined sub-step (64 per contact half-period)."""
    w = prm[OMEGA_]
    m_P = prm[MP_]
    if model == 3:
        two_T = 0.0
        for i in range(k):
            for j in range(k):
                two_T += qd[i] * Mh[i, j] * qd[j]
        m_i = two_T / (xdB * xdB)
    else:
        m_i = m_B
    m_star = m_i * m_P / (m_i + m_P)
    Kc = m_star * (xid / xi_m) ** 2
    # the mechanism's own effective mass at B bounds the contact period too
    if not prescribed:
        sol = JB.copy()
        solve_small(Mh.copy(), sol, k)
        jmj = 0.0
        for i in range(k):
            jmj += JB[i] * sol[i]
        m_eff = 1.0 / jmj
        m_eff_star = m_eff * m_P / (m_eff + m_P)
    else:
        m_eff_star = m_P  # prescribed crank: m_eff = infinity
    m_min = min(m_star, m_eff_star)
    half = math.pi * math.sqrt(m_min / Kc) * w
    cs[CS_ACTIVE] = 1.0
    cs[CS_K] = Kc
    cs[CS_MU] = c_ratio * Kc / xid
    cs[CS_MI] = m_i
    cs[CS_TAU0] = tau
    cs[CS_I0] = y[2 * k + 2]
    cs[CS_XID_IN] = xid
    cs[CS_H] = half / STEPS_PER_HALF_PERIOD


@njit(cache=True, error_model="numpy")
def _contact_onset(y, tau, h, U, model, side, r_e, c_ratio, xi_m, m_B, cs, km,
                   trace, events, counts, y1, ytmp, stg, prof, w):
    """The gap opens into penetration inside the trial step of length h: locate the onset, step
    there (``stg`` holds that step's stages), then apply the GMB jump or open the CFM contact.
    Returns the accepted step length."""
    prm, a, b, kmod, cmod = km
    n = a.shape[0]
    k = n + 1
    om = prm[OMEGA_]
    active = cs[CS_ACTIVE] != 0.0  # False (no contact yet), as a run-time bool: see _locate
    hs, _ = _locate(y, tau, h, U, side, active, 0.0, 0.0, km, k, ytmp, stg, prof, w)
    _step(y, tau, hs, U, side, active, 0.0, 0.0, km, y1, stg, prof, w)
    for j in range(y.shape[0]):  # element by element (module docstring)
        y[j] = y1[j]
    t = tau + hs
    qd = w.qd  # the step is done: its work arrays are free
    for i in range(k):
        qd[i] = om * y[k + i]
    Mh = w.Mh
    JB = w.JB
    # the called (not inlined) form: once an impact, and one inlined copy fewer to compile cold
    reduced_terms(y[:k], qd, km, w.Mf, w.Nf, Mh, w.Nh, JB)
    xdB = 0.0
    for i in range(k):
        xdB += JB[i] * qd[i]
    xid = side * (xdB - om * y[2 * k + 1])
    counts[CT_JUMPS] += 1
    if counts[CT_JUMPS] > 10000:
        counts[CT_STATUS] = ERR_ZENO
        return hs
    if xid <= 0.0:
        return hs  # grazing touch with no closing speed: nothing to resolve
    ne = counts[CT_EVENTS]
    if ne >= events.shape[0]:
        counts[CT_STATUS] = ERR_EVENT_BUFFER
        return hs
    if model == 1:
        _gmb_jump(y, t, xid, side, r_e, prm, Mh, JB, k, prof is not None, events, ne)
        counts[CT_EVENTS] = ne + 1
    else:
        _cfm_start(y, t, xid, xdB, qd, model, c_ratio, xi_m, m_B, prm, Mh, JB, k, prof is not None, cs)
        _push_trace(trace, counts, t, 0.0)
    return hs


@njit(cache=True, error_model="numpy")
def _contact_end(y, tau, h, U, model, side, cs, km, trace, events, counts, y1, ytmp, stg,
                 prof, w):
    """The CFM contact ends inside the trial step of length h: locate the end, step there (``stg``
    holds its stages), record the finished event.  Returns the accepted step length."""
    prm, a, b, kmod, cmod = km
    k = a.shape[0] + 1
    om = prm[OMEGA_]
    K = cs[CS_K]
    mu = cs[CS_MU]
    active = cs[CS_ACTIVE] != 0.0  # True (the contact lasts), as a run-time bool: see _locate
    _, hs = _locate(y, tau, h, U, side, active, K, mu, km, k, ytmp, stg, prof, w)
    _step(y, tau, hs, U, side, active, K, mu, km, y1, stg, prof, w)
    for j in range(y.shape[0]):
        y[j] = y1[j]
    t = tau + hs
    ne = counts[CT_EVENTS]
    if ne >= events.shape[0]:
        counts[CT_STATUS] = ERR_EVENT_BUFFER
        return hs
    _, _, _, xB, dxB = kinematics(y[0], om * y[k], prm)
    events[ne, EV_CODE] = float(model)
    events[ne, EV_TAU0] = cs[CS_TAU0]
    events[ne, EV_TAU1] = t
    events[ne, EV_IMP] = y[2 * k + 2] - cs[CS_I0]
    events[ne, EV_XID_IN] = cs[CS_XID_IN]
    events[ne, EV_XID_OUT] = side * (dxB * om * y[k] - om * y[2 * k + 1])
    events[ne, EV_K] = K
    events[ne, EV_MU] = mu
    events[ne, EV_MI] = cs[CS_MI]
    counts[CT_EVENTS] = ne + 1
    cs[CS_ACTIVE] = 0.0
    _push_trace(trace, counts, t, 0.0)
    return hs


@njit(cache=True, error_model="numpy")
def advance_step(y, tau, tau1, U, h_free, h_U, max_dtheta, model, side, r_e, c_ratio, xi_m, m_B, cs,
                 km, trace, events, counts, y1, ytmp, stg, w, prof=None):
    """One accepted RK4 sub-step from tau toward tau1 with constant current U (zero-order hold).

    The trial step is ``min(h_free, h_U, tau1 - tau)``, shortened for a fast crank (at most
    ``max_dtheta`` rad per sub-step) and to the contact's refined sub-step while a CFM contact
    lasts.  A contact onset inside it (:func:`_contact_onset`) or a contact end
    (:func:`_contact_end`) shortens it to the located instant; otherwise the whole step is
    accepted.  ``y`` and ``cs`` are advanced in place, ``stg`` holds the accepted step's four stage
    states (column 0 the stage time: a caller integrating states of its own along the plant uses
    them), ``trace``/``events`` receive contact samples and finished impacts, and
    ``counts[CT_STATUS]`` an error code (``OK`` = 0).  Returns the accepted step length (tau).
    """
    prm, a, b, kmod, cmod = km
    k = a.shape[0] + 1
    h = min(h_free, h_U, tau1 - tau)
    spin = abs(y[k])
    if spin * h > max_dtheta:
        h = max_dtheta / spin
    active = cs[CS_ACTIVE] != 0.0
    if active:
        h = min(h, cs[CS_H])
    K = cs[CS_K]
    mu = cs[CS_MU]
    _step(y, tau, h, U, side, active, K, mu, km, y1, stg, prof, w)
    if model != 0 and not active and gap(y1, side, prm, k) > 0.0:
        return _contact_onset(y, tau, h, U, model, side, r_e, c_ratio, xi_m, m_B, cs, km,
                              trace, events, counts, y1, ytmp, stg, prof, w)
    if active and gap(y1, side, prm, k) <= 0.0:
        return _contact_end(y, tau, h, U, model, side, cs, km, trace, events, counts, y1,
                            ytmp, stg, prof, w)
    for j in range(y.shape[0]):
        y[j] = y1[j]
    if active:
        if not _push_trace(trace, counts, tau + h, contact_force(y, side, K, mu, prm, k)):
            return h
    for i in range(y.shape[0]):
        if not math.isfinite(y[i]):
            counts[CT_STATUS] = ERR_NONFINITE
            return h
    return h


@njit(cache=True, error_model="numpy")
def advance(
    y, tau0, tau1, U, h_free, model, side, r_e, c_ratio, xi_m, m_B, cs,
    prm, a, b, kmod, cmod, record, rec, trace, events, counts, prof=None,
):
    """Integrate the plant from tau0 to tau1 with constant current U (zero-order hold).

    ``counts = [n_rec, n_trace, n_events, status, n_jumps]`` is updated in place; ``rec``
    receives the stage states of every accepted step when ``record`` (for the controller's
    states), ``trace`` the (tau, F) samples of CFM contacts and ``events`` finished impacts.
    With a profile table ``prof`` the crank follows it (U is then ignored); a GMB jump then
    leaves the crank's speed alone (the drive takes the impulse: m_B,eff = infinity) and
    g' (the g-rows carry no impulse), and gives P H = (1 + r_e) m_P xi_dot^-.

    The Python-facing entry (``simulate``'s rk4 path, once per control interval) takes the model's
    arrays, not a :class:`~sc_gym.physics.terms.KernelModel`: numba's dispatcher types arrays in C but a
    tuple in Python (about 0.7 us a call, 5 % of an interval).
    """
    km = KernelModel(prm, a, b, kmod, cmod)
    ny = y.shape[0]
    y1 = np.empty(ny)
    ytmp = np.empty(ny)
    stg = np.empty((4, ny + 1))
    w = workspace(a.shape[0])
    h_U = motor_substep(U, h_free, prm, MAX_DDTHETA_PER_STEP)
    tau = tau0
    span = tau1 - tau0
    while tau1 - tau > 1e-12 * span:
        hs = advance_step(y, tau, tau1, U, h_free, h_U, MAX_DTHETA_PER_STEP, model, side, r_e, c_ratio, xi_m,
                          m_B, cs, km, trace, events, counts, y1, ytmp, stg, w, prof)
        if record:
            r = record_stages(stg, hs, rec, counts[CT_REC], rec.shape[0])
            if r < 0:
                counts[CT_STATUS] = ERR_STAGE_BUFFER
                return
            counts[CT_REC] = r
        if counts[CT_STATUS] != OK:
            return
        tau = tau + hs
