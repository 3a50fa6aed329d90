"""The compiled step of the env core (``sc_gym.env.core``): :func:`step_envs` advances a range of
envs by one control interval each (the slot layouts of its arrays: ``sc_gym.env.step_layout``).

One call advances every env of the range with no Python inside it.  Each env's step is five
phases, each a named function called from the loop over envs:

1. ``held_current``: the current held over the interval (raw, or a compiled base law + the
   residual), clipped at the limit;
2. ``interval``: the RK4 sub-steps of the plant (the fused right-hand side of ``fused_rhs`` in
   the common sub-step, the physics kernel's ``advance_step`` around a contact), with the
   tracker's and the base's states, v1's running-cost integrals and the recorded stages carried
   along the same stages;
3. ``reward_and_end``: the reward terms, divergence, the speed task's tail, success;
4. the observation (``_observe_env``) and ``info_figures``;
5. ``write_back``: the private rows into the shared tables.

All arrays are the ``EnvCore``'s (see its docstring for the layout), bound once as a
:class:`~sc_gym.env.step_layout.StepArrays`; tau units, SI otherwise.

Why the phases are closures inside :func:`step_envs` and not module-level helpers: numba
counts a reference (an atomic operation, a call into its runtime) on every array passed as an
argument to an inlined function whose body calls a compiled function that can raise, on the way
in and on the way out, and its reference-count pruning cannot remove them there.  The phases
take 6 to 40 arrays each.  As module-level ``inline="always"`` helpers taking their arrays one
by one, the vector face ran at 0.78-0.86 of the loop written out at N = 64 and 256, 0.87-0.89
at N = 16 (``bench/compare_revisions.py --clock cpu --processes 5``, median of the paired ratios;
0.97-1.00 at N = 1, where Python's share dominates).  A closure reads the arrays of the enclosing
function as its own variables and takes scalars only, so numba inlines it with no reference
counting: 1.00-1.03 of the loop written out (single env raw and residual, N = 16 residual, N = 256
raw and residual).  A phase that needs another array gets it from the
enclosing function, never as an argument.
"""

from __future__ import annotations

import math
import numpy as np
from numba import njit

from baselines.compiled import LAW_VSC, VSC_OWN_SHARED, law_current, law_derivative
from baselines.vsc_kernels import CP_NQ as VSC_CP_NQ
from baselines.vsc_kernels import CP_OMEGA_REF as VSC_CP_OMEGA_REF
from baselines.vsc_kernels import fused_theta_terms, fused_theta_terms_apply, vsc_law, vsc_zs_rate

from sc_gym.physics import kernels as kern
from sc_gym.physics.reference import reference2_derivative, reference3_derivative
from sc_gym.env import observation as obsm
from sc_gym.env import reward as rwm
from sc_gym.env import termination as tmm
from sc_gym.physics.contact import gap
from sc_gym.physics.validity import axial_ratio_state
from sc_gym.env.handoff import C_DONE, C_HI, C_LO, atomic_load, finish_range, next_range
from sc_gym.physics.fused_rhs import rk4_combine, rk4_free
from sc_gym.env.step_layout import (
    CF_HFREE, CF_LIMIT, CF_MAXDDTH, CF_MAXDTH, CF_POSITION, CF_RA0, CF_RA1, CF_RA2, CF_RECORD, CF_RESIDUAL, CF_SCALE,
    CF_SIDE, CF_TARGET, CF_TAU_END, CF_VERSION, CF_XIM, IN_CONTACT, IN_E, IN_G, IN_RATIO, IN_REF, IN_SUCCESS, IN_TAU,
    IN_TERM, IN_TRUNC, IN_U, IN_UBASE, IN_UCMD, IN_URES, LY_CS, LY_DONE, LY_K, LY_NO, LY_TN, LY_TOK,
    LY_UP, LY_W, LY_XO, LY_XR, LY_Y, N_PL, N_RUN, PL_CODE, PL_CRATIO, PL_MB, PL_RE, WK_ACC, WK_CNOW, WK_DXC,
    WK_END, WK_QS, WK_SAVE, WK_XCV, WK_XR0, WK_XS, WK_Y1, WK_YTMP, work_offsets
)
from sc_gym.physics.terms import AXIAL_, KernelModel

__all__ = ["step_envs", "serve_envs", "observe_envs"]


@njit(cache=True, inline="always", error_model="numpy")
def _tracker_derivative(position, x, th, thp, cfg, dr):
    """d/dtau of the tracker's states (``sc_gym.env.tracking``) into ``dr`` (4) at the plant's crank
    angle th (rad) and speed thp (rad/tau): the reference model (47)/(46) of
    ``baselines.compiled`` and the error integrals."""
    if position:
        reference3_derivative(x, cfg[CF_TARGET], cfg[CF_RA0], cfg[CF_RA1], cfg[CF_RA2], dr)
        dr[3] = th - x[0]
    else:
        reference2_derivative(x, cfg[CF_TARGET], cfg[CF_RA0], cfg[CF_RA1], dr)
        dr[2] = thp - x[0]
        dr[3] = x[2]


@njit(cache=True, inline="always", error_model="numpy")
def _tracking_error(position, x, y, k):
    """(e, e') of the task (rad, rad/tau)."""
    if position:
        return y[0] - x[0], y[k] - x[1]
    return x[2], y[k] - x[0]


@njit(cache=True, inline="always", error_model="numpy")
def _compose(xr, xo, n_shared, xcv):
    """The base controller's state vector: the shared reference states, then its own."""
    for j in range(n_shared):
        xcv[j] = xr[j]
    for j in range(xo.shape[0]):
        xcv[n_shared + j] = xo[j]


@njit(cache=True, inline="always", error_model="numpy")
def _tracker_rk4(stg, h, xr, position, k, cfg, kx, xs, dr):
    """RK4 of the tracker's states (``sc_gym.env.tracking``) along the plant's four stage states of one
    accepted sub-step (``stg`` rows [tau, y]); the plant does not depend on them inside a
    zero-order-hold interval, so this is the coupled RK4 step.  No calls (see ``fused_rhs``)."""
    for st in range(4):
        c = 0.0 if st == 0 else (0.5 * h if st < 3 else h)
        for j in range(4):
            xs[j] = xr[j] + c * kx[st - 1, j] if st > 0 else xr[j]
        _tracker_derivative(position, xs, stg[st, 1], stg[st, 1 + k], cfg, dr)
        for j in range(4):
            kx[st, j] = dr[j]
    for j in range(4):
        xr[j] = xr[j] + rk4_combine(h, kx[0, j], kx[1, j], kx[2, j], kx[3, j])


@njit(cache=True, error_model="numpy")
def _base_rk4(stg, h, u, xr0, xo, k, law, n_shared, cp, vec, table, kx, xcv, dxc, qs):
    """RK4 of the base controller's own states ``xo`` along the same four stages, its shared
    (reference) states rebuilt from the tracker's stage slopes in ``kx`` (:func:`_tracker_rk4`) and
    ``xr0``, the tracker's states at the sub-step's start: the same numbers as one coupled loop."""
    no = xo.shape[0]
    for st in range(4):
        c = 0.0 if st == 0 else (0.5 * h if st < 3 else h)
        for j in range(n_shared):
            xcv[j] = xr0[j] + c * kx[st - 1, j] if st > 0 else xr0[j]
        for j in range(no):
            xcv[n_shared + j] = xo[j] + c * kx[st - 1, 4 + j] if st > 0 else xo[j]
        for j in range(2 * k):
            qs[j] = stg[st, 1 + j]
        law_derivative(law, stg[st, 0], xcv, qs[:k], qs[k:], u, cp, vec, table, dxc)
        for j in range(no):
            kx[st, 4 + j] = dxc[n_shared + j]
    for j in range(no):
        xo[j] = xo[j] + rk4_combine(h, kx[0, 4 + j], kx[1, 4 + j], kx[2, 4 + j], kx[3, 4 + j])


@njit(cache=True, inline="always", error_model="numpy")
def _vsc_rk4(stg, h, u, xr0, xo, kx, xcv, cp):
    """:func:`_base_rk4` of the compiled VSC (its one own state z_s, ``baselines.compiled``), with
    no call in the stage loop: 4 law calls a sub-step cost ~0.25 us in the generic loop."""
    for st in range(4):
        c = 0.0 if st == 0 else (0.5 * h if st < 3 else h)
        for j in range(VSC_OWN_SHARED):
            xcv[j] = xr0[j] + c * kx[st - 1, j] if st > 0 else xr0[j]
        xcv[VSC_OWN_SHARED] = xo[0] + c * kx[st - 1, 4] if st > 0 else xo[0]
        kx[st, 4] = vsc_zs_rate(xcv, stg[st, 1], u, cp)
    xo[0] = xo[0] + rk4_combine(h, kx[0, 4], kx[1, 4], kx[2, 4], kx[3, 4])


@njit(cache=True, inline="always", error_model="numpy")
def _g_norm(y, k):
    """||G|| (m): the norm of the modal co-ordinates of the plant state y."""
    G2 = 0.0
    for j in range(1, k):
        G2 += y[j] * y[j]
    return math.sqrt(G2)


@njit(cache=True, inline="always", error_model="numpy")
def _running(position, xr, y, k, rp, out):
    """v1's running costs at the state (y, xr) into ``out`` (``reward.running_cost``)."""
    e, _ = _tracking_error(position, xr, y, k)
    rwm.running_cost(e, _g_norm(y, k), 0.0 if position else y[k] - xr[0], rp, out)


@njit(cache=True, inline="always", error_model="numpy")
def _observe_env(i, S, P, lay, npr, n, cfg, sp, grid, OBS):
    """The observation of env i at its current state into OBS[i]."""
    k = n + 1
    y = S[i, lay[LY_Y]:lay[LY_Y] + 2 * k + 3]
    xr = S[i, lay[LY_XR]:lay[LY_XR] + 4]
    prm = P[i, :npr]
    position = cfg[CF_POSITION] != 0.0
    side = cfg[CF_SIDE]
    e, de = _tracking_error(position, xr, y, k)
    gap = -kern.gap(y, side, prm, k)  # m, positive while B and P are apart
    closing = kern.closing_speed(y, side, prm, k)
    step = int(S[i, lay[LY_K]])
    obsm.observe(position, grid[step] / cfg[CF_TAU_END], e, de, xr, cfg[CF_TARGET], y, k, gap, closing, sp, OBS[i],
                 S[i, lay[LY_UP]] / cfg[CF_LIMIT], cfg[CF_VERSION] >= 1.0)


@njit(cache=True, inline="always", error_model="numpy")
def _copy_model(km):
    return KernelModel(km[0].copy(), km[1].copy(), km[2].copy(), km[3].copy(), km[4].copy())


@njit(cache=True, nogil=True, error_model="numpy")
def step_envs(lo, hi, mask, ACT, UB, table, arrays):
    """Step every env i in [lo, hi) with mask[i].  Releases the GIL: threads step disjoint ranges
    of the same arrays at once (each env writes only its own rows; :func:`serve_envs`).  Not
    ``parallel=True``: numba's OpenMP layer spins without bound under load and does not survive a
    fork (``AsyncVectorEnv``).

    Each env is stepped on private one-row copies of its state, plant, output and work rows,
    copied in and out element by element: an array view of a shared table counts a reference
    on the table, an atomic operation that the threads stepping other rows of it contend for
    (measured: 2 threads gave 1.5x one thread's throughput with views of the shared tables, ~1.9x
    without; and one env-step of the lab task went from 4.4 to 2.3 us on one core, N = 256, best of
    25 runs).  ``WK``, ``STG``, ``KX`` are then only the shapes of the work rows."""
    (S, P, lay, npr, n, cfg, a, b, grid, rp, tp, sp, law, n_shared, cp, vec, mkm, akm, OBS, REW, TERMS, INFO, EV, TR,
     REC, CNT, WK, STG, KX) = arrays
    ws = kern.workspace(n)  # the physics kernel's work arrays, one set for the range
    # private copies of the shared read-only arrays too: passing an array to a call counts a
    # reference on it, and two threads counting on one array contend for its cache line
    a = a.copy()
    b = b.copy()
    lay = lay.copy()
    cfg = cfg.copy()
    grid = grid.copy()
    rp = rp.copy()
    tp = tp.copy()
    sp = sp.copy()
    cp = cp.copy()
    vec = vec.copy()
    # ``table`` is None without a compiled base law (raw, or a Python base's current in UB): numba
    # then prunes every ``table is not None`` branch at compile time, so the law code (the laws of
    # ``baselines.compiled``, the base's RK4) is compiled only for an env that runs one (its own
    # specialization); never reassigned, for the pruning
    if table is not None:
        tab = table.copy()
    mkm = _copy_model(mkm)
    akm = _copy_model(akm)
    S_p = np.empty((1, S.shape[1]))
    P_p = np.empty((1, P.shape[1]))
    OBS_p = np.empty((1, OBS.shape[1]), dtype=OBS.dtype)
    TERMS_p = np.empty((1, TERMS.shape[1]))
    INFO_p = np.empty((1, INFO.shape[1]))
    EV_p = np.empty((1, EV.shape[1], EV.shape[2]))
    TR_p = np.empty((1, TR.shape[1], TR.shape[2]))
    CNT_p = np.empty((1, CNT.shape[1]), dtype=CNT.dtype)
    WK_p = np.empty((1, WK.shape[1]))
    STG_p = np.empty((1, STG.shape[1], STG.shape[2]))
    KX_p = np.empty((1, KX.shape[1], KX.shape[2]))
    # views of the private rows, the same for every env of the range
    vsc_direct = law == LAW_VSC and fused_theta_terms_apply(mkm[0], cp[VSC_CP_OMEGA_REF])
    nq_v = int(cp[VSC_CP_NQ]) if vsc_direct else 1
    n_L = (vec.shape[0] - 3) // 3 if vsc_direct else 0
    L_v = vec[: 2 * n_L + 3]  # the VSC's vec: L, then g*
    gstar_v = vec[2 * n_L + 3:]
    th_y = ws.kk[0]
    th_dy = ws.kk[1]
    trace = TR_p[0]
    events = EV_p[0]
    counts = CNT_p[0]
    rec = REC[0]  # record mode is N = 1's: REC[0] is env 0's
    stg = STG_p[0]
    kx = KX_p[0]
    k = n + 1
    ny = 2 * k + 3
    no = lay[LY_NO]
    y = S_p[0, lay[LY_Y]:lay[LY_Y] + ny]
    xr = S_p[0, lay[LY_XR]:lay[LY_XR] + 4]
    xo = S_p[0, lay[LY_XO]:lay[LY_XO] + no]
    cs = S_p[0, lay[LY_CS]:lay[LY_CS] + kern.N_CS]
    prm = P_p[0, :npr]
    kmod = P_p[0, npr:npr + n]
    cmod = P_p[0, npr + n:npr + 2 * n]
    km = KernelModel(prm, a, b, kmod, cmod)
    pl = P_p[0, npr + 2 * n:npr + 2 * n + N_PL]
    position = cfg[CF_POSITION] != 0.0
    limit = cfg[CF_LIMIT]
    w = WK_p[0]  # the work row's parts (``step_layout.WK_*``)
    o = work_offsets(ny, lay[LY_W], no, k)
    y1 = w[o[WK_Y1]:o[WK_YTMP]]
    ytmp = w[o[WK_YTMP]:o[WK_SAVE]]
    save = w[o[WK_SAVE]:o[WK_XS]]
    xs = w[o[WK_XS]:o[WK_XCV]]
    xcv = w[o[WK_XCV]:o[WK_DXC]]
    dxc = w[o[WK_DXC]:o[WK_ACC]]
    acc = w[o[WK_ACC]:o[WK_CNOW]]
    cnow = w[o[WK_CNOW]:o[WK_QS]]
    qs = w[o[WK_QS]:o[WK_XR0]]
    xr0 = w[o[WK_XR0]:o[WK_END]]
    row = S_p[0]
    yq = y[:k]
    yd = y[k:2 * k]
    kk = ws.kk
    yt = ws.yt
    cnt = CNT_p[0]
    terms = TERMS_p[0]
    inf = INFO_p[0]
    v1 = cfg[CF_VERSION] >= 1.0
    record = cfg[CF_RECORD] != 0.0
    vsc = law == LAW_VSC and n_shared == VSC_OWN_SHARED and no == 1  # the compiled VSC's own state z_s
    n_steps = grid.shape[0] - 1

    # The phases of one env's step, on the private rows above.  They are closures: numba inlines
    # them into the loop with the arrays they read as the loop's own variables, where helpers
    # that took the arrays as arguments count a reference on each at every call (see the module
    # docstring).  They take and return scalars only.

    def copy_in(i):
        """Env i's state and plant rows into the private rows; its integrated state also into
        ``save``, restored if the step fails."""
        for j in range(S.shape[1]):
            S_p[0, j] = S[i, j]
        for j in range(P.shape[1]):
            P_p[0, j] = P[i, j]
        for j in range(lay[LY_W]):
            save[j] = row[j]

    def held_current(i, t0):
        """Phase 1: (u_base, u_res, u_cmd, u), the base's current at t0, the residual's, the
        demanded one and the held one, clipped at the limit (the only clipping).  Without a
        residual base the action is the current in units of the limit (A)."""
        if cfg[CF_RESIDUAL] != 0.0:
            if table is None:  # LAW_EXTERNAL: a Python base's current
                u_base = UB[i]
            elif vsc_direct:  # the VSC law in the loop: no call with arrays (see the module docstring)
                _compose(xr, xo, n_shared, xcv)
                bq, cn = fused_theta_terms(yq, yd, nq_v, mkm[0], mkm[1], mkm[2], mkm[3], mkm[4], th_y, th_dy)
                u_base = vsc_law(t0, xcv, yq, yd, cp, L_v, gstar_v, bq, cn)
            else:
                _compose(xr, xo, n_shared, xcv)
                # an episode without P (impact model none) shows the base no P: NaN for its position,
                # so that a feed-forward made for the scenario's impact (lqr_speed's pulse) stays off
                # in the none episodes of a mix, as in an env of impact none (docs/env.md)
                x_P = y[2 * k] if pl[PL_CODE] != 0.0 else np.nan
                u_base = law_current(law, t0, xcv, yq, yd, row[lay[LY_UP]], x_P, y[2 * k + 1], cp, vec, tab, mkm,
                                     akm)
            u_res = cfg[CF_SCALE] * ACT[i]
            u_cmd = u_base + u_res
        else:
            u_base = 0.0
            u_res = 0.0
            u_cmd = ACT[i] * limit
        return u_base, u_res, u_cmd, min(max(u_cmd, -limit), limit)

    def interval(t0, t1, u):
        """Phase 2, [t0, t1] at the held current u: RK4 sub-steps of the plant (the fused
        right-hand side while free of contact and axial stiffening, the physics kernel's
        ``advance_step`` around a contact) and, along the same four stages, the tracker's and the
        base's states (coupled RK4: the plant does not depend on them inside a zero-order-hold
        interval), v1's running-cost integrals (trapezoid over the sub-steps) and the recorded
        stages.  A failure is left in ``cnt[CT_STATUS]``."""
        for j in range(cnt.shape[0]):
            cnt[j] = 0
        model = int(pl[PL_CODE])
        side = cfg[CF_SIDE]
        span = t1 - t0
        h_free = cfg[CF_HFREE]
        max_dth = cfg[CF_MAXDTH]
        ratio = span / h_free
        if abs(ratio - round(ratio)) > 1e-9:  # not a whole number of sub-steps: equal sub-steps of < substep
            h_free = span / math.ceil(ratio)
        h_U = kern.motor_substep(u, h_free, prm, cfg[CF_MAXDDTH])
        fast = prm[AXIAL_] == 0.0
        if v1:
            for j in range(N_RUN):
                acc[j] = 0.0
            _running(position, xr, y, k, rp, cnow)
        tau = t0
        while t1 - tau > 1e-12 * span:
            # the plant's sub-step, of length hs
            hs = -1.0
            if fast and cs[kern.CS_ACTIVE] == 0.0:
                h = min(h_free, h_U, t1 - tau)
                spin = abs(y[k])
                if spin * h > max_dth:
                    h = max_dth / spin
                rk4_free(y, tau, h, u, side, False, 0.0, 0.0, prm, a, b, kmod, cmod, y1, stg, kk, yt)
                if model == 0 or gap(y1, side, prm, k) <= 0.0:  # no contact begins in it: accepted
                    finite = True
                    for j in range(ny):
                        y[j] = y1[j]
                        if not math.isfinite(y1[j]):
                            finite = False
                    if not finite:
                        cnt[kern.CT_STATUS] = kern.ERR_NONFINITE
                        break
                    hs = h
            if hs < 0.0:
                hs = kern.advance_step(y, tau, t1, u, h_free, h_U, max_dth, model, side, pl[PL_RE], pl[PL_CRATIO],
                                       cfg[CF_XIM], pl[PL_MB], cs, km, trace, events, cnt, y1, ytmp, stg, ws)
                if cnt[kern.CT_STATUS] != kern.OK:
                    break
            # the states carried along its stages
            if no > 0:
                for j in range(4):
                    xr0[j] = xr[j]  # the tracker's states at the sub-step's start, for the base
            _tracker_rk4(stg, hs, xr, position, k, cfg, kx, xs, dxc)
            if table is not None:
                if vsc:
                    _vsc_rk4(stg, hs, u, xr0, xo, kx, xcv, cp)
                elif no > 0:
                    _base_rk4(stg, hs, u, xr0, xo, k, law, n_shared, cp, vec, tab, kx, xcv, dxc, qs)
            if v1:
                for j in range(N_RUN):
                    acc[j] += 0.5 * hs * cnow[j]
                _running(position, xr, y, k, rp, cnow)
                for j in range(N_RUN):
                    acc[j] += 0.5 * hs * cnow[j]
            if record:
                nrec = kern.record_stages(stg, hs, rec, cnt[kern.CT_REC], rec.shape[0])
                if nrec < 0:
                    cnt[kern.CT_STATUS] = kern.ERR_STAGE_BUFFER
                    break
                cnt[kern.CT_REC] = nrec
            tau = tau + hs

    def reward_and_end(t0, t1, u):
        """Phase 3: a failed step restores the state; then the step index, the reward terms,
        divergence (c_max for every step left), the speed task's tail, success.  Returns
        (reward, e, ||G||, diverged, truncated, success)."""
        bad = cnt[kern.CT_STATUS] != kern.OK
        if not bad:
            for j in range(lay[LY_CS]):
                if not math.isfinite(row[j]):
                    bad = True
                    break
        if bad:  # the step failed: the state stays as it was
            for j in range(lay[LY_W]):
                row[j] = save[j]
        step = int(row[lay[LY_K]]) + 1
        row[lay[LY_K]] = step
        dtau = t1 - t0
        e, _ = _tracking_error(position, xr, y, k)
        G = _g_norm(y, k)
        div = bad or tmm.diverged(e, G, tp)
        if v1:
            r = rwm.step_terms_v1(acc, u, row[lay[LY_UP]], dtau, rp, terms)
        else:
            r = rwm.step_terms(e, G, u, dtau, rp, terms)
        row[lay[LY_UP]] = u  # the applied current, the next step's u_prev (the v1 reward's and the base law's)
        terms[rwm.TERM_DIVERGENCE] = 0.0
        if div:
            terms[rwm.TERM_DIVERGENCE] = -(n_steps - step) * rwm.c_max(dtau, rp)
            r += terms[rwm.TERM_DIVERGENCE]
        trunc = (not div) and step >= n_steps
        if not position and step >= tmm.TAIL_FRACTION * n_steps:
            row[lay[LY_TN]] += 1.0
            if not tmm.speed_in_band(y[k], cfg[CF_TARGET], tp):
                row[lay[LY_TOK]] = 0.0
        success = False
        if div or trunc:
            row[lay[LY_DONE]] = 1.0
            if not div:
                if position:
                    success = tmm.position_success(y[0], cfg[CF_TARGET], tp)
                else:
                    success = row[lay[LY_TN]] > 0.0 and row[lay[LY_TOK]] != 0.0
        return r, e, G, div, trunc, success

    def info_figures(t1, e, G, u, u_cmd, u_base, u_res, div, trunc, success):
        """Phase 4's info figures into the info row (columns ``INFO_NAMES``)."""
        active = cs[kern.CS_ACTIVE] != 0.0
        inf[IN_TAU] = t1
        inf[IN_REF] = xr[0]
        inf[IN_E] = e
        inf[IN_G] = G
        inf[IN_U] = u
        inf[IN_UCMD] = u_cmd
        inf[IN_UBASE] = u_base
        inf[IN_URES] = u_res
        inf[IN_CONTACT] = 1.0 if active else 0.0
        inf[IN_RATIO] = axial_ratio_state(y, u, cfg[CF_SIDE], active, cs[kern.CS_K], cs[kern.CS_MU], prm, a, b, kmod,
                                          cmod, yt)
        inf[IN_TERM] = 1.0 if div else 0.0
        inf[IN_TRUNC] = 1.0 if trunc else 0.0
        inf[IN_SUCCESS] = 1.0 if success else 0.0

    def write_back(i, r):
        """Phase 5: env i's private rows into the shared tables, with its reward r (the impacts
        and contact samples up to their counts)."""
        for j in range(S.shape[1]):
            S[i, j] = S_p[0, j]
        for j in range(OBS.shape[1]):
            OBS[i, j] = OBS_p[0, j]
        REW[i] = r
        for j in range(TERMS.shape[1]):
            TERMS[i, j] = TERMS_p[0, j]
        for j in range(INFO.shape[1]):
            INFO[i, j] = INFO_p[0, j]
        for j in range(CNT.shape[1]):
            CNT[i, j] = CNT_p[0, j]
        for m in range(min(CNT_p[0, kern.CT_EVENTS], EV.shape[1])):
            for j in range(EV.shape[2]):
                EV[i, m, j] = EV_p[0, m, j]
        for m in range(min(CNT_p[0, kern.CT_TRACE], TR.shape[1])):
            for j in range(TR.shape[2]):
                TR[i, m, j] = TR_p[0, m, j]

    for i in range(lo, hi):
        if not mask[i]:
            continue
        copy_in(i)
        step = int(row[lay[LY_K]])
        t0 = grid[step]
        t1 = grid[step + 1]
        u_base, u_res, u_cmd, u = held_current(i, t0)
        interval(t0, t1, u)
        r, e, G, div, trunc, success = reward_and_end(t0, t1, u)
        _observe_env(0, S_p, P_p, lay, npr, n, cfg, sp, grid, OBS_p)  # phase 4, the observation
        info_figures(t1, e, G, u, u_cmd, u_base, u_res, div, trunc, success)
        write_back(i, r)


@njit(cache=True, nogil=True, error_model="numpy")
def serve_envs(row, mask, ACT, UB, table, arrays):
    """A worker thread's loop (``sc_gym.env.handoff``): step each range [row[C_LO], row[C_HI]) posted
    in its control row (a new generation in row[C_POSTED]), then report it in row[C_DONE] (and its
    end's cycle count in row[C_END]).  Returns 0 after row[C_SPIN] cycles without a new range
    (the thread then blocks in Python), -1 on a stop request.  The other arguments are
    :func:`step_envs`' and the same arrays for every range."""
    last = atomic_load(row, C_DONE)
    while True:
        g = next_range(row, last)
        if g <= 0:
            return g
        step_envs(row[C_LO], row[C_HI], mask, ACT, UB, table, arrays)
        finish_range(row, g)
        last = g


@njit(cache=True, error_model="numpy")
def observe_envs(mask, S, P, lay, npr, n, cfg, sp, grid, OBS):
    """Observations of the envs with mask[i] (after a reset)."""
    for i in range(mask.shape[0]):
        if mask[i]:
            _observe_env(i, S, P, lay, npr, n, cfg, sp, grid, OBS)
