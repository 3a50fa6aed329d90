"""Model fidelity: the rod's axial force, its geometric stiffness, and the validity monitor (docs/fidelity.md).

The paper's reduced model (eq. 1-6) describes the rod's bending by assumed modes in the frame
of its chord, with the *linear* beam strain.  Such floating-frame models miss the coupling of
the rod's axial force with its bending: a rod in tension is stiffer in bending, a rod in
compression softer, and past the Euler load P_cr = pi^2 EI / l^2 it buckles.  In the
slider-crank the axial force comes from the inertia of the rod and of slider B and from the
impact force on B.  On the sc-gym rig (a slender strip, P_cr = 4.57 N) these forces are of the
order of P_cr already at moderate speeds, so the effect is first-order (``bench/fe_crosscheck.py``
shows the paper's model off by tens of percent against a geometrically exact FE model).

What ``axial_stiffening: true`` adds
------------------------------------
The g-equations gain the geometric stiffness ``K_G[N] g`` with::

    K_G[N]_ij = int_0^l N(x) psi_i'(x) psi_j'(x) dx,   psi_i = sin(i pi x / l),

the virtual work ``-int N w' dw' dx`` of the axial force N (tension > 0) through the
foreshortening of the bent rod.  N(x) is the axial force of the *rigid* rod (g = 0) moving with
the mechanism:

* the rod's distributed inertia: the acceleration of crank pin A along the chord, the
  centripetal term x phidot^2 of the rod's rotation, and (through the pin force at B) the rod's
  angular acceleration phidd;
* slider B: its inertia m_B xdd_B and the impact (contact) x-force F_Bx on it, transmitted by the
  pin at B; the pin force's component normal to the chord follows from the rod's moments about A;
* gravity along the rod (when the rig's ``gravity`` is non-zero).

Newton-Euler of the rod part [x, l] along the chord gives, with a_A1 = A''.e1 and F_B1 the pin
force's chord component, ``N(x) = F_B1 + rhoA (l - x)(g sin(phi) - a_A1) + rhoA phidot^2 (l^2 - x^2)/2``:
a quadratic in x, concave (so its minimum, the largest compression, is at an end), and affine
in the crank acceleration: ``N = N_0(theta, thetadot, F) + N_1(theta) thetadd``.  The
``N_1 thetadd`` part is moved into the acceleration solve (column theta of the g-rows gains
``K_G[N_1] g``), so the accelerations still come from one linear solve, exactly, without
iteration (``dynamics._solve_accel``).  M-hat itself stays the symmetric inertia of the kinetic
energy, so energies, GMB's m_B,eff and EMC's m_f are unchanged.  With the flag false (the
default, the paper's model) none of this is evaluated: the model is bit for bit the paper's.

What it neglects, and why this is the standard first-order correction
--------------------------------------------------------------------
* N is taken from the rigid-body motion (g = 0): the deflection's own effect on N (modal inertia
  along the chord, Coriolis terms, the shift of the pin forces) is dropped, i.e. terms of order
  g^2 in the g-equations;
* the matching reaction of the foreshortening on the rigid-body (theta) equation, again of order
  g^2 (and hence, with the flag on, the energy balance of eq. (5) holds only up to these terms);
* the impulsive axial force of a GMB jump (the jump uses M-hat only, docs/model.md);
* axial elasticity (the chord length is l), shear deformation and rotary inertia (Euler-Bernoulli),
  and large-deflection nonlinearity of the curvature (all in the FE cross-check, which bounds
  their joint effect).

Linearising the strain in floating-frame beam models loses exactly the quadratic axial-bending
term of the Green strain; Kane, Ryan and Banerjee (1987, J. Guidance 10(2)) showed that this
makes a spinning beam soften instead of stiffen.  The standard remedy (Banerjee and Dickens
1990; Wallrapp and Schwertassek 1991, "geometric stiffening") keeps the linear modes and adds
the geometric stiffness of the stress state of the reference motion, K_G = int N psi' psi' dx
with N from the inertia and applied loads of the rigid-body motion: the first term of an
expansion of the nonlinear strain energy in the elastic co-ordinates.  That is what is done here.
Past buckling (compressive N above the stiffened mode's load i^2 P_cr for mode i) the model
predicts exponential growth; ``simulate`` goes on, the validity monitor flags it.

The validity monitor
--------------------
Every :class:`~sc_gym.simulation.simulate.Trajectory` has ``axial_load_ratio`` (largest compressive |N| /
P_cr along the rod, per sample; N from the rigid-body kinematics at the sample, whatever the
flag) and ``deflection_ratio`` (||G|| / l).  :func:`validity_summary` and
:func:`validity_warnings` compare their maxima with the thresholds of ``configs/validity.yaml``
(defaults N/P_cr > 0.5, ||G||/l > 0.05); :func:`axial_load_ratio` gives the figure of one state
(for the env's ``info``).

Units: functions taking a model and a state in SI (rad/s, rad/s^2, N) say so; the
trajectory-level functions take tau-unit states like :func:`sc_gym.simulation.simulate`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional, Union

import numpy as np

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.dynamics import geometric_integrals as closed_form_integrals
from sc_gym.physics.params import ConfigError, config_dir, positive_number, read_yaml
from sc_gym.physics.terms import axial_coeffs

__all__ = [
    "VALIDITY_FIELDS",
    "load_validity_thresholds",
    "euler_load",
    "geometric_integrals",
    "axial_force_coefficients",
    "axial_force",
    "geometric_stiffness",
    "axial_load_ratio",
    "validity_warnings",
    "validity_summary",
    "ramp_profile",
]

#: the validity monitor's thresholds, each defined once in ``configs/validity.yaml``
VALIDITY_FIELDS = ("axial_load_ratio", "deflection_ratio")


def load_validity_thresholds(path: Union[str, Path, None] = None) -> dict:
    """Thresholds of the validity monitor: ``{"axial_load_ratio": .., "deflection_ratio": ..}``.

    Read from ``configs/validity.yaml``, which holds every field; a ``path`` given overrides the
    fields it holds.  Each must be a number > 0.
    """
    default = config_dir() / "validity.yaml"
    out = _read_thresholds(default)
    missing = sorted(set(VALIDITY_FIELDS) - set(out))
    if missing:
        raise ConfigError(f"validity thresholds {default}: missing field(s) {missing}")
    if path is not None:
        out.update(_read_thresholds(Path(path)))
    return out


def _read_thresholds(p: Path) -> dict:
    data = read_yaml(p, "validity thresholds")
    unknown = sorted(set(data) - set(VALIDITY_FIELDS))
    if unknown:
        raise ConfigError(f"validity thresholds {p}: unknown field(s) {unknown}; allowed {sorted(VALIDITY_FIELDS)}")
    out = {}
    for k, v in data.items():
        out[k] = positive_number(f"validity thresholds field '{k}'", v)
    return out


def _check_model(model) -> SliderCrankModel:
    if not isinstance(model, SliderCrankModel):
        raise ConfigError(f"model = {model!r}: must be a SliderCrankModel")
    return model


def euler_load(model: SliderCrankModel) -> float:
    """Euler buckling load of the pinned-pinned rod, P_cr = pi^2 EI / l^2 (N); mode i of the
    sine modes loses its stiffness at a uniform compression i^2 P_cr."""
    return _check_model(model).rig.P_cr


def geometric_integrals(model: SliderCrankModel) -> np.ndarray:
    """D_p[i, j] = int_0^l x^p psi_i' psi_j' dx for p = 0, 1, 2 (shape (3, n, n); 1/m, 1, m)."""
    m = _check_model(model)
    return closed_form_integrals(m.n_modes, m.rig.rod_length)


def axial_force_coefficients(model: SliderCrankModel, theta: float, dtheta: float, F_Bx: float = 0.0):
    """The axial force of the rigid rod, N(x) = N_0(x) + N_1(x) thetadd (tension > 0, N).

    Parameters (SI): crank angle ``theta`` (rad), speed ``dtheta`` (rad/s), x-force ``F_Bx`` (N)
    on slider B.  Returns ``(c, d)`` with ``N_0 = c[0] + c[1] x + c[2] x^2`` and
    ``N_1 = d[0] + d[1] x`` (x in m from the crank pin A along the chord; thetadd in rad/s^2).
    """
    m = _check_model(model)
    c0, c1, c2, d0, d1 = axial_coeffs(float(theta), float(dtheta), float(F_Bx), m.kernel_args[0])
    return np.array([c0, c1, c2]), np.array([d0, d1])


def axial_force(model: SliderCrankModel, x, theta: float, dtheta: float, ddtheta: float, F_Bx: float = 0.0) -> np.ndarray:
    """Axial force N(x) of the rigid rod (tension > 0, N) at chord distances ``x`` (m), SI state
    (rad, rad/s, rad/s^2) and x-force ``F_Bx`` (N) on slider B."""
    c, d = axial_force_coefficients(model, theta, dtheta, F_Bx)
    x = np.asarray(x, dtype=float)
    return c[0] + c[1] * x + c[2] * x * x + (d[0] + d[1] * x) * float(ddtheta)


def geometric_stiffness(model: SliderCrankModel, theta: float, dtheta: float, ddtheta: float, F_Bx: float = 0.0) -> np.ndarray:
    """K_G[N]_ij = int N psi_i' psi_j' dx (n x n, N/m) for the rigid-rod axial force of the SI
    state (rad, rad/s, rad/s^2) and the x-force ``F_Bx`` (N) on B."""
    c, d = axial_force_coefficients(model, theta, dtheta, F_Bx)
    D = geometric_integrals(model)
    coef = c + np.array([d[0], d[1], 0.0]) * float(ddtheta)
    return np.tensordot(coef, D, axes=1)


def axial_load_ratio(model: SliderCrankModel, q, dq, u: float = 0.0, F: float = 0.0, side: int = 1,
                     ddtheta: Optional[float] = None) -> float:
    """Largest compressive axial force along the rod over P_cr at one state (tau units, as
    :func:`sc_gym.simulation.simulate`): q (rad, m), dq (rad/tau, m/tau), current ``u`` (A), contact force
    ``F`` (N, >= 0) of P on B with P on B's ``side``.  theta'' comes from the acceleration solve
    (with the rig's ``axial_stiffening``) unless given (``ddtheta``, rad/tau^2: a prescribed crank).
    Returns 0 when the rod is in tension everywhere.
    """
    m = _check_model(model)
    w = m.omega_ref
    q = np.asarray(q, dtype=float).reshape(-1)
    qd = w * np.asarray(dq, dtype=float).reshape(-1)
    F_Bx = -float(side) * float(F)
    if ddtheta is None:
        thdd = float(m.accel(q, qd, float(u), F_Bx)[0])
    else:
        thdd = float(ddtheta) * w * w
    l = m.rig.rod_length
    N = axial_force(m, np.array([0.0, l]), q[0], qd[0], thdd, F_Bx)
    Nmin = float(N.min())
    return -Nmin / m.rig.P_cr if Nmin < 0.0 else 0.0


# ----------------------------------------------------------------------------------------
# trajectory-level figures
# ----------------------------------------------------------------------------------------
def _series(traj, name):
    v = getattr(traj, name, None)
    if v is None:
        raise ConfigError(f"{traj!r} has no '{name}': pass a sc_gym Trajectory")
    return np.asarray(v, dtype=float)


def _argmax(v: np.ndarray):
    if v.size == 0 or not np.any(np.isfinite(v)):
        return float("nan"), -1
    i = int(np.nanargmax(v))
    return float(v[i]), i


def validity_summary(traj, thresholds: Optional[dict] = None) -> dict:
    """Validity figures of a run (docs/fidelity.md) as a plain dict (JSON-friendly).

    Keys: ``max_axial_load_ratio`` (largest compressive |N| / P_cr over the run) and
    ``tau_at_max_axial_load_ratio``; ``max_deflection_ratio`` (max ||G|| / l) and
    ``tau_at_max_deflection_ratio``; the thresholds used (``axial_load_ratio_threshold``,
    ``deflection_ratio_threshold``, default ``configs/validity.yaml``); ``tau_above_axial_threshold``
    and ``tau_above_deflection_threshold`` (time in tau spent past each threshold: samples past it
    times their grid spacing; a short burst, e.g. the motor's reaction to an impact, shows as a
    small time); ``above_euler_load``
    (compression past P_cr: mode 1 of the model loses its stiffness); ``ok`` (no threshold
    exceeded) and ``warnings`` (list of str, see :func:`validity_warnings`).
    """
    th = dict(load_validity_thresholds()) if thresholds is None else {**load_validity_thresholds(), **thresholds}
    tau = _series(traj, "tau")
    ax, ia = _argmax(_series(traj, "axial_load_ratio"))
    de, idf = _argmax(_series(traj, "deflection_ratio"))
    dtau = np.gradient(tau) if tau.size > 1 else np.zeros_like(tau)
    out = {
        "max_axial_load_ratio": ax,
        "tau_at_max_axial_load_ratio": float(tau[ia]) if ia >= 0 else float("nan"),
        "max_deflection_ratio": de,
        "tau_at_max_deflection_ratio": float(tau[idf]) if idf >= 0 else float("nan"),
        "axial_load_ratio_threshold": float(th["axial_load_ratio"]),
        "deflection_ratio_threshold": float(th["deflection_ratio"]),
        "tau_above_axial_threshold": float(np.sum(dtau[_series(traj, "axial_load_ratio") > th["axial_load_ratio"]])),
        "tau_above_deflection_threshold": float(np.sum(dtau[_series(traj, "deflection_ratio") > th["deflection_ratio"]])),
        "above_euler_load": bool(ax > 1.0),
    }
    warns = []
    if not math.isfinite(ax) or ax > th["axial_load_ratio"]:
        msg = (f"axial compression of the rod reaches {ax:.3g} P_cr at tau = {out['tau_at_max_axial_load_ratio']:.4g} "
               f"(threshold {th['axial_load_ratio']:g} P_cr, exceeded for {out['tau_above_axial_threshold']:.3g} tau): "
               "the axial-bending coupling neglected by the paper's model is not small here")
        if ax > 1.0:
            msg += "; past the Euler load the model predicts buckling (exponential growth of mode 1)"
        warns.append(msg)
    if not math.isfinite(de) or de > th["deflection_ratio"]:
        warns.append(f"rod deflection reaches ||G|| = {de:.3g} l at tau = {out['tau_at_max_deflection_ratio']:.4g} "
                     f"(threshold {th['deflection_ratio']:g} l, exceeded for {out['tau_above_deflection_threshold']:.3g} tau): "
                     "outside linear (small-deflection) rod theory")
    out["ok"] = not warns
    out["warnings"] = warns
    return out


def validity_warnings(traj, thresholds: Optional[dict] = None) -> list:
    """Warnings (list of str, empty when fine) for a run whose validity figures exceed the
    thresholds (default ``configs/validity.yaml``: N/P_cr > 0.5, ||G||/l > 0.05)."""
    return validity_summary(traj, thresholds)["warnings"]


# ----------------------------------------------------------------------------------------
# prescribed motions
# ----------------------------------------------------------------------------------------
def ramp_profile(Omega: float = 0.25, T: float = 5.0):
    """The cross-check ramp of docs/fidelity.md as a ``theta_profile``: theta' rises as
    Omega (1 - cos(pi tau / T)) / 2 for tau < T, then stays at Omega (rad/tau); theta(0) = 0.

    The returned f(tau) -> (theta, theta', theta'') accepts a scalar or an array.
    """
    Omega = float(Omega)
    T = float(T)
    if not (math.isfinite(Omega) and math.isfinite(T) and T > 0):
        raise ConfigError(f"ramp_profile(Omega={Omega!r}, T={T!r}): Omega finite, T > 0")

    def f(tau):
        t = np.asarray(tau, dtype=float)
        s = np.sin(np.pi * t / T)
        c = np.cos(np.pi * t / T)
        early = t < T
        th = np.where(early, Omega * (t / 2 - T / (2 * np.pi) * s), Omega * (T / 2 + t - T))
        thp = np.where(early, Omega * (1 - c) / 2, Omega)
        thpp = np.where(early, Omega * np.pi / (2 * T) * s, 0.0)
        if th.ndim == 0:
            return float(th), float(thp), float(thpp)
        return th, thp, thpp

    return f
