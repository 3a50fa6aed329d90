"""The evaluation's metrics (docs/agents.md): per episode, and their mean with a 95 % confidence interval.

Time integrals and RMS values weight every env step by its length dtau.
"""

from __future__ import annotations

import math

import numpy as np

from agents.evaluation.rollout import Episode, rollout

#: (key, label) of every metric of an episode, in metrics.csv's column order
METRICS = [
    ("cost", "episode cost (-return)"),
    ("rms_error", "RMS tracking error, rad"),
    ("final_error", "|final tracking error|, rad"),
    ("int_G2", "int ||G||^2 dtau, m^2 tau"),
    ("max_G", "max ||G||, m"),
    ("residual_G", "max ||G|| over the last 20 %, m"),
    ("rms_current", "RMS current, A"),
    ("peak_current", "peak |current|, A"),
    ("rms_current_rate", "RMS current change per step, A"),
    ("n_impacts", "impacts"),
    ("impulse", "first impact's impulse, N s"),
    ("peak_force", "first impact's peak force, N"),
    ("contact_dtau", "first impact's duration, tau"),
    ("success", "success"),
    ("diverged", "diverged"),
    ("max_deflection_ratio", "max ||G||/l"),
    ("max_axial_load_ratio", "max compressive N/P_cr"),
]


def _first_impact(ep: Episode) -> dict:
    """Impulse, peak force and duration of the episode's first impact (NaN without one)."""
    first = ep.impacts[0] if ep.impacts else None
    nan = float("nan")
    return {
        "impulse": first.impulse if first else nan,
        "peak_force": first.peak_force if first else nan,
        "contact_dtau": first.delta_tau if first else nan,
    }


def rms_current_rate(current) -> float:
    """RMS of the per-step change of the applied current U_k - U_{k-1}, A (U_{-1} = 0 A, the drive
    at rest at the reset, as v1's reward counts it); the chatter the v1 current-rate term prices."""
    du = np.diff(np.asarray(current, float), prepend=0.0)
    return float(np.sqrt(np.mean(du**2)))


def episode_metrics(ep: Episode) -> dict:
    """The docs/agents.md metrics of one episode (the keys of :data:`METRICS`, plus ``steps``)."""
    dt, e, G, u, ax = ep.dt, ep.tracking_error, ep.G_norm, ep.current, ep.axial_load_ratio
    tail = G[int(math.floor(0.8 * ep.steps)):]
    return {
        "cost": -ep.ret,
        "rms_error": float(np.sqrt(np.sum(dt * e**2) / np.sum(dt))),
        "final_error": float(abs(e[-1])),
        "int_G2": float(np.sum(dt * G**2)),
        "max_G": float(G.max()),
        "residual_G": float(tail.max()),
        "rms_current": float(np.sqrt(np.sum(dt * u**2) / np.sum(dt))),
        "peak_current": float(np.abs(u).max()),
        "rms_current_rate": rms_current_rate(u),
        "n_impacts": len(ep.impacts),
        **_first_impact(ep),
        "success": float(ep.success),
        "diverged": float(ep.terminated),
        "max_deflection_ratio": float(G.max() / ep.rod_length),
        "max_axial_load_ratio": float(np.nanmax(ax)) if np.any(np.isfinite(ax)) else float("nan"),
        "steps": ep.steps,
    }


def run_episode(env, policy, seed: int) -> dict:
    """Run one episode (:func:`agents.evaluation.rollout.rollout`) and return its metrics."""
    return episode_metrics(rollout(env, policy, seed))


def mean_ci(x) -> tuple:
    """Mean and half-width of the 95 % confidence interval (Student t), ignoring NaN."""
    from scipy import stats

    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), 0.0
    half = stats.t.ppf(0.975, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)
