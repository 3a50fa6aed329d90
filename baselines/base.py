"""What every classical controller shares (docs/simulation.md-6): its registry name and description, the
nominal model it is designed on, the target (theta* rad or theta'* rad/tau), the current limit it
designs for (A) and its reference model (46)/(47), and the gain check.

The protocol methods (``initial_state``, ``derivative``, ``current``, ``compiled``) are each
controller's own.
"""

from __future__ import annotations

from sc_gym.physics.params import positive_number
from sc_gym.physics.reference import reference_coefficients

__all__ = ["TrackingController", "check_positive"]


def check_positive(where: str, **values) -> None:
    """ConfigError unless every value is a finite number > 0 (no numeric strings: gains given in
    code); ``where`` names the owner, e.g. "controller 'pid'"."""
    for name, v in values.items():
        positive_number(f"{where} {name}", v, numbers_only=True)


class TrackingController:
    """Base of the reference-tracking controllers.

    Parameters
    ----------
    name : str
        Registry name (``vsc``, ``pid``, ...).
    model : SliderCrankModel
        The nominal model the controller is designed on (the plant may differ).
    task : {"position", "speed"}
    target : float
        theta* (rad) or theta'* (rad/tau).
    reference : dict
        ``kappa``, ``form`` (scenario fields) and ``zeta_r``, ``omega_nr``, ``lambda_r`` of the
        controller's reference model (``configs/reference.yaml`` unless overridden).
    current_limit : float or None
        The limit designed for (anti-windup), A.
    description : str
    """

    def __init__(self, name, model, task, target, reference: dict, current_limit, description: str):
        self.name = name
        self.description = description
        self.model = model
        self.task = task
        self.target = float(target)
        self.current_limit = current_limit
        self.reference = reference_coefficients(task, **reference)
