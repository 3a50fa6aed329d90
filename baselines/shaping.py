"""Input shapers (ZV, ZVD) for the flexible modes of the rod.

A shaper is a train of impulses ``(amplitudes A_i, times t_i)`` with ``sum A_i = 1``; convolving a
command with it cancels the residual vibration of a linear oscillator of natural frequency
``omega`` (rad/tau) and damping ratio ``zeta`` (Singer & Seering 1990):

* ZV (zero vibration), 2 impulses over half a damped period;
* ZVD (zero vibration and derivative), 3 impulses over one damped period, robust to a frequency
  error (zero slope of the residual vibration at the design frequency).

Shapers for several modes are convolved (:func:`convolve`).  ``vsc_shaped`` shapes the task's
reference theta_rm (the position reference model (47), the reward's): its command is::

    c(tau) = sum_i A_i theta_rm(tau + d - t_i)          (theta_rm = theta(0) for negative times)

the reference convolved with the shaper and led by ``d`` (tau).  The reference model is linear and
starts at rest, so ``c`` is the reference model driven by the shaped step ``theta(0) -> theta*``
with its impulses at ``t_i - d`` (:func:`shaped_step` on those times), started from the state the
earlier impulses have already given it at tau = 0 (:func:`shaped_reference_start`).  ``d = 0`` is
the causal shaper: it delays the reference by its mean ``sum A_i t_i`` (:func:`mean_delay`).
``d = sum A_i t_i`` centres it (the reference is known ahead: a fixed function of tau), so
``c - theta_rm`` is second order in the shaper's spread instead of first order in its delay
(docs/controllers.md, "Input shaping of the task's reference").  A time shift leaves the
cancellation as it is: a shaped command excites modes 1..k with no residual vibration either way.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np
from scipy.linalg import expm

from sc_gym.physics.params import ConfigError, positive_number

__all__ = ["zv", "zvd", "convolve", "shaper", "shaped_step", "mean_delay", "reference_step_state",
           "shaped_reference_start", "SHAPERS"]

SHAPERS = ("none", "zv", "zvd")

Shaper = Tuple[np.ndarray, np.ndarray]


def _check(omega: float, zeta: float) -> Tuple[float, float]:
    omega = positive_number("shaper frequency omega", omega, "rad/tau")
    zeta = float(zeta)
    if not (math.isfinite(zeta) and 0.0 <= zeta < 1.0):
        raise ConfigError(f"shaper damping ratio zeta = {zeta!r}: must be in [0, 1)")
    return omega, zeta


def zv(omega: float, zeta: float = 0.0) -> Shaper:
    """ZV shaper for a mode of frequency ``omega`` (rad/tau) and damping ratio ``zeta``.

    Returns ``(A, t)``: ``A = [1, K] / (1 + K)``, ``t = [0, pi / omega_d]`` with
    ``K = exp(-zeta pi / sqrt(1 - zeta^2))`` and ``omega_d = omega sqrt(1 - zeta^2)``.
    """
    omega, zeta = _check(omega, zeta)
    K = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    A = np.array([1.0, K]) / (1.0 + K)
    t = np.array([0.0, math.pi / wd])
    return A, t


def zvd(omega: float, zeta: float = 0.0) -> Shaper:
    """ZVD shaper: ``A = [1, 2K, K^2] / (1 + K)^2`` at ``t = [0, pi/omega_d, 2 pi/omega_d]``."""
    omega, zeta = _check(omega, zeta)
    K = math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))
    wd = omega * math.sqrt(1.0 - zeta * zeta)
    A = np.array([1.0, 2.0 * K, K * K]) / (1.0 + K) ** 2
    t = np.array([0.0, math.pi / wd, 2.0 * math.pi / wd])
    return A, t


def convolve(*shapers: Shaper) -> Shaper:
    """Convolution of shapers (one per mode): all pairwise products, sorted by time; impulses at
    the same instant (to 1e-12) are merged."""
    A = np.array([1.0])
    t = np.array([0.0])
    for Ai, ti in shapers:
        A = np.outer(A, np.asarray(Ai, float)).ravel()
        t = np.add.outer(t, np.asarray(ti, float)).ravel()
    order = np.argsort(t, kind="stable")
    A, t = A[order], t[order]
    outA, outt = [A[0]], [t[0]]
    for a, tt in zip(A[1:], t[1:]):
        if abs(tt - outt[-1]) <= 1e-12 * max(1.0, abs(tt)):
            outA[-1] += a
        else:
            outA.append(a)
            outt.append(tt)
    return np.array(outA), np.array(outt)


def shaper(kind: str, omegas: Sequence[float], zeta: float = 0.0) -> Shaper:
    """The ``kind`` shaper ("none", "zv" or "zvd") for every frequency in ``omegas`` (rad/tau),
    convolved."""
    if kind not in SHAPERS:
        raise ConfigError(f"shaper = {kind!r}: must be one of {list(SHAPERS)}")
    if kind == "none" or len(omegas) == 0:
        return np.array([1.0]), np.array([0.0])
    f = zv if kind == "zv" else zvd
    return convolve(*[f(w, zeta) for w in omegas])


def shaped_step(tau: float, start: float, target: float, A: np.ndarray, t: np.ndarray) -> float:
    """Value at ``tau`` of the step ``start -> target`` at tau = 0 convolved with the shaper."""
    out = start
    for a, ti in zip(A, t):
        if tau >= ti:
            out += a * (target - start)
    return out


def mean_delay(A: np.ndarray, t: np.ndarray) -> float:
    """The shaper's mean delay ``sum A_i t_i`` (tau): a slowly varying command shaped by it lags
    by this much, to first order."""
    return float(np.dot(np.asarray(A, float), np.asarray(t, float)))


def reference_step_state(s: float, a: Sequence[float], start: float, target: float) -> np.ndarray:
    """``[theta_rm, theta_rm', theta_rm'']`` (rad, rad/tau, rad/tau^2) of the position reference
    model (47), ``th''' = -a2 th'' - a1 th' - a0 (th - target)``, a time ``s`` (tau) after it
    leaves ``start`` at rest at tau = 0, in closed form (matrix exponential); ``start`` at rest
    for ``s <= 0``.

    Parameters
    ----------
    s : float
        Time since the reference's start (tau).
    a : sequence of 3 floats
        ``[a0, a1, a2]`` of (47) (1/tau^3, 1/tau^2, 1/tau).
    start, target : float
        theta(0) and theta* (rad).
    """
    a = np.asarray(a, float)
    if a.shape != (3,):
        raise ConfigError(f"reference coefficients a = {a!r}: need the 3 of the position model (47)")
    if s <= 0.0:
        return np.array([float(start), 0.0, 0.0])
    F = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-a[0], -a[1], -a[2]]])
    return np.array([target, 0.0, 0.0]) + expm(F * float(s)) @ np.array([start - target, 0.0, 0.0])


def shaped_reference_start(A: np.ndarray, t_rel: np.ndarray, a: Sequence[float], start: float,
                           target: float) -> np.ndarray:
    """State ``[c, c', c'']`` at tau = 0 of the shaped command ``c(tau) = sum_i A_i theta_rm(tau -
    t_rel_i)`` with ``t_rel_i = t_i - d`` (tau): the impulses before tau = 0 have already moved it
    (all zero but ``c = start`` for a causal shaper, ``d = 0``)."""
    out = np.zeros(3)
    for ai, ti in zip(np.asarray(A, float), np.asarray(t_rel, float)):
        out += ai * reference_step_state(-float(ti), a, start, target)
    return out
