"""Episode end of ``SliderCrankImpact-v0`` (docs/env.md): divergence and success, a part of its own.

Divergence (termination): a non-finite state, ``||G|| > g_max`` (m) or ``|e| > e_max`` (rad).
Success (for metrics, at the episode's end): no divergence and, position,
``|theta(tau_end) - theta*| <= position_tol`` (rad); speed, ``|theta' - theta'*| <= speed_rel_tol
theta'*`` at every step of the last 10 % of the episode.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["termination_params", "diverged", "position_success", "speed_in_band", "TAIL_FRACTION"]

#: the speed criterion looks at the steps k >= TAIL_FRACTION * n_steps
TAIL_FRACTION = 0.9
TM_E_MAX, TM_G_MAX, TM_POS_TOL, TM_SPEED_TOL = range(4)
N_TM = 4


def termination_params(divergence_cfg: dict, success_cfg: dict, rod_length: float) -> np.ndarray:
    """Pack ``configs/env.yaml``'s ``divergence`` and ``success`` sections (g_max from l, m)."""
    tp = np.zeros(N_TM)
    tp[TM_E_MAX] = float(divergence_cfg["e_max"])
    tp[TM_G_MAX] = float(divergence_cfg["g_max_over_l"]) * rod_length
    tp[TM_POS_TOL] = float(success_cfg["position_tol"])
    tp[TM_SPEED_TOL] = float(success_cfg["speed_rel_tol"])
    return tp


@njit(cache=True, inline="always", error_model="numpy")
def diverged(e, G, tp):
    """True when ||G|| (m) or |e| (rad) is past its bound (NaN counts as past)."""
    return not (G <= tp[TM_G_MAX]) or not (abs(e) <= tp[TM_E_MAX])


@njit(cache=True, inline="always", error_model="numpy")
def position_success(theta, target, tp):
    """|theta - theta*| within the position tolerance (rad)."""
    return abs(theta - target) <= tp[TM_POS_TOL]


@njit(cache=True, inline="always", error_model="numpy")
def speed_in_band(dtheta, target, tp):
    """|theta' - theta'*| within the relative speed tolerance (rad/tau)."""
    return abs(dtheta - target) <= tp[TM_SPEED_TOL] * abs(target)
