"""Observation of ``SliderCrankImpact-v0`` (docs/env.md), a part of its own.

Features, in order (``observation_names``): ``sin_theta``, ``cos_theta``, ``tau_frac``
(tau / tau_end) as they are, and every unbounded feature x as ``tanh(x / scale)`` with its scale in
``configs/env.yaml``: the tracking error ``e`` (rad) and its rate ``de`` (rad/tau), its integral
``z_s`` (rad tau), the crank speed ``dtheta`` (rad/tau), the reference terms (position:
``ref = theta_rm - theta*``, ``dref = theta_rm'``, ``ddref = theta_rm''``; speed:
``ref = omega_rm - theta'*``, ``dref = omega_rm'``), the modal co-ordinates ``g1..gn`` (m) and
rates ``dg1..dgn`` (m/tau), the ``gap`` from B to P (m) and B's ``closing_speed`` toward P (m/tau).
Everything lies in [-1, 1]; nothing is clipped.  Version 1 appends ``u_prev``: the current applied
over the previous step (A) over the current limit (0 at reset), so its current-rate term is Markov.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["observation_names", "observation_params", "observe"]

#: slots of the scale vector
OB_E, OB_DE, OB_ZS, OB_DTHETA, OB_REF, OB_DREF, OB_DDREF, OB_G, OB_DG, OB_GAP, OB_CLOSING = range(11)
N_OB = 11
_KEYS = ("e", "de", "z_s", "dtheta", "ref", "dref", "ddref", "g", "dg", "gap", "closing_speed")


def observation_names(task: str, n_modes: int, version: int = 0) -> list:
    """Feature names of the task's observation with ``n_modes`` modes (env ``version`` 0 or 1)."""
    names = ["sin_theta", "cos_theta", "tau_frac", "e", "de", "z_s", "dtheta", "ref", "dref"]
    if task == "position":
        names.append("ddref")
    names += [f"g{i}" for i in range(1, n_modes + 1)] + [f"dg{i}" for i in range(1, n_modes + 1)]
    return names + ["gap", "closing_speed"] + (["u_prev"] if version >= 1 else [])


def observation_params(scales: dict) -> np.ndarray:
    """Pack ``configs/env.yaml``'s ``observation_scales`` (units there)."""
    return np.array([float(scales[k]) for k in _KEYS])


@njit(cache=True, inline="always", error_model="numpy")
def observe(position, tau_frac, e, de, xr, target, y, k, gap, closing, sp, out, u_prev_frac=0.0, v1=False):
    """Write the observation into ``out`` (float32).

    ``position``: task flag; ``xr`` the tracker's states (``sc_gym.env.tracking``); ``y`` the plant
    state ``[q (k), q' (k), x_P, v_P, I]`` in tau units; ``gap`` (m) and ``closing`` (m/tau) of B to P;
    ``v1``: append ``u_prev_frac`` (the previous applied current over the limit).
    """
    th = y[0]
    out[0] = math.sin(th)
    out[1] = math.cos(th)
    out[2] = tau_frac
    out[3] = math.tanh(e / sp[OB_E])
    out[4] = math.tanh(de / sp[OB_DE])
    out[5] = math.tanh(xr[3] / sp[OB_ZS])
    out[6] = math.tanh(y[k] / sp[OB_DTHETA])
    out[7] = math.tanh((xr[0] - target) / sp[OB_REF])
    out[8] = math.tanh(xr[1] / sp[OB_DREF])
    j = 9
    if position:
        out[j] = math.tanh(xr[2] / sp[OB_DDREF])
        j += 1
    for i in range(1, k):
        out[j] = math.tanh(y[i] / sp[OB_G])
        j += 1
    for i in range(1, k):
        out[j] = math.tanh(y[k + i] / sp[OB_DG])
        j += 1
    out[j] = math.tanh(gap / sp[OB_GAP])
    out[j + 1] = math.tanh(closing / sp[OB_CLOSING])
    if v1:
        out[j + 2] = u_prev_frac
