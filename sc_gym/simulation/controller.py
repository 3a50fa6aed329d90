"""The controller protocol of docs/simulation.md (the python-control input/output-system convention) as the
physics layer sees it: the plant state a controller reads, the adapter for a plain callable, the
checked call of ``current``, the current limit, and the hook through which the controller library
(a higher layer) resolves a scenario's named controller.
"""

from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple, Optional

import numpy as np

from sc_gym.physics.params import ConfigError

__all__ = ["PlantState", "Stateless", "as_controller", "checked_current", "apply_limit",
           "register_controller_resolver", "resolve_controller"]


class PlantState(NamedTuple):
    """What a controller sees: tau, q (rad, m), dq (rad/tau, m/tau), x_P (m), v_P (m/tau), and
    ``u_prev`` (A), the current applied over the previous control step (0 at the start; the drive's
    own measurement, which a sampled-data law with a current-rate cost needs)."""

    tau: float
    q: np.ndarray
    dq: np.ndarray
    x_P: float
    v_P: float
    u_prev: float = 0.0

    @classmethod
    def from_vector(cls, tau: float, y: np.ndarray, u_prev: float = 0.0) -> "PlantState":
        """From the integrators' state vector ``y = [q (k), q' (k), x_P, v_P, I]`` (``sc_gym.physics.kernels``)
        and the previous step's applied current ``u_prev`` (A)."""
        k = (len(y) - 3) // 2
        return cls(float(tau), y[:k].copy(), y[k : 2 * k].copy(), float(y[2 * k]), float(y[2 * k + 1]),
                   float(u_prev))

    def vector(self) -> np.ndarray:
        """The integrators' state vector of this plant state (contact impulse I = 0)."""
        return np.concatenate([self.q, self.dq, [self.x_P, self.v_P, 0.0]]).astype(float)


class Stateless:
    """Adapter: a plain callable ``(tau, plant) -> amperes`` as a controller with no states."""

    n_states = 0
    task = None

    def __init__(self, fn: Callable):
        self._fn = fn
        self.name = getattr(fn, "__name__", "callable")

    def initial_state(self, plant: PlantState) -> np.ndarray:
        return np.zeros(0)

    def derivative(self, tau, xc, plant, u_applied) -> np.ndarray:
        return np.zeros(0)

    def current(self, tau, xc, plant) -> float:
        return self._fn(tau, plant)


def as_controller(controller) -> Optional[Any]:
    """A controller object from a controller, a plain callable or None (no input)."""
    if controller is None:
        return None
    if hasattr(controller, "current") and hasattr(controller, "n_states"):
        return controller
    if callable(controller):
        return Stateless(controller)
    raise ConfigError(
        f"controller = {controller!r}: must be a controller (n_states, initial_state, derivative, "
        "current), a callable (tau, plant) -> amperes, or None"
    )



def checked_current(ctrl, tau, xc, plant) -> float:
    """The controller's current as a finite float (A), or a clear ValueError."""
    u = ctrl.current(tau, xc, plant)
    try:
        u = float(u)
    except (TypeError, ValueError):
        raise ValueError(f"controller '{getattr(ctrl, 'name', ctrl)}' returned current {u!r} at tau = {tau:g}: "
                         "must be a real number (A)") from None
    if not math.isfinite(u):
        raise ValueError(f"controller '{getattr(ctrl, 'name', ctrl)}' returned current {u!r} at tau = {tau:g}: "
                         "must be finite (A)")
    return u


def apply_limit(u: float, limit: Optional[float]) -> float:
    if limit is None:
        return u
    return min(max(u, -limit), limit)


# ----------------------------------------------------------------------------------------
# the public entry point
# ----------------------------------------------------------------------------------------


# ----------------------------------------------------------------------------------------
# a scenario's named controller: resolved by the controller library, which registers itself
# ----------------------------------------------------------------------------------------
_RESOLVER: list = []  # at most one callable (name, model, scenario, current_limit) -> controller


def register_controller_resolver(resolver: Callable) -> None:
    """Register ``resolver(name, model, scenario=..., current_limit=...) -> controller`` for the
    scenarios' named controllers.  ``baselines`` registers ``baselines.make`` when it is imported
    (the physics layer never imports the controller layer)."""
    if not callable(resolver):
        raise ConfigError(f"controller resolver = {resolver!r}: must be callable")
    _RESOLVER[:] = [resolver]


def resolve_controller(name: str, model, scenario, current_limit):
    """The controller a scenario names, built by the registered resolver (``baselines.make``)."""
    if not _RESOLVER:
        raise ConfigError(
            f"scenario '{scenario.name}' names controller '{name}', but no controller library is loaded: "
            "`import baselines` (it registers itself), or pass controller= explicitly"
        )
    return _RESOLVER[0](name, model, scenario=scenario, current_limit=current_limit)
