"""Reference models of the paper (eq. 46, 47; docs/controllers.md), in tau units.

Speed (46), a second-order model driven by the desired speed ``theta'*``::

    w'' + (2 zr wr + lr) w' + c1 w = c1 theta'*

Position (47), a third-order model driven by the desired angle ``theta*``::

    th''' + (2 zr wr + lr) th'' + c1 th' + wr^2 lr th = wr^2 lr theta*

with ``zr = 0.707``, ``wr = 2.828``, ``lr = 2`` (the paper's) and the s-coefficient ``c1``:

* ``form = "printed"`` (default): ``c1 = 2 (zr wr lr + wr^2)``, exactly as the paper prints it in
  both (46) and (47).  (47) then has a slow real pole at about -0.81 kappa: its step is within 2 %
  at about 5.1 tau / kappa and within 0.1 % at about 8.8 tau / kappa.
* ``form = "factored"``: ``c1 = wr^2 + 2 zr wr lr``, i.e. (47) is ``(s + lr)(s^2 + 2 zr wr s + wr^2)``
  (a real pole at -lr and a pair of damping zr), what the paper most likely meant.  For (46) the
  same coefficient is used (so both models carry the same correction); it keeps unit DC gain.

The scenario's ``reference_time_scale`` kappa multiplies ``wr`` and ``lr`` (kappa = 1: the paper's
timing; the ``lab`` scenarios use kappa = 0.1).  Initial values: position ``th(0) = theta(0)``,
``th'(0) = th''(0) = 0``; speed ``w(0) = theta'(0)``, ``w'(0) = 0`` (read from the plant at
tau = 0 by the controller's ``initial_state``).

The reference models are states of the controllers and of the env's tracking reference (integrated
with the plant); this module fixes their coefficients.  The parameters (zeta_r, omega_nr, lambda_r)
are defined once, in ``configs/reference.yaml``; a controller may override them for its own reference
model (``baselines.make(..., zeta_r=...)``), the task's reference (the reward's) always uses the file's.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from sc_gym.physics.params import REFERENCE_FORMS, ConfigError, config_dir, positive_number, read_yaml

__all__ = ["ReferenceCoefficients", "reference_coefficients", "reference_parameters", "REFERENCE_PARAMETERS",
           "reference2_derivative", "reference3_derivative"]

#: names of the reference model's parameters, in configs/reference.yaml
REFERENCE_PARAMETERS = ("zeta_r", "omega_nr", "lambda_r")


@lru_cache(maxsize=1)
def _load_parameters() -> tuple:
    path = config_dir() / "reference.yaml"
    data = read_yaml(path, "reference-model")
    if set(data) != set(REFERENCE_PARAMETERS):
        raise ConfigError(f"{path} must hold exactly the fields {list(REFERENCE_PARAMETERS)}; "
                          f"got {sorted(data)}")
    return tuple((k, positive_number(f"{path.name} {k}", data[k])) for k in REFERENCE_PARAMETERS)


def reference_parameters() -> dict:
    """The reference model's parameters ``{zeta_r, omega_nr (rad/tau), lambda_r (rad/tau)}`` of
    ``configs/reference.yaml`` (the paper's 0.707, 2.828, 2), a fresh dict."""
    return dict(_load_parameters())


@dataclass(frozen=True)
class ReferenceCoefficients:
    """Coefficients of a reference model in tau units.

    ``order`` 2 (speed): ``w'' = -a[1] w' - a[0] (w - target)``.
    ``order`` 3 (position): ``th''' = -a[2] th'' - a[1] th' - a[0] (th - target)``.
    """

    order: int
    a: np.ndarray
    form: str
    kappa: float

    def poles(self) -> np.ndarray:
        """Roots of the characteristic polynomial (rad/tau)."""
        return np.roots(np.concatenate([[1.0], self.a[::-1]]))

    def denominator(self) -> np.ndarray:
        """Characteristic polynomial, highest power first (numerator = a[0]: unit DC gain)."""
        return np.concatenate([[1.0], self.a[::-1]])

    def derivative(self, x, target: float) -> list:
        """d/dtau of the model's states ``x`` (speed: ``[w, w']``; position: ``[th, th', th'']``)
        driven by ``target``."""
        a = self.a
        if self.order == 2:
            return [x[1], -a[1] * x[1] - a[0] * (x[0] - target)]
        return [x[1], x[2], -a[2] * x[2] - a[1] * x[1] - a[0] * (x[0] - target)]


def reference_coefficients(
    task: str,
    kappa: float = 1.0,
    form: str = "printed",
    zeta_r: float | None = None,
    omega_nr: float | None = None,
    lambda_r: float | None = None,
) -> ReferenceCoefficients:
    """Coefficients of the speed (46) or position (47) reference model.

    Parameters
    ----------
    task : {"position", "speed"}
    kappa : float
        ``reference_time_scale``; multiplies ``omega_nr`` and ``lambda_r``.
    form : {"printed", "factored"}
    zeta_r, omega_nr, lambda_r : float
        The model's parameters (omega_nr, lambda_r in rad/tau); None takes
        ``configs/reference.yaml``'s (the paper's).
    """
    par = reference_parameters()
    zeta_r = par["zeta_r"] if zeta_r is None else zeta_r
    omega_nr = par["omega_nr"] if omega_nr is None else omega_nr
    lambda_r = par["lambda_r"] if lambda_r is None else lambda_r
    if task not in ("position", "speed"):
        raise ConfigError(f"reference model task = {task!r}: must be 'position' or 'speed'")
    if form not in REFERENCE_FORMS:
        raise ConfigError(f"reference_form = {form!r}: must be one of {list(REFERENCE_FORMS)}")
    for name, v in (("reference_time_scale", kappa), ("omega_nr", omega_nr), ("lambda_r", lambda_r),
                    ("zeta_r", zeta_r)):
        positive_number(f"reference model {name}", v, numbers_only=True)
    wr = kappa * omega_nr
    lr = kappa * lambda_r
    zr = zeta_r
    c2 = 2.0 * zr * wr + lr
    c1 = 2.0 * (zr * wr * lr + wr * wr) if form == "printed" else wr * wr + 2.0 * zr * wr * lr
    if task == "speed":
        return ReferenceCoefficients(2, np.array([c1, c2]), form, float(kappa))
    c0 = wr * wr * lr
    return ReferenceCoefficients(3, np.array([c0, c1, c2]), form, float(kappa))


# ----------------------------------------------------------------------------------------
# compiled form (numba): the derivatives the env core and the compiled control laws integrate
# ----------------------------------------------------------------------------------------
@njit(cache=True, inline="always", error_model="numpy")
def reference3_derivative(xc, target, a0, a1, a2, out):
    """Position reference model (47): writes d/dtau of ``xc[0:3] = [th, th', th'']`` into
    ``out[0:3]`` (rad/tau^k), driven by ``target`` (rad)."""
    out[0] = xc[1]
    out[1] = xc[2]
    out[2] = -a2 * xc[2] - a1 * xc[1] - a0 * (xc[0] - target)


@njit(cache=True, inline="always", error_model="numpy")
def reference2_derivative(xc, target, a0, a1, out):
    """Speed reference model (46): writes d/dtau of ``xc[0:2] = [w, w']`` into ``out[0:2]``,
    driven by ``target`` (rad/tau)."""
    out[0] = xc[1]
    out[1] = -a1 * xc[1] - a0 * (xc[0] - target)
