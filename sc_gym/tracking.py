"""The env's reference generator and tracking error (gym-electric-motor style: a separate part).

The reference is the paper's reference model (46) for speed or (47) for position, with the
scenario's time scale kappa and form (coefficients from ``baselines.reference``).  Its states and
the error integral are integrated with the plant, in the controller-state convention of SPEC §5
(``n_states``, ``initial_state``, ``derivative``), so any integrator of ``sc_gym.simulate`` can
carry them.  Tau units throughout.

* position: states ``[theta_rm, theta_rm', theta_rm'', z_s]``, ``e = theta - theta_rm``,
  ``z_s = int e dtau``; ``theta_rm(0) = theta(0)``, ``theta_rm'(0) = theta_rm''(0) = 0``.
* speed: states ``[omega_rm, omega_rm', e, z_s]`` with ``e = int (theta' - omega_rm) dtau`` (eq. 44,
  an angle in rad) and ``z_s = int e dtau``; ``omega_rm(0) = theta'(0)``, ``omega_rm'(0) = 0``.
"""

from __future__ import annotations

import numpy as np

from baselines.reference import reference_coefficients

__all__ = ["TrackingReference", "CompositeStates"]


class TrackingReference:
    """Reference model plus tracking-error integrals of one task."""

    n_states = 4
    name = "tracking_reference"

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

    def derivative(self, tau, x, plant, u_applied) -> np.ndarray:
        if self.task == "position":
            return np.array(self.coef.derivative(x, self.target) + [plant.q[0] - x[0]])
        return np.array(self.coef.derivative(x, self.target) + [plant.dq[0] - x[0], x[2]])

    def current(self, tau, x, plant) -> float:  # a reference draws no current
        return 0.0

    def error(self, x, q, dq):
        """(e, e') of the task: rad and rad/tau."""
        if self.task == "position":
            return q[0] - x[0], dq[0] - x[1]
        return x[2], dq[0] - x[0]

    def reference_value(self, x) -> float:
        """theta_rm (rad) or omega_rm (rad/tau)."""
        return float(x[0])


class CompositeStates:
    """Several state-carrying parts (the reference, a base controller) integrated as one."""

    name = "composite"
    task = None

    def __init__(self, parts):
        self.parts = [p for p in parts if p is not None]
        self.sizes = [int(p.n_states) for p in self.parts]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.n_states = int(self.offsets[-1])

    def split(self, x):
        return [x[self.offsets[i]: self.offsets[i + 1]] for i in range(len(self.parts))]

    def initial_state(self, plant) -> np.ndarray:
        return np.concatenate([np.asarray(p.initial_state(plant), float).reshape(-1) for p in self.parts]
                              or [np.zeros(0)])

    def derivative(self, tau, x, plant, u_applied) -> np.ndarray:
        out = np.empty(self.n_states)
        for i, p in enumerate(self.parts):
            a, b = self.offsets[i], self.offsets[i + 1]
            if b > a:
                out[a:b] = p.derivative(tau, x[a:b], plant, u_applied)
        return out
