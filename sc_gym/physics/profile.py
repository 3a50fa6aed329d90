"""Quintic Hermite interpolation of a prescribed crank motion for the compiled rk4 path
(``simulate(..., theta_profile=f)``; see ``sc_gym.physics.kernels``): the table ``prof`` holds rows
``[tau_j, theta, theta', theta'']`` (rad, rad/tau, rad/tau^2) on a uniform node grid."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["profile_eval"]


@njit(cache=True, error_model="numpy")
def profile_eval(prof, tau):
    """(theta, theta', theta'') at tau from the profile table ``prof`` (rows [tau_j, theta,
    theta', theta''] on a uniform grid): quintic Hermite interpolation, exact at the nodes."""
    m = prof.shape[0]
    t0 = prof[0, 0]
    j = int(math.floor((tau - t0) / (prof[1, 0] - t0)))
    if j < 0:
        j = 0
    if j > m - 2:
        j = m - 2
    ta = prof[j, 0]
    h = prof[j + 1, 0] - ta
    s = (tau - ta) / h
    if s == 0.0:
        return prof[j, 1], prof[j, 2], prof[j, 3]
    s2 = s * s
    s3 = s2 * s
    s4 = s3 * s
    s5 = s4 * s
    f0 = prof[j, 1]
    d0 = prof[j, 2] * h
    e0 = prof[j, 3] * h * h
    f1 = prof[j + 1, 1]
    d1 = prof[j + 1, 2] * h
    e1 = prof[j + 1, 3] * h * h
    v = (f0 * (1.0 - 10.0 * s3 + 15.0 * s4 - 6.0 * s5) + d0 * (s - 6.0 * s3 + 8.0 * s4 - 3.0 * s5)
         + e0 * (0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5) + f1 * (10.0 * s3 - 15.0 * s4 + 6.0 * s5)
         + d1 * (-4.0 * s3 + 7.0 * s4 - 3.0 * s5) + e1 * (0.5 * s3 - s4 + 0.5 * s5))
    dv = (f0 * (-30.0 * s2 + 60.0 * s3 - 30.0 * s4) + d0 * (1.0 - 18.0 * s2 + 32.0 * s3 - 15.0 * s4)
          + e0 * (s - 4.5 * s2 + 6.0 * s3 - 2.5 * s4) + f1 * (30.0 * s2 - 60.0 * s3 + 30.0 * s4)
          + d1 * (-12.0 * s2 + 28.0 * s3 - 15.0 * s4) + e1 * (1.5 * s2 - 4.0 * s3 + 2.5 * s4))
    ddv = (f0 * (-60.0 * s + 180.0 * s2 - 120.0 * s3) + d0 * (-36.0 * s + 96.0 * s2 - 60.0 * s3)
           + e0 * (1.0 - 9.0 * s + 18.0 * s2 - 10.0 * s3) + f1 * (60.0 * s - 180.0 * s2 + 120.0 * s3)
           + d1 * (-24.0 * s + 84.0 * s2 - 60.0 * s3) + e1 * (3.0 * s - 12.0 * s2 + 10.0 * s3))
    return v, dv / h, ddv / (h * h)
