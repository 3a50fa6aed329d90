"""Compiled control laws of the baselines (numba, ``cache=True``, no fastmath): the current and
the state derivative of every controller that can be a residual base, callable from inside a
numba ``prange`` loop (the env's compiled core).

A controller's :class:`CompiledLaw` packs what its Python object holds (read off the constructed
object, never re-designed) into arrays; :func:`law_current` and :func:`law_derivative` evaluate it
and return what the object's ``current(tau, xc, plant)`` and ``derivative(tau, xc, plant,
u_applied)`` return, with the same floating-point operation order.

Tau units at the interface: ``q = [theta, g]`` (rad, m), ``dq = dq/dtau``, currents in A.  The
current limit is stored as ``+inf`` when the controller has none.

Parameter layouts (``cp``):

* ``LAW_VSC``: the ``vsc_kernels.CP_*`` slots; ``vec`` = L (2n+3) then g* (n), n the design model's
  modes.
* ``LAW_PID``: ``PID_*`` slots; ``LAW_PI_SPEED``: ``PI_*`` slots; ``vec`` = ``np.zeros(1)``.
* ``LAW_LQR``: ``LQR_*`` slots; ``vec`` = g* (n); ``table`` = K(theta) rows ``(m+1, nx)``
  (periodic: row m = row 0) or, unscheduled, the single row K at the design angle; ``nx`` = 2k+1
  (position) or 2k (speed), plus 1 with the input-rate state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from numba import njit

from baselines import vsc_kernels as F
from sc_gym.physics.reference import reference2_derivative, reference3_derivative

from .antiwindup import conditional_rate, saturated

__all__ = [
    "LAW_NONE",
    "LAW_VSC",
    "LAW_PID",
    "LAW_PI_SPEED",
    "LAW_LQR",
    "CompiledLaw",
    "compiled_law",
    "law_current",
    "law_derivative",
    "VSC_OWN_SHARED",
]

LAW_NONE, LAW_VSC, LAW_PID, LAW_PI_SPEED, LAW_LQR = 0, 1, 2, 3, 4
#: the compiled VSC's states: the reference model's 3 (shared with the env's tracker), then z_s,
#: whose rate is :func:`vsc_zs_rate` (``xc``, theta (rad), the applied current (A), ``cp``)
VSC_OWN_SHARED = 3
#: the VSC law from its model terms and those terms from the fused right-hand side, for the env
#: core's loop (no calls, no allocation), are :mod:`baselines.vsc_kernels`'s public kernels
#: (``vsc_zs_rate``, ``vsc_law``, ``fused_theta_terms``, ``fused_theta_terms_apply``, ``CP_NQ``,
#: ``CP_OMEGA_REF``)

# slots of the PID parameter vector
PID_KP, PID_KI, PID_KD, PID_LIMIT, PID_TARGET, PID_A0, PID_A1, PID_A2 = range(8)
N_PID = 8
# slots of the PI (speed) parameter vector
PI_KP, PI_KI, PI_LIMIT, PI_TARGET, PI_A0, PI_A1 = range(6)
N_PI = 6
# slots of the LQR parameter vector
(
    LQR_NQ,  # k = n_modes + 1 of the design model (x has 2k+1 entries)
    LQR_SCHEDULE,  # 1: K(theta) interpolated in table; 0: table[0] = K(theta*)
    LQR_DTH,  # grid spacing 2 pi / m (rad)
    LQR_M,  # grid points m (table has m+1 rows)
    LQR_OMEGA,  # omega_ref (rad/s) of the rigid feed-forward
    LQR_LIMIT,  # A (inf: none)
    LQR_TARGET,  # theta* (rad)
    LQR_A0,
    LQR_A1,
    LQR_A2,  # reference-model coefficients: (47) a0..a2 (position), (46) a0, a1 (speed; LQR_A2 unused)
    LQR_TASK,  # 0: position (lqr), 1: speed (lqr_speed)
    LQR_PREV,  # 1: the table's last column multiplies u_prev - U_ff, the previous step's current (weights: reward)
    LQR_IMPACT,  # 1: the impact feed-forward (vsc_kernels.impact_pulse) is on
    LQR_SIDE,  # the side of P (+-1)
    LQR_RESTITUTION,  # the nominal restitution of the pulse's estimate
    LQR_MP,  # the nominal mass of P (kg)
    LQR_DT,  # the control step (tau) the pulse is held over
) = range(17)
N_LQR = 17


@dataclass(frozen=True, eq=False)
class CompiledLaw:
    """A controller's compiled law: the code and packed arrays :func:`law_current` and
    :func:`law_derivative` take.

    Attributes
    ----------
    code : int
        One of the ``LAW_*`` codes.
    cp : ndarray
        float64 parameters (layout per code, see the module docstring).
    vec : ndarray
        float64 1-D: VSC L (2n+3) then g* (n) (m); LQR g* (n) (m); PID/PI ``np.zeros(1)``.
    table : ndarray
        float64 2-D C-contiguous: LQR gain table K(theta); others ``np.zeros((1, 1))``.
    model_args : KernelModel
        The design model's ``kernel_args`` (rigid model for ``*_rigid``).
    aux_args : KernelModel
        LQR: the rigid model's ``kernel_args`` (feed-forward); others ``model_args``.
    n_states : int
        The controller's ``n_states`` (same layout as the Python object's states).
    n_shared : int
        Leading states that are the reference model (+ the speed VSC's e), identical to the env
        tracker's states.
    reference_a : ndarray
        ``controller.reference.a`` (reference-model coefficients, tau units).
    target : float
        theta* (rad) or theta'* (rad/tau).
    """

    code: int
    cp: np.ndarray
    vec: np.ndarray
    table: np.ndarray
    model_args: tuple  # a KernelModel
    aux_args: tuple  # a KernelModel
    n_states: int
    n_shared: int
    reference_a: np.ndarray
    target: float

    def current(self, tau: float, xc, q, dq, u_prev: float = 0.0, x_P: float = 0.0, v_P: float = 0.0) -> float:
        """:func:`law_current` of this law from Python (A, before the limit); ``u_prev`` (A) the
        current applied over the previous control step, ``x_P`` (m) and ``v_P`` (m/tau) P's state."""
        return law_current(self.code, float(tau), _f64(xc), _f64(q), _f64(dq), float(u_prev), float(x_P), float(v_P),
                           self.cp, self.vec, self.table, self.model_args, self.aux_args)

    def derivative(self, tau: float, xc, q, dq, u_applied: float) -> np.ndarray:
        """:func:`law_derivative` of this law from Python (d xc / d tau, a new array)."""
        out = np.zeros(self.n_states)
        law_derivative(self.code, float(tau), _f64(xc), _f64(q), _f64(dq), float(u_applied), self.cp, self.vec,
                       self.table, out)
        return out


def _f64(v) -> np.ndarray:
    return np.ascontiguousarray(v, dtype=np.float64)


def make_law(code, cp, vec, table, model_args, aux_args, n_states, n_shared, reference_a, target) -> CompiledLaw:
    """A :class:`CompiledLaw` with private float64 C-contiguous copies of the arrays."""
    vec = np.array(vec, dtype=np.float64).reshape(-1)
    if vec.shape[0] == 0:
        vec = np.zeros(1)
    return CompiledLaw(
        code=int(code),
        cp=np.array(cp, dtype=np.float64).reshape(-1),
        vec=vec,
        table=np.ascontiguousarray(np.array(table, dtype=np.float64, ndmin=2)),
        model_args=model_args,
        aux_args=aux_args,
        n_states=int(n_states),
        n_shared=int(n_shared),
        reference_a=np.array(reference_a, dtype=np.float64),
        target=float(target),
    )


def compiled_law(controller) -> Optional[CompiledLaw]:
    """The compiled form of a baselines controller, or None when it has none (``vsc_shaped``,
    user code: anything without a ``compiled()`` method)."""
    method = getattr(controller, "compiled", None)
    if not callable(method):
        return None
    return method()


# ----------------------------------------------------------------------------------------
# shared pieces
# ----------------------------------------------------------------------------------------
#: the unshaped command's "shaper" (one impulse of 1 at tau = 0): compile-time constants
_UNSHAPED_A = np.ones(1)
_UNSHAPED_T = np.zeros(1)


# ----------------------------------------------------------------------------------------
# PID (position) and PI (speed)
# ----------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def pid_current(xc, q, dq, cp):
    """PID current ``kp e + ki z + kd e'`` (A), ``e = theta_rm - theta`` (rad)."""
    e = xc[0] - q[0]
    de = xc[1] - dq[0]
    return cp[PID_KP] * e + cp[PID_KI] * xc[3] + cp[PID_KD] * de


@njit(cache=True, inline="always", error_model="numpy")
def pid_derivative(xc, q, u_applied, cp, out):
    """PID states' d/dtau into ``out`` (4): reference (47), z' = e unless frozen (anti-windup:
    saturated and ki e u_applied > 0)."""
    reference3_derivative(xc, cp[PID_TARGET], cp[PID_A0], cp[PID_A1], cp[PID_A2], out)
    out[3] = conditional_rate(xc[0] - q[0], u_applied, cp[PID_KI], cp[PID_LIMIT])


@njit(cache=True, error_model="numpy")
def pi_current(xc, dq, cp):
    """PI speed current ``kp e_w + ki z`` (A), ``e_w = omega_rm - theta'`` (rad/tau)."""
    return cp[PI_KP] * (xc[0] - dq[0]) + cp[PI_KI] * xc[2]


@njit(cache=True, inline="always", error_model="numpy")
def pi_derivative(xc, dq, u_applied, cp, out):
    """PI states' d/dtau into ``out`` (3): reference (46), z' = e_w unless frozen (anti-windup:
    saturated and ki e_w u_applied > 0)."""
    reference2_derivative(xc, cp[PI_TARGET], cp[PI_A0], cp[PI_A1], out)
    out[2] = conditional_rate(xc[0] - dq[0], u_applied, cp[PI_KI], cp[PI_LIMIT])


# ----------------------------------------------------------------------------------------
# LQR
# ----------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def lqr_cell(theta, cp):
    """Row ``i`` and fraction ``f`` of the gain table at crank angle ``theta`` (rad), as
    ``LQR.gain``: ``x = (theta mod 2 pi) / dth`` (Python's mod: result in [0, 2 pi]),
    ``i = min(int(x), m - 1)``, ``f = x - i``.  Non-finite theta gives ``f = nan`` (the Python
    object raises there)."""
    if cp[LQR_SCHEDULE] == 0.0:
        return 0, 0.0
    if not math.isfinite(theta):
        return 0, math.nan
    x = (theta % (2.0 * math.pi)) / cp[LQR_DTH]
    i = int(x)
    m = int(cp[LQR_M])
    if i >= m:
        i = m - 1
    f = x - i
    return i, f


@njit(cache=True, error_model="numpy")
def lqr_gain_entry(table, i, f, j, scheduled):
    """Entry j of K(theta) from the table cell (i, f) of :func:`lqr_cell` (A per state unit)."""
    if not scheduled:
        return table[0, j]
    return (1.0 - f) * table[i, j] + f * table[i + 1, j]


@njit(cache=True, error_model="numpy")
def lqr_design_state(xc, q, dq, cp, gstar, x):
    """Fill ``x`` (the first 2k+1 (position) or 2k (speed) entries) with the LQR's design state:
    position ``[theta - theta_rm, g - g*, theta' - theta_rm', g', z]``, speed ``[e, g - g*,
    theta' - omega_rm, g']``; with ``LQR_PREV`` the caller sets ``x``'s last entry."""
    k = int(cp[LQR_NQ])
    if cp[LQR_TASK] == 0.0:
        x[0] = q[0] - xc[0]
        for j in range(1, k):
            x[j] = q[j] - gstar[j - 1]
        x[k] = dq[0] - xc[1]
        for j in range(1, k):
            x[k + j] = dq[j]
        x[2 * k] = xc[3]
    else:
        x[0] = xc[2]
        for j in range(1, k):
            x[j] = q[j] - gstar[j - 1]
        x[k] = dq[0] - xc[0]
        for j in range(1, k):
            x[k + j] = dq[j]


@njit(cache=True, error_model="numpy")
def lqr_gain_product(theta, x, cp, table):
    """``K(theta) x`` over the table's columns (A, or A/tau for the rate law)."""
    scheduled = cp[LQR_SCHEDULE] != 0.0
    i, f = lqr_cell(theta, cp)
    kx = 0.0
    for j in range(table.shape[1]):
        kx += lqr_gain_entry(table, i, f, j, scheduled) * x[j]
    return kx


@njit(cache=True, error_model="numpy")
def lqr_feedforward(xc, q, cp, rkm):
    """The rigid model's inverse dynamics along the reference (A): position at (theta_rm,
    theta_rm', theta_rm''), speed at (theta - e, omega_rm, omega_rm')."""
    if cp[LQR_TASK] == 0.0:
        return F.rigid_inverse_dynamics(xc[0], xc[1], xc[2], cp[LQR_OMEGA], rkm)
    return F.rigid_inverse_dynamics(q[0] - xc[2], xc[0], xc[1], cp[LQR_OMEGA], rkm)


@njit(cache=True, error_model="numpy")
def lqr_current(xc, q, dq, u_prev, x_P, v_P, cp, gstar, table, mkm, rkm):
    """LQR current (A): ``U_ff - K(theta) x`` (:func:`lqr_design_state`, :func:`lqr_feedforward`),
    ``x`` ending in ``u_prev - U_ff`` when the law prices the current rate (``LQR_PREV``), plus the
    impact feed-forward (``LQR_IMPACT``, :func:`baselines.vsc_kernels.impact_pulse`, from P's state)."""
    u_ff = lqr_feedforward(xc, q, cp, rkm)
    n = table.shape[1]
    x = np.empty(n)
    lqr_design_state(xc, q, dq, cp, gstar, x)
    if cp[LQR_PREV] != 0.0:
        x[n - 1] = u_prev - u_ff
    u = u_ff - lqr_gain_product(q[0], x, cp, table)
    if cp[LQR_IMPACT] != 0.0:
        u += F.impact_pulse(q, dq, x_P, v_P, cp[LQR_SIDE], cp[LQR_RESTITUTION], cp[LQR_MP], cp[LQR_DT],
                            cp[LQR_OMEGA], mkm)
    return u


@njit(cache=True, error_model="numpy")
def lqr_derivative(xc, q, dq, u_applied, cp, table, out):
    """LQR states' d/dtau into ``out``: position, reference (47) and z' = theta - theta_rm unless
    frozen (anti-windup: saturated and -K_z(theta) e u_applied > 0); speed, reference (46) and
    e' = theta' - omega_rm."""
    if cp[LQR_TASK] == 0.0:
        reference3_derivative(xc, cp[LQR_TARGET], cp[LQR_A0], cp[LQR_A1], cp[LQR_A2], out)
        e = q[0] - xc[0]
        out[3] = e
        if saturated(u_applied, cp[LQR_LIMIT]):  # K_z(theta) is looked up only when it can matter
            i, f = lqr_cell(q[0], cp)
            kz = lqr_gain_entry(table, i, f, 2 * int(cp[LQR_NQ]), cp[LQR_SCHEDULE] != 0.0)
            out[3] = conditional_rate(e, u_applied, -kz, cp[LQR_LIMIT])
    else:
        reference2_derivative(xc, cp[LQR_TARGET], cp[LQR_A0], cp[LQR_A1], out)
        out[2] = dq[0] - xc[0]


# ----------------------------------------------------------------------------------------
# dispatch
# ----------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def law_current(code, tau, xc, q, dq, u_prev, x_P, v_P, cp, vec, table, mkm, akm):
    """Demanded current (A, before the limit) of a compiled law.

    Parameters
    ----------
    code : int
        ``LAW_*`` code (``LAW_NONE`` gives 0).
    tau : float
        Time (tau).
    xc : ndarray
        The controller's states (``n_states``).
    q, dq : ndarray
        ``[theta, g]`` (rad, m) and ``d/dtau`` of it.
    u_prev : float
        The current applied over the previous control step (A; 0 at the start).
    x_P, v_P : float
        The free slider P's position (m) and speed (m/tau); ``x_P`` NaN when the episode has no P
        (the impact feed-forward then gives 0).
    cp, vec, table : ndarray
        The law's packed parameters (:class:`CompiledLaw`).
    mkm : KernelModel
        The design model's ``kernel_args`` (VSC).
    akm : KernelModel
        The auxiliary (rigid) model's ``kernel_args`` (LQR feed-forward).
    """
    if code == LAW_VSC:
        n = (vec.shape[0] - 3) // 3
        return F.vsc_current(tau, xc, q, dq, cp, vec[: 2 * n + 3], vec[2 * n + 3 :], mkm)
    if code == LAW_PID:
        return pid_current(xc, q, dq, cp)
    if code == LAW_PI_SPEED:
        return pi_current(xc, dq, cp)
    if code == LAW_LQR:
        return lqr_current(xc, q, dq, u_prev, x_P, v_P, cp, vec, table, mkm, akm)
    return 0.0


@njit(cache=True, inline="always", error_model="numpy")
def law_derivative(code, tau, xc, q, dq, u_applied, cp, vec, table, out):
    """Write d xc / d tau (``n_states`` entries) of a compiled law into ``out``.

    Parameters
    ----------
    code : int
        ``LAW_*`` code (``LAW_NONE`` writes nothing).
    tau : float
        Time (tau).
    xc, q, dq : ndarray
        Controller states, ``[theta, g]`` (rad, m) and ``d/dtau`` of it.
    u_applied : float
        The current after the limit (A), for the anti-windup.
    cp, vec, table : ndarray
        The law's packed parameters (:class:`CompiledLaw`).
    out : ndarray
        Receives the derivative.
    """
    if code == LAW_VSC:
        F.vsc_derivative_into(tau, xc, q, dq, u_applied, cp, _UNSHAPED_A, _UNSHAPED_T, out)
    elif code == LAW_PID:
        pid_derivative(xc, q, u_applied, cp, out)
    elif code == LAW_PI_SPEED:
        pi_derivative(xc, dq, u_applied, cp, out)
    elif code == LAW_LQR:
        lqr_derivative(xc, q, dq, u_applied, cp, table, out)
