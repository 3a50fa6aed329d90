"""PID on the crank angle and PI on the crank speed (beyond the paper).

Both track the paper's reference model (47)/(46) of the scenario (so they see the same reference as
the VSC) and read the exact plant state (no derivative filter is needed: theta' is measured).

* ``pid`` (position): ``e = theta_rm - theta``, ``U = kp e + ki z + kd e'`` with
  ``z = int e dtau``.
* ``pid_speed`` (speed): ``e_w = omega_rm - theta'``, ``U = kp e_w + ki z`` with ``z = int e_w dtau``.

Default gains (``configs/controllers.yaml``) are designed, not typed in: on the rigid-crank
approximation ``theta'' = b U`` with ``b = A1 Qhat / omega_ref^2`` of the nominal model, taken as
the geometric mean of b over a crank revolution (b varies about 4x with theta on this rig), the
closed loop has poles at ``-omega_c`` and ``omega_c (-zeta_c +- j sqrt(1 - zeta_c^2))`` (PID) or
``omega_c (-zeta_c +- j sqrt(1 - zeta_c^2))`` (PI), ``omega_c`` = ``bandwidth`` in rad/tau.
Explicit ``kp``, ``ki``, ``kd`` override the design.

Anti-windup: conditional integration. While the applied current sits at the limit the controller
was made for, z is frozen whenever integrating e would push the demand further past the limit.
"""

from __future__ import annotations

import math

import numpy as np

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.params import ConfigError

from baselines import vsc_kernels as F
from baselines import compiled as C
from .antiwindup import conditional_rate, limit_value
from .base import TrackingController, check_positive

__all__ = ["PID", "PISpeed", "mean_input_gain"]


def mean_input_gain(model: SliderCrankModel, n: int = 72) -> float:
    """Geometric mean over a revolution of b(theta) = A1 Qhat / omega_ref^2 at rest, g = 0
    (rad/tau^2 per A)."""
    z = np.zeros(model.n_q)
    bs = []
    for th in np.linspace(0.0, 2.0 * math.pi, n, endpoint=False):
        q = z.copy()
        q[0] = th
        bq, _ = F.theta_terms(q, z, model.n_q, model.omega_ref, model.kernel_args)
        bs.append(bq)
    return float(np.exp(np.mean(np.log(bs))))


def _gain(name, cname, v):
    if v is None:
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ConfigError(f"controller '{cname}' gain {name} = {v!r}: must be a finite number >= 0") from None
    if not (math.isfinite(x) and x >= 0):
        raise ConfigError(f"controller '{cname}' gain {name} = {v!r}: must be a finite number >= 0")
    return x


def _design(name, bandwidth, zeta_c):
    check_positive(f"controller '{name}'", bandwidth=bandwidth, zeta=zeta_c)


class PID(TrackingController):
    """PID position tracking of the reference model (47); states ``[theta_rm, theta_rm',
    theta_rm'', z]``.  Anti-windup: ``derivative`` freezes z while ``u_applied`` is at
    ``current_limit`` with the same sign as ki e (integrating would push further into the limit)."""

    task = "position"
    n_states = 4
    state_names = ["theta_rm", "dtheta_rm", "ddtheta_rm", "z"]

    def __init__(self, name, model, target, *, reference, bandwidth, zeta, kp, ki, kd, current_limit,
                 description=""):
        _design(name, bandwidth, zeta)
        super().__init__(name, model, "position", target, reference, current_limit, description)
        self.b = mean_input_gain(model)
        w = float(bandwidth)
        kp, ki, kd = _gain("kp", name, kp), _gain("ki", name, ki), _gain("kd", name, kd)
        self.kp = (1 + 2 * zeta) * w * w / self.b if kp is None else kp
        self.ki = w**3 / self.b if ki is None else ki
        self.kd = (1 + 2 * zeta) * w / self.b if kd is None else kd
        self.gains = dict(kp=self.kp, ki=self.ki, kd=self.kd)

    def initial_state(self, plant):
        return np.array([plant.q[0], 0.0, 0.0, 0.0])

    def derivative(self, tau, xc, plant, u_applied):
        dz = conditional_rate(xc[0] - plant.q[0], u_applied, self.ki, limit_value(self.current_limit))
        return np.array(self.reference.derivative(xc, self.target) + [dz])

    def current(self, tau, xc, plant):
        e = xc[0] - plant.q[0]
        de = xc[1] - plant.dq[0]
        return self.kp * e + self.ki * xc[3] + self.kd * de

    def compiled(self) -> C.CompiledLaw:
        """The compiled law (:mod:`baselines.compiled`, ``LAW_PID``)."""
        cp = np.zeros(C.N_PID)
        cp[C.PID_KP], cp[C.PID_KI], cp[C.PID_KD] = self.kp, self.ki, self.kd
        cp[C.PID_LIMIT] = limit_value(self.current_limit)
        cp[C.PID_TARGET] = self.target
        cp[C.PID_A0], cp[C.PID_A1], cp[C.PID_A2] = self.reference.a
        args = self.model.kernel_args
        return C.make_law(C.LAW_PID, cp, np.zeros(1), np.zeros((1, 1)), args, args, self.n_states, 3,
                          self.reference.a, self.target)

    def __repr__(self):
        return f"<{self.name}: PID kp={self.kp:.4g} ki={self.ki:.4g} kd={self.kd:.4g}>"


class PISpeed(TrackingController):
    """PI speed tracking of the reference model (46); states ``[omega_rm, omega_rm', z]``.
    Anti-windup: ``derivative`` freezes z while ``u_applied`` is at ``current_limit`` with the same
    sign as ki e_w."""

    task = "speed"
    n_states = 3
    state_names = ["omega_rm", "domega_rm", "z"]

    def __init__(self, name, model, target, *, reference, bandwidth, zeta, kp, ki, current_limit, description=""):
        _design(name, bandwidth, zeta)
        super().__init__(name, model, "speed", target, reference, current_limit, description)
        self.b = mean_input_gain(model)
        w = float(bandwidth)
        kp, ki = _gain("kp", name, kp), _gain("ki", name, ki)
        self.kp = 2 * zeta * w / self.b if kp is None else kp
        self.ki = w * w / self.b if ki is None else ki
        self.gains = dict(kp=self.kp, ki=self.ki)

    def initial_state(self, plant):
        return np.array([plant.dq[0], 0.0, 0.0])

    def derivative(self, tau, xc, plant, u_applied):
        dz = conditional_rate(xc[0] - plant.dq[0], u_applied, self.ki, limit_value(self.current_limit))
        return np.array(self.reference.derivative(xc, self.target) + [dz])

    def current(self, tau, xc, plant):
        return self.kp * (xc[0] - plant.dq[0]) + self.ki * xc[2]

    def compiled(self) -> C.CompiledLaw:
        """The compiled law (:mod:`baselines.compiled`, ``LAW_PI_SPEED``)."""
        cp = np.zeros(C.N_PI)
        cp[C.PI_KP], cp[C.PI_KI] = self.kp, self.ki
        cp[C.PI_LIMIT] = limit_value(self.current_limit)
        cp[C.PI_TARGET] = self.target
        cp[C.PI_A0], cp[C.PI_A1] = self.reference.a
        args = self.model.kernel_args
        return C.make_law(C.LAW_PI_SPEED, cp, np.zeros(1), np.zeros((1, 1)), args, args, self.n_states, 2,
                          self.reference.a, self.target)

    def __repr__(self):
        return f"<{self.name}: PI kp={self.kp:.4g} ki={self.ki:.4g}>"
