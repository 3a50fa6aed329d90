"""Reward of ``SliderCrankImpact-v0`` (SPEC §7), a part of its own (gym-electric-motor style).

Per control step of length ``dtau`` (tau), with the step's applied current ``U`` (A) and the state
at the step's end::

    r = -dtau [w_e (e / e_scale)^2 + w_G (||G|| / G_scale)^2 + w_u (U / current_limit)^2]

``e`` (rad) is the task's tracking error, ``||G||`` (m) the norm of the modal co-ordinates.  A
diverged step's own terms use e and ||G|| capped at ``e_max`` and ``g_max``, and it pays
``c_max(dtau)`` (the largest cost a non-diverged step can have) for every step left, so failing
never pays.  The compiled functions take the parameters packed by :func:`reward_params`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["TERM_NAMES", "reward_params", "step_terms", "c_max"]

#: slots of the reward parameter vector
RW_E_SCALE, RW_G_SCALE, RW_W_E, RW_W_G, RW_W_U, RW_E_MAX, RW_G_MAX, RW_LIMIT = range(8)
N_RW = 8
#: columns of the reward terms, in ``info["reward_terms"]`` order
TERM_TRACKING, TERM_VIBRATION, TERM_CURRENT, TERM_DIVERGENCE = range(4)
TERM_NAMES = ("tracking", "vibration", "current", "divergence")


def reward_params(reward_cfg: dict, e_max: float, g_max: float, current_limit: float) -> np.ndarray:
    """Pack ``configs/env.yaml``'s ``reward`` section with the divergence bounds e_max (rad),
    g_max (m) and the current limit (A)."""
    rp = np.zeros(N_RW)
    rp[RW_E_SCALE] = float(reward_cfg["e_scale"])
    rp[RW_G_SCALE] = float(reward_cfg["G_scale"])
    rp[RW_W_E] = float(reward_cfg["w_e"])
    rp[RW_W_G] = float(reward_cfg["w_G"])
    rp[RW_W_U] = float(reward_cfg["w_u"])
    rp[RW_E_MAX] = float(e_max)
    rp[RW_G_MAX] = float(g_max)
    rp[RW_LIMIT] = float(current_limit)
    return rp


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def c_max(dtau, rp):
    """The largest per-step cost of a non-diverged step of length dtau (tau)."""
    return dtau * (rp[RW_W_E] * (rp[RW_E_MAX] / rp[RW_E_SCALE]) ** 2
                   + rp[RW_W_G] * (rp[RW_G_MAX] / rp[RW_G_SCALE]) ** 2 + rp[RW_W_U])
