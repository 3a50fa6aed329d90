"""The result of a simulation (docs/simulation.md): ``Trajectory`` and its sample grid."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional

import numpy as np

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.impact import ImpactEvent

__all__ = ["Trajectory", "grid_of"]


@dataclass
class Trajectory:
    """A simulated run sampled on the grid ``tau`` (docs/simulation.md).

    Attributes
    ----------
    tau : (N,) tau grid.
    q, dq : (N, n+1) co-ordinates [theta (rad), g (m)] and their tau-derivatives.
    u : (N,) current applied (A), after the limit; ``u_cmd`` the controller's demand.
    x_P, v_P : (N,) free slider position (m) and velocity (m/tau).
    F : (N,) contact force at the samples (N); a CFM contact is far shorter than the grid,
        see ``impacts[i].trace_F``.
    impacts : list of ImpactEvent.
    xc : (N, n_states) controller states.
    deflection_ratio : (N,) ||G|| / l.
    axial_load_ratio : (N,) largest compressive |N| / P_cr along the rod (docs/fidelity.md).
    """

    tau: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    x_P: np.ndarray
    v_P: np.ndarray
    F: np.ndarray
    impacts: List[ImpactEvent]
    xc: np.ndarray
    deflection_ratio: np.ndarray
    axial_load_ratio: np.ndarray
    impact: str = "none"
    integrator: str = "rk4"
    hold: str = "zoh"
    dt: float = 0.02
    side: Optional[int] = None
    current_limit: Optional[float] = None

    @property
    def theta(self) -> np.ndarray:
        return self.q[:, 0]

    @property
    def dtheta(self) -> np.ndarray:
        return self.dq[:, 0]

    @property
    def g(self) -> np.ndarray:
        return self.q[:, 1:]

    @property
    def G_norm(self) -> np.ndarray:
        """||G|| = sqrt(sum g_i^2) per sample, m."""
        return np.sqrt(np.sum(self.q[:, 1:] ** 2, axis=1))

    def energy(self, model: SliderCrankModel) -> np.ndarray:
        """Mechanical energy of the mechanism per sample (J; P's kinetic energy excluded)."""
        w = model.omega_ref
        return np.array([model.total_energy(q, w * dq) for q, dq in zip(self.q, self.dq)])

    def __repr__(self) -> str:
        return (
            f"Trajectory({len(self.tau)} samples to tau={self.tau[-1]:g}, impact={self.impact!r}, "
            f"integrator={self.integrator!r}, {len(self.impacts)} impact(s))"
        )


def grid_of(tau_end: float, dt: float) -> np.ndarray:
    """The sample grid 0, dt, 2 dt, ..., tau_end (a last shorter interval ends exactly at tau_end)."""
    n = int(math.floor(tau_end / dt + 1e-9))
    grid = np.arange(n + 1, dtype=float) * dt
    if abs(grid[-1] - tau_end) <= 1e-9 * dt:
        grid[-1] = tau_end
    elif grid[-1] < tau_end:
        grid = np.append(grid, tau_end)
    return grid
