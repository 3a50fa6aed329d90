"""Anti-windup by conditional integration, the one helper every controller with an integral uses
(VSC's z_s, PID's and PI's z, LQR's z), compiled and plain-Python callable alike.

An integral with rate ``e`` moves the demanded current by ``gain * e`` per tau (``gain`` = ki for
PID/PI, -1 for VSC's z_s, which lowers U as it grows, -K_z(theta) for LQR).  While the applied
current sits at the limit and integrating would push it further into saturation, the integral is
frozen.  Currents in A; a limit of ``inf`` means none.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["saturated", "conditional_rate", "limit_value"]


@njit(cache=True, inline="always", error_model="numpy")
def saturated(u, limit):
    """True when the applied current ``u`` (A) sits at ``limit`` (A; inf = none)."""
    if not math.isfinite(limit):
        return False
    return abs(u) >= limit * (1.0 - 1e-9)


@njit(cache=True, inline="always", error_model="numpy")
def conditional_rate(e, u_applied, gain, limit):
    """The integral's rate ``e``, or 0 while ``u_applied`` (A) is at ``limit`` (A) and
    ``gain * e`` would push it further into saturation."""
    if saturated(u_applied, limit) and gain * e * u_applied > 0:
        return 0.0
    return e


def limit_value(current_limit) -> float:
    """A controller's design limit (A, or None) as the float the compiled helpers take (inf = none)."""
    return math.inf if current_limit is None else float(current_limit)
