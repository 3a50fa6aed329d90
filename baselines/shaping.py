"""Input shapers (ZV, ZVD) for the flexible modes of the rod.

A shaper is a train of impulses ``(amplitudes A_i, times t_i)`` with ``sum A_i = 1``; convolving a
command with it cancels the residual vibration of a linear oscillator of natural frequency
``omega`` (rad/tau) and damping ratio ``zeta`` (Singer & Seering 1990):

* ZV (zero vibration), 2 impulses over half a damped period;
* ZVD (zero vibration and derivative), 3 impulses over one damped period, robust to a frequency
  error (zero slope of the residual vibration at the design frequency).

Shapers for several modes are convolved (:func:`convolve`).  ``vsc_shaped`` applies the shaper
to the step command ``theta*`` that drives the position reference model (47); because the
reference model is linear this is the same as shaping its output.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

from sc_gym.physics.params import ConfigError, positive_number

__all__ = ["zv", "zvd", "convolve", "shaper", "shaped_step", "SHAPERS"]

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
