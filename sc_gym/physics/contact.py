"""The contact geometry between slider B and the free slider P (docs/model.md) in compiled form: the
penetration, its rate and the CFM force, from the integrators' tau-unit state
``y = [q (k), q' (k), x_P, v_P, I]``.  Re-exported by ``sc_gym.physics.kernels``."""

from __future__ import annotations

import math

from numba import njit

from sc_gym.physics.terms import L_, OMEGA_, R_, kinematics

__all__ = ["gap", "cfm_force", "closing_speed", "contact_force"]


@njit(cache=True, inline="always", error_model="numpy")
def gap(y, side, prm, k):
    """Penetration xi = side (x_B - x_P), m (x_B as ``terms.kinematics_t`` computes it)."""
    r = prm[R_]
    l = prm[L_]
    sphi = r * math.sin(y[0]) / l
    xB = r * math.cos(y[0]) + l * math.sqrt(1.0 - sphi * sphi)
    return side * (xB - y[2 * k])


@njit(cache=True, inline="always", error_model="numpy")
def cfm_force(xB, xdB, xP, vP, side, K, mu):
    """CFM force max(0, K xi + mu xi xi_dot) for xi = side (x_B - x_P) > 0, else 0 (SI: m, m/s, N)."""
    xi = side * (xB - xP)
    if xi <= 0.0:
        return 0.0
    F = xi * (K + mu * side * (xdB - vP))
    return F if F > 0.0 else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def closing_speed(y, side, prm, k):
    """Rate of the penetration xi' = side (x_B' - v_P), m/tau, from a tau-unit state (dx_B/dtheta
    as ``terms.kinematics_t`` computes it)."""
    r = prm[R_]
    l = prm[L_]
    st = math.sin(y[0])
    sphi = r * st / l
    cphi = math.sqrt(1.0 - sphi * sphi)
    phi_th = r * math.cos(y[0]) / (l * cphi)
    dxB = -r * st - l * sphi * phi_th
    return side * (dxB * y[k] - y[2 * k + 1])


@njit(cache=True, error_model="numpy")
def contact_force(y, side, K, mu, prm, k):
    """CFM force max(0, K xi + mu xi xi_dot) for xi > 0 (N), from a tau-unit state."""
    w = prm[OMEGA_]
    _, _, _, xB, dxB = kinematics(y[0], w * y[k], prm)
    return cfm_force(xB, dxB * w * y[k], y[2 * k], w * y[2 * k + 1], side, K, mu)
