"""Reward of ``SliderCrankImpact-v0`` (docs/env.md), a part of its own (gym-electric-motor style).

Per control step of length ``dtau`` (tau), with the step's applied current ``U`` (A) and the state
at the step's end::

    r = -dtau [w_e (e / e_scale)^2 + w_G (||G|| / G_scale)^2 + w_u (U / current_limit)^2]

``e`` (rad) is the task's tracking error, ``||G||`` (m) the norm of the modal co-ordinates.  A
diverged step's own terms use e and ||G|| capped at ``e_max`` and ``g_max``, and it pays
``c_max(dtau)`` (the largest cost a non-diverged step can have) for every step left, so failing
never pays.  The compiled functions take the parameters packed by :func:`reward_params`.

Version 1 (``SliderCrankImpact-v1``, docs/env.md): the tracking and vibration terms (and, in the speed
task, a speed-error term) integrate their running cost over the interval (trapezoid over the RK4
sub-steps, :func:`running_cost`) instead of sampling it at the step's end, and a current-rate term
prices the change of the applied current from the previous step (``U_{-1} = 0`` at reset)::

    r = -[w_e int (e/e_scale)^2 + w_G int (||G||/G_scale)^2 + w_v int ((theta' - omega_rm)/v_scale)^2]
        - dtau w_u (U/limit)^2 - w_du ((U - U_prev)/limit)^2

with ``v_scale = v_scale_rel * theta'*`` and the speed error capped at ``v_max_rel * |theta'*|``
(so ``c_max`` stays finite; 10 by default, far past any tracking transient).  Weights in ``configs/env.yaml`` (section ``reward_v1``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["TERM_NAMES", "term_names", "reward_params", "step_terms", "step_terms_v1", "running_cost", "c_max"]

#: slots of the reward parameter vector
(RW_E_SCALE, RW_G_SCALE, RW_W_E, RW_W_G, RW_W_U, RW_E_MAX, RW_G_MAX, RW_LIMIT, RW_VERSION, RW_W_DU, RW_W_V,
 RW_V_SCALE, RW_V_MAX) = range(13)
N_RW = 13
#: columns of the reward terms
TERM_TRACKING, TERM_VIBRATION, TERM_CURRENT, TERM_DIVERGENCE, TERM_RATE, TERM_SPEED = range(6)
N_TERMS = 6
#: v0's terms, in ``info["reward_terms"]`` order
TERM_NAMES = ("tracking", "vibration", "current", "divergence")
_COLUMNS = {"tracking": TERM_TRACKING, "vibration": TERM_VIBRATION, "current": TERM_CURRENT,
            "current_rate": TERM_RATE, "speed": TERM_SPEED, "divergence": TERM_DIVERGENCE}
#: v1's running terms (a column each in the terms table), integrated over the interval
RC_E, RC_G, RC_V = range(3)


def term_names(version: int, task: str) -> dict:
    """``{name: column}`` of the reward terms of an env version and task (``divergence`` last)."""
    names = ["tracking", "vibration", "current"]
    if version >= 1:
        names.append("current_rate")
        if task == "speed":
            names.append("speed")
    return {n: _COLUMNS[n] for n in names + ["divergence"]}


def reward_params(reward_cfg: dict, e_max: float, g_max: float, current_limit: float, version: int = 0,
                  v1_cfg: dict | None = None, target_speed: float = 0.0) -> np.ndarray:
    """Pack ``configs/env.yaml``'s ``reward`` section with the divergence bounds e_max (rad),
    g_max (m) and the current limit (A); for ``version`` 1 also its ``reward_v1`` section
    (``w_du``, ``w_v``, ``v_scale_rel``, ``v_max_rel``) with theta'* (rad/tau) of the speed task."""
    rp = np.zeros(N_RW)
    rp[RW_VERSION] = float(version)
    if version >= 1:
        rp[RW_W_DU] = float(v1_cfg["w_du"])
        rp[RW_W_V] = float(v1_cfg["w_v"]) if target_speed else 0.0
        rp[RW_V_MAX] = float(v1_cfg["v_max_rel"]) * abs(float(target_speed))
        rp[RW_V_SCALE] = float(v1_cfg["v_scale_rel"]) * abs(float(target_speed)) if target_speed else 1.0
    rp[RW_E_SCALE] = float(reward_cfg["e_scale"])
    rp[RW_G_SCALE] = float(reward_cfg["G_scale"])
    rp[RW_W_E] = float(reward_cfg["w_e"])
    rp[RW_W_G] = float(reward_cfg["w_G"])
    rp[RW_W_U] = float(reward_cfg["w_u"])
    rp[RW_E_MAX] = float(e_max)
    rp[RW_G_MAX] = float(g_max)
    rp[RW_LIMIT] = float(current_limit)
    return rp


@njit(cache=True, inline="always", error_model="numpy")
def step_terms(e, G, u, dtau, rp, out):
    """The three running terms of one step into ``out[0:3]`` (tracking, vibration, current);
    e (rad) and G (m) capped at e_max, g_max.  Returns their sum."""
    ea = abs(e)
    if ea > rp[RW_E_MAX]:
        ea = rp[RW_E_MAX]
    Gc = G if G < rp[RW_G_MAX] else rp[RW_G_MAX]
    out[TERM_TRACKING] = -dtau * rp[RW_W_E] * (ea / rp[RW_E_SCALE]) ** 2
    out[TERM_VIBRATION] = -dtau * rp[RW_W_G] * (Gc / rp[RW_G_SCALE]) ** 2
    out[TERM_CURRENT] = -dtau * rp[RW_W_U] * (u / rp[RW_LIMIT]) ** 2
    return out[TERM_TRACKING] + out[TERM_VIBRATION] + out[TERM_CURRENT]


@njit(cache=True, inline="always", error_model="numpy")
def running_cost(e, G, verr, rp, out):
    """v1's running costs at one instant into ``out[0:3]``: (e/e_scale)^2, (||G||/G_scale)^2 and
    ((theta' - omega_rm)/v_scale)^2 (zero unless the speed term is on), each argument capped at
    its bound (e_max rad, g_max m, v_max rad/tau)."""
    ea = min(abs(e), rp[RW_E_MAX])
    Gc = min(G, rp[RW_G_MAX])
    out[RC_E] = (ea / rp[RW_E_SCALE]) ** 2
    out[RC_G] = (Gc / rp[RW_G_SCALE]) ** 2
    out[RC_V] = 0.0
    if rp[RW_W_V] != 0.0:
        va = min(abs(verr), rp[RW_V_MAX])
        out[RC_V] = (va / rp[RW_V_SCALE]) ** 2


@njit(cache=True, inline="always", error_model="numpy")
def step_terms_v1(acc, u, u_prev, dtau, rp, out):
    """v1's terms of one step into ``out`` (tracking, vibration, current, current rate, speed):
    ``acc`` holds the running costs integrated over the interval (tau), ``u`` and ``u_prev`` the
    applied currents of this and the previous step (A).  Returns their sum."""
    lim = rp[RW_LIMIT]
    out[TERM_TRACKING] = -rp[RW_W_E] * acc[RC_E]
    out[TERM_VIBRATION] = -rp[RW_W_G] * acc[RC_G]
    out[TERM_CURRENT] = -dtau * rp[RW_W_U] * (u / lim) ** 2
    out[TERM_RATE] = -rp[RW_W_DU] * ((u - u_prev) / lim) ** 2
    out[TERM_SPEED] = -rp[RW_W_V] * acc[RC_V]
    return (out[TERM_TRACKING] + out[TERM_VIBRATION] + out[TERM_CURRENT] + out[TERM_RATE]
            + out[TERM_SPEED])


@njit(cache=True, error_model="numpy")
def c_max(dtau, rp):
    """The largest per-step cost of a non-diverged step of length dtau (tau)."""
    c = dtau * (rp[RW_W_E] * (rp[RW_E_MAX] / rp[RW_E_SCALE]) ** 2
                + rp[RW_W_G] * (rp[RW_G_MAX] / rp[RW_G_SCALE]) ** 2 + rp[RW_W_U])
    if rp[RW_VERSION] >= 1.0:  # the rate of a full swing (2 limit), the capped speed error
        c += 4.0 * rp[RW_W_DU] + dtau * rp[RW_W_V] * (rp[RW_V_MAX] / rp[RW_V_SCALE]) ** 2
    return c
