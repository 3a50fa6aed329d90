"""The env's reference generator and tracking error (gym-electric-motor style: a separate part).

The reference is the paper's reference model (46) for speed or (47) for position, with the
scenario's time scale kappa and form (coefficients from ``sc_gym.physics.reference``).  The env core
integrates its states and the error integrals with the plant (``sc_gym.env.step``); this class
gives their coefficients, initial values and the tracking error.  Tau units throughout.

* position: states ``[theta_rm, theta_rm', theta_rm'', z_s]``, ``e = theta - theta_rm``,
  ``z_s = int e dtau``; ``theta_rm(0) = theta(0)``, ``theta_rm'(0) = theta_rm''(0) = 0``.
* speed: states ``[omega_rm, omega_rm', e, z_s]`` with ``e = int (theta' - omega_rm) dtau`` (eq. 44,
  an angle in rad) and ``z_s = int e dtau``; ``omega_rm(0) = theta'(0)``, ``omega_rm'(0) = 0``.
"""

from __future__ import annotations

import numpy as np

from sc_gym.physics.reference import reference_coefficients

__all__ = ["TrackingReference"]


class TrackingReference:
    """Reference model plus tracking-error integrals of one task."""

    def __init__(self, task: str, target: float, kappa: float = 1.0, form: str = "printed"):
        self.task = task
        self.target = float(target)
        self.coef = reference_coefficients(task, kappa, form)
        self.state_names = (["theta_rm", "dtheta_rm", "ddtheta_rm", "z_s"] if task == "position"
                            else ["omega_rm", "domega_rm", "e", "z_s"])

    def initial_state(self, plant) -> np.ndarray:
        x = np.zeros(4)
        x[0] = plant.q[0] if self.task == "position" else plant.dq[0]
        return x

    def error(self, x, q, dq):
        """(e, e') of the task: rad and rad/tau."""
        if self.task == "position":
            return q[0] - x[0], dq[0] - x[1]
        return x[2], dq[0] - x[0]
