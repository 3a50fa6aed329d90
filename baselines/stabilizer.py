"""The paper's stabilizer (eq. 28-43): linearized model and pole-placement gain.

Near the desired angle the VSC makes ``s' = -(k/eps) s + S_d`` (30) inside the boundary layer,
where ``S_d`` is the stabilizer's input (28): ``U_s = S_d (A1 Qhat / omega^2)^-1`` (tau units).
With ``Delta e = theta - theta*`` (31), ``Delta g = g - g*`` (32) and the VSC relation
``s = Delta e' + 2 zeta omega_n Delta e + omega_n^2 z_s`` one gets (33), (34)::

    Delta e'  = -2 zeta omega_n Delta e + s - omega_n^2 z_s
    Delta e'' = omega_n^2 (4 zeta^2 - 1) Delta e + (-2 zeta omega_n - k/eps) s + 2 zeta omega_n^3 z_s + S_d

and the flexible rows of eq. (5) linearized at (theta*, g*, qdot = 0) (35)-(37), in tau units::

    Delta g'' = -M22^-1 (M21 Delta e'' + N21/w^2 Delta e + N22/w^2 Delta g + D21/w Delta e' + D22/w Delta g')

(``w = omega_ref``; ``N`` the position and ``D`` the velocity Jacobians of Nhat in SI; D vanishes
for the undamped rod, N21 without gravity).  Together with ``z_s' = Delta e`` this is eq. (38),
``X' = M_bar X + Q_bar S_d`` for ``X = (Delta e, s, Delta g, Delta g', z_s)``.  The Jacobians are
taken numerically from the model (central differences; Nhat is affine in g and quadratic in the
velocities at rest, so they are exact to rounding).  ``g*`` is the static deflection at theta*
(zero without gravity).

The zero dynamics (39)-(40) are ``det(M22 lambda^2 + D22/w lambda + N22/w^2) = 0``: the rod's
pinned-pinned modes ``+-j i^2`` in tau units on the nominal rig.
"""

from __future__ import annotations

import math
from typing import Sequence, Tuple

import numpy as np

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.params import ConfigError, positive_number

__all__ = ["equilibrium", "linearized_model", "stabilizer_gain", "paper_poles", "parse_poles", "zero_dynamics"]


def _check_gains(zeta, omega_n, k, eps):
    for name, v in (("zeta", zeta), ("omega_n", omega_n), ("k", k), ("eps", eps)):
        positive_number(f"VSC gain {name}", v)


def _nhat(model: SliderCrankModel, q, qd) -> np.ndarray:
    """N of the model a controller designs on (Nhat, with the geometric stiffness when the model has
    ``axial_stiffening``; SI)."""
    return model.effective_terms(q, qd)[1]


def equilibrium(model: SliderCrankModel, theta_star: float) -> np.ndarray:
    """q* = [theta*, g*]: the rod's static deflection g* at rest at theta* (Nhat_g = 0; g* = 0
    without gravity)."""
    n = model.n_modes
    q = np.zeros(model.n_q)
    q[0] = theta_star
    if n == 0:
        return q
    z = np.zeros(model.n_q)
    r = _nhat(model, q, z)[1:]
    if not np.any(r):
        return q
    h = 1e-6 * model.rig.rod_length
    Jg = np.empty((n, n))
    for j in range(n):
        qp, qm = q.copy(), q.copy()
        qp[1 + j] += h
        qm[1 + j] -= h
        Jg[:, j] = (_nhat(model, qp, z)[1:] - _nhat(model, qm, z)[1:]) / (2 * h)
    for _ in range(3):  # Nhat_g is affine in g at rest: one step is exact, the rest polish
        q[1:] -= np.linalg.solve(Jg, _nhat(model, q, z)[1:])
    return q


def jacobians(model: SliderCrankModel, qs: np.ndarray):
    """Position and velocity Jacobians of Nhat (SI) at (qs, 0) by central differences."""
    k = model.n_q
    z = np.zeros(k)
    Nq = np.empty((k, k))
    Nd = np.empty((k, k))
    l = model.rig.rod_length
    for j in range(k):
        h = 1e-6 if j == 0 else 1e-6 * l
        qp, qm = qs.copy(), qs.copy()
        qp[j] += h
        qm[j] -= h
        Nq[:, j] = (_nhat(model, qp, z) - _nhat(model, qm, z)) / (2 * h)
        hv = 1e-3 * model.omega_ref * (1.0 if j == 0 else l)
        vp, vm = z.copy(), z.copy()
        vp[j] += hv
        vm[j] -= hv
        Nd[:, j] = (_nhat(model, qs, vp) - _nhat(model, qs, vm)) / (2 * hv)
    return Nq, Nd


def linearized_model(
    model: SliderCrankModel,
    theta_star: float,
    zeta: float = 0.707,
    omega_n: float = 3.0,
    k: float = 3.0,
    eps: float = 0.5,
) -> Tuple[np.ndarray, np.ndarray]:
    """(M_bar, Q_bar) of eq. (38) for ``X = (Delta e, s, Delta g, Delta g', z_s)`` (tau units).

    Parameters
    ----------
    model : SliderCrankModel
        The nominal model (any n_modes >= 0); the state has 2 n + 3 entries.
    theta_star : float
        Desired crank angle (rad).
    zeta, omega_n, k, eps : float
        The VSC gains (the paper's 0.707, 3, 3, 0.5).

    Returns
    -------
    M_bar : (2n+3, 2n+3) ndarray
    Q_bar : (2n+3,) ndarray
    """
    if not isinstance(model, SliderCrankModel):
        raise ConfigError(f"model = {model!r}: must be a SliderCrankModel")
    try:
        theta_star = float(theta_star)
    except (TypeError, ValueError):
        raise ConfigError(f"theta_star = {theta_star!r}: must be a finite angle (rad)") from None
    if not math.isfinite(theta_star):
        raise ConfigError(f"theta_star = {theta_star!r}: must be a finite angle (rad)")
    _check_gains(zeta, omega_n, k, eps)
    zeta, omega_n, k, eps = float(zeta), float(omega_n), float(k), float(eps)
    n = model.n_modes
    N = 2 * n + 3
    w = model.omega_ref
    qs = equilibrium(model, theta_star)
    Mh = model.effective_terms(qs, np.zeros(model.n_q))[0]
    Nq, Nd = jacobians(model, qs)
    if not (np.all(np.isfinite(Mh)) and np.all(np.isfinite(Nq)) and np.all(np.isfinite(Nd))):
        raise ConfigError(f"theta_star = {theta_star!r}: the model cannot be linearized there (non-finite terms)")
    iE, iS, iZ = 0, 1, N - 1
    ig = slice(2, 2 + n)
    igd = slice(2 + n, 2 + 2 * n)
    r33 = np.zeros(N)  # Delta e' (33)
    r33[iE] = -2 * zeta * omega_n
    r33[iS] = 1.0
    r33[iZ] = -(omega_n**2)
    r34 = np.zeros(N)  # Delta e'' without S_d (34)
    r34[iE] = omega_n**2 * (4 * zeta**2 - 1)
    r34[iS] = -2 * zeta * omega_n - k / eps
    r34[iZ] = 2 * zeta * omega_n**3
    Mb = np.zeros((N, N))
    Qb = np.zeros(N)
    Mb[iE] = r33
    Mb[iS, iS] = -k / eps
    Qb[iS] = 1.0
    Mb[iZ, iE] = 1.0
    if n:
        M21 = Mh[1:, 0]
        M22 = Mh[1:, 1:]
        M22i = np.linalg.inv(M22)
        Mb[ig, igd] = np.eye(n)
        rows = np.outer(M21, r34)
        rows[:, iE] += Nq[1:, 0] / w**2
        rows[:, ig] += Nq[1:, 1:] / w**2
        rows += np.outer(Nd[1:, 0] / w, r33)
        rows[:, igd] += Nd[1:, 1:] / w
        Mb[igd] = -M22i @ rows
        Qb[igd] = -M22i @ M21
    return Mb, Qb


def zero_dynamics(model: SliderCrankModel, theta_star: float) -> np.ndarray:
    """Roots of det(M22 lambda^2 + D22/w lambda + N22/w^2) (eq. 40), tau units."""
    n = model.n_modes
    if n == 0:
        return np.zeros(0, complex)
    Mb, _ = linearized_model(model, theta_star)
    A = Mb[2 : 2 + 2 * n, 2 : 2 + 2 * n]
    return np.linalg.eigvals(A)


def paper_poles(model: SliderCrankModel, theta_star: float, zeta: float, omega_n: float, k: float, eps: float,
                mode_pole_real: float = -1.0) -> np.ndarray:
    """The paper's choice of closed-loop poles, generalised to any n_modes: ``-k/eps``,
    ``-zeta omega_n (1 +- j)`` and, for every flexible mode, ``mode_pole_real +- j omega_i`` with
    omega_i its zero-dynamics frequency.  With the paper's gains on this rig that is
    ``-6, -2.121 +- 2.121j, -1 +- j, -1 +- 4j`` (§5.2)."""
    if not (math.isfinite(mode_pole_real) and mode_pole_real < 0):
        raise ConfigError(f"stabilizer mode_pole_real = {mode_pole_real!r}: must be a finite number < 0")
    p = [-k / eps, complex(-zeta * omega_n, zeta * omega_n), complex(-zeta * omega_n, -zeta * omega_n)]
    zd = zero_dynamics(model, theta_star)
    freqs = np.sort(np.abs(zd.imag[zd.imag > 0]))
    for wi in freqs:
        p += [complex(mode_pole_real, wi), complex(mode_pole_real, -wi)]
    return np.array(p, dtype=complex)


def parse_poles(poles) -> np.ndarray:
    """Poles from numbers, strings ('-1+4j') or [re, im] pairs."""
    out = []
    if isinstance(poles, (str, bytes)) or not hasattr(poles, "__iter__"):
        raise ConfigError(f"poles = {poles!r}: must be a list of numbers, strings like '-1+4j' or [re, im] pairs")
    for p in poles:
        try:
            if isinstance(p, str):
                c = complex(p.replace(" ", ""))
            elif isinstance(p, (list, tuple)) and len(p) == 2:
                c = complex(float(p[0]), float(p[1]))
            else:
                c = complex(p)
        except (TypeError, ValueError):
            raise ConfigError(f"pole {p!r}: must be a number, a string like '-1+4j' or a [re, im] pair") from None
        out.append(c)
    return np.array(out, dtype=complex)


def _check_poles(poles: np.ndarray, n: int) -> None:
    if poles.shape != (n,):
        raise ConfigError(f"poles: {poles.size} given; the linearized model has {n} states, so {n} poles are needed")
    if not np.all(np.isfinite(poles)):
        raise ConfigError(f"poles = {poles.tolist()}: must be finite")
    bad = poles[poles.real >= 0]
    if bad.size:
        raise ConfigError(f"poles = {bad.tolist()}: must lie in the open left half plane (real part < 0)")
    for i in range(n):
        for j in range(i + 1, n):
            if abs(poles[i] - poles[j]) <= 1e-9 * max(1.0, abs(poles[i])):
                raise ConfigError(
                    f"poles: {poles[i]} is repeated; the stabilizer is single-input, so control.place needs "
                    "distinct poles"
                )
    for p in poles[np.abs(poles.imag) > 0]:
        if np.min(np.abs(poles - np.conj(p))) > 1e-9 * max(1.0, abs(p)):
            raise ConfigError(f"pole {p} has no complex-conjugate partner; complex poles come in pairs")


def _check_controllable(Mb: np.ndarray, Qb: np.ndarray) -> None:
    """PBH test at every eigenvalue of M_bar; a clear error names the uncontrollable ones."""
    N = Mb.shape[0]
    scale = np.linalg.norm(np.hstack([Mb, Qb[:, None]]), 2)
    bad = []
    for lam in np.linalg.eigvals(Mb):
        P = np.hstack([lam * np.eye(N) - Mb, Qb[:, None].astype(complex)])
        smin = np.linalg.svd(P, compute_uv=False)[-1]
        if smin <= 1e-10 * max(scale, 1.0):
            bad.append(complex(np.round(lam, 6)))
    if bad:
        raise ConfigError(
            f"the linearized model is not controllable from the stabilizer input: eigenvalue(s) {bad} of M_bar "
            "cannot be moved (a flexible mode does not couple to the crank at this theta*); choose another "
            "theta_star or leave the stabilizer out"
        )


def stabilizer_gain(M_bar: np.ndarray, Q_bar: np.ndarray, poles: Sequence) -> np.ndarray:
    """L of eq. (41)-(42): ``eig(M_bar - Q_bar L) = poles`` by ``control.place``.

    Parameters
    ----------
    M_bar : (N, N) array, Q_bar : (N,) array
        From :func:`linearized_model`.
    poles : sequence of N distinct complex numbers in the open left half plane, conjugates paired
        (numbers, strings like ``'-1+4j'`` or ``[re, im]`` pairs).

    Returns
    -------
    L : (N,) ndarray
    """
    import control

    Mb = np.asarray(M_bar, dtype=float)
    Qb = np.asarray(Q_bar, dtype=float).reshape(-1)
    N = Mb.shape[0]
    if Mb.shape != (N, N) or Qb.shape != (N,):
        raise ConfigError(f"M_bar {Mb.shape} and Q_bar {Qb.shape}: need an (N, N) matrix and an N-vector")
    P = parse_poles(poles)
    _check_poles(P, N)
    _check_controllable(Mb, Qb)
    L = np.asarray(control.place(Mb, Qb[:, None], P), dtype=float).reshape(-1)
    got = np.linalg.eigvals(Mb - np.outer(Qb, L))
    err = max(float(np.min(np.abs(got - p))) for p in P)
    if err > 1e-4 * max(1.0, float(np.max(np.abs(P)))):  # pragma: no cover - guard
        # (the closed loop of a single-input placement is far from normal: nearly coincident
        # poles make its eigenvalues sensitive; well separated poles are placed to ~1e-9)
        raise ConfigError(f"control.place could not place the poles accurately (got {got}); the problem is ill-conditioned")
    return L
