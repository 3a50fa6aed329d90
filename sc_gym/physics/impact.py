"""Impact between slider B and the free slider P (paper §3; docs/model.md).

P moves on B's line (position ``x_P``, velocity ``v_P``) with no force but contact.  With
``side`` = +1 P lies on B's +x side, with -1 on its -x side.  Penetration and normal velocity::

    xi = side * (x_B - x_P)        (m; contact while xi > 0)
    xi_dot = side * (xdot_B - v_P)  (m/s, SI time)

Three models:

* **GMB** (eq. 7-11): an impulse-momentum jump at the instant xi crosses 0 upward, with the
  effective mass of the mechanism at B, ``m_B,eff = 1 / (J_B Mhat^-1 J_B^T)``::

      H = (1 + r_e) xi_dot^- / (1/m_B,eff + 1/m_P)
      dqdot = -side Mhat^-1 J_B^T H,   dv_P = +side H / m_P,   q unchanged

  so that ``xi_dot^+ = -r_e xi_dot^-`` exactly.
* **CFM** (eq. 12-17): the force ``F = max(0, K xi + mu xi xi_dot)`` while xi > 0 (damping
  coefficient D = mu xi, so F vanishes at xi = 0 and never pulls), with
  ``K = m* (xi_dot_0 / xi_m)^2``, ``m* = m_B m_P / (m_B + m_P)`` (eq. 13) fixed at contact onset.
  The hysteresis factor mu (eq. 14 is garbled in the source) is calibrated so that an isolated
  two-mass contact rebounds with restitution exactly alpha (``damping="exact"``); the
  Lankarani-Nikravesh and Hunt-Crossley laws are options.
* **CFM+EMC** (eq. 18-19): as CFM, but m_i is the mechanism's effective mass at B from its
  kinetic energy at onset, ``m_f = qdot^T Mhat qdot / xdot_B^2``.

The restitution of the force law depends on ``c = mu xi_dot_0 / K`` alone (not on the masses),
so CFM and CFM+EMC give nearly the same impulse; EMC's larger K gives a larger peak force and a
*shorter* contact.  The paper's Table 1 reports EMC's contact as longer; we report that
disagreement rather than tune to it.

All functions here work in SI time (s); :class:`ImpactEvent` is SI apart from its tau stamps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "ImpactEvent",
    "cfm_damping_ratio",
    "cfm_coefficients",
    "cfm_force",
    "gmb_impulse",
    "gmb_jump",
    "emc_effective_mass",
]

#: integer codes of the impact models used by the compiled integrator
MODEL_CODES = {"none": 0, "gmb": 1, "cfm": 2, "cfm_emc": 3}


@dataclass
class ImpactEvent:
    """One impact between B and P.

    Attributes
    ----------
    model : str
        ``"gmb"``, ``"cfm"`` or ``"cfm_emc"``.
    tau_start, tau_end : float
        Contact onset and end in tau (equal for GMB: a jump has ``delta_tau = 0``).
    impulse : float
        ``int F dt`` in N s (GMB: the generalised impulse H).
    peak_force : float
        Largest contact force in N (NaN for GMB).
    xi_dot_in, xi_dot_out : float
        Normal velocity ``side (xdot_B - v_P)`` before and after, m/s (SI time).
    trace_tau, trace_F : ndarray
        The contact's own force history (tau, N) at every integrator sub-step or dense
        output sample of the contact (empty for GMB), because a CFM contact is far shorter than
        the output grid.
    stiffness, hysteresis, mass_i : float
        CFM only: K (N/m), mu (s/m^2... N s/m^2) and the mass m_i (kg) used for K (m_B or m_f).
    """

    model: str
    tau_start: float
    tau_end: float
    impulse: float
    peak_force: float
    xi_dot_in: float
    xi_dot_out: float
    trace_tau: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    trace_F: np.ndarray = field(default_factory=lambda: np.empty(0), repr=False)
    stiffness: float = float("nan")
    hysteresis: float = float("nan")
    mass_i: float = float("nan")

    @property
    def delta_tau(self) -> float:
        """Contact duration in tau."""
        return self.tau_end - self.tau_start

    @property
    def restitution(self) -> float:
        """Achieved restitution -xi_dot_out / xi_dot_in."""
        return -self.xi_dot_out / self.xi_dot_in


# ----------------------------------------------------------------------------------------
# CFM
# ----------------------------------------------------------------------------------------
def cfm_damping_ratio(alpha: float, law: str = "exact") -> float:
    """Dimensionless damping ``c = mu xi_dot_0 / K`` of the CFM law (docs/model.md).

    Parameters
    ----------
    alpha : float
        Coefficient of restitution, 0 < alpha <= 1.
    law : {"exact", "lankarani_nikravesh", "hunt_crossley"}
        ``exact`` solves ``(1 + alpha) c + ln((1 - alpha c) / (1 + c)) = 0`` for c > 0, the
        value for which an isolated two-mass contact with ``F = K xi + mu xi xi_dot`` rebounds
        with restitution exactly alpha (c = 0 for alpha = 1); Lankarani-Nikravesh gives
        ``c = 3 (1 - alpha^2) / 4`` and Hunt-Crossley ``c = 3 (1 - alpha) / 2``.
    """
    alpha = float(alpha)
    if not (0.0 < alpha <= 1.0):
        raise ValueError(f"restitution alpha = {alpha!r}: must be in (0, 1]")
    if law == "lankarani_nikravesh":
        return 0.75 * (1.0 - alpha * alpha)
    if law == "hunt_crossley":
        return 1.5 * (1.0 - alpha)
    if law != "exact":
        raise ValueError(f"cfm_damping = {law!r}: must be one of ['exact', 'lankarani_nikravesh', 'hunt_crossley']")
    if alpha == 1.0:
        return 0.0

    def f(c):
        return (1.0 + alpha) * c + math.log((1.0 - alpha * c) / (1.0 + c))

    # f ~ (1 - alpha^2) c^2 / 2 > 0 near 0 and -> -inf at c -> 1/alpha
    c_guess = 1.5 * (1.0 - alpha**2) / (1.0 + alpha**3)
    lo = 1e-3 * c_guess
    hi = (1.0 / alpha) * (1.0 - 1e-15)
    return brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


def cfm_coefficients(m_i: float, m_j: float, xi_dot_0: float, xi_m: float, alpha: float, law: str = "exact"):
    """Stiffness K (N/m) and hysteresis factor mu (N s/m^2) of the CFM law (eq. 13).

    ``K = m* (xi_dot_0 / xi_m)^2`` with ``m* = m_i m_j / (m_i + m_j)`` and
    ``mu = c K / xi_dot_0`` with ``c = cfm_damping_ratio(alpha, law)``; ``xi_dot_0 > 0`` (m/s) is
    the normal velocity at contact onset and ``xi_m`` (m) the design penetration.
    """
    if not xi_dot_0 > 0.0:
        raise ValueError(f"xi_dot_0 = {xi_dot_0!r}: the closing speed at contact onset must be > 0 (m/s)")
    m_star = m_i * m_j / (m_i + m_j)
    K = m_star * (xi_dot_0 / xi_m) ** 2
    mu = cfm_damping_ratio(alpha, law) * K / xi_dot_0
    return K, mu


def cfm_force(xi, xi_dot, K: float, mu: float):
    """Contact force ``max(0, K xi + mu xi xi_dot)`` for xi > 0, else 0 (N; SI inputs)."""
    xi = np.asarray(xi, dtype=float)
    F = np.where(xi > 0.0, xi * (K + mu * np.asarray(xi_dot, dtype=float)), 0.0)
    return np.maximum(F, 0.0)


# ----------------------------------------------------------------------------------------
# GMB and EMC
# ----------------------------------------------------------------------------------------
def gmb_impulse(m_eff: float, m_P: float, xi_dot_minus: float, r_e: float) -> float:
    """Generalised impulse H = (1 + r_e) xi_dot^- / (1/m_eff + 1/m_P), N s."""
    return (1.0 + r_e) * xi_dot_minus / (1.0 / m_eff + 1.0 / m_P)


def gmb_jump(model, q, qd, v_P: float, side: int):
    """The GMB velocity jump at contact (eq. 9-11), SI.

    Parameters
    ----------
    model : SliderCrankModel
    q, qd : array_like
        Co-ordinates and their time derivatives (rad/s, m/s) at the impact instant.
    v_P : float
        P's velocity, m/s.
    side : {+1, -1}

    Returns
    -------
    dqd : ndarray
        Jump of qdot (rad/s, m/s).
    dv_P : float
        Jump of P's velocity, m/s.
    H : float
        The impulse, N s.
    """
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    JB = model.J_B(q)
    MinvJ = np.linalg.solve(model.M_hat(q), JB)
    m_eff = 1.0 / float(JB @ MinvJ)
    xi_dot = side * (float(JB @ qd) - v_P)
    H = gmb_impulse(m_eff, model.rig.free_slider_mass, xi_dot, model.rig.restitution)
    return -side * MinvJ * H, side * H / model.rig.free_slider_mass, H


def emc_effective_mass(model, q, qd) -> float:
    """Effective mass of the whole mechanism at B from its kinetic energy (eq. 19), kg:
    ``m_f = qdot^T Mhat qdot / xdot_B^2``."""
    qd = np.asarray(qd, float)
    xdB = float(model.J_B(q) @ qd)
    return float(qd @ model.M_hat(q) @ qd) / xdB**2
