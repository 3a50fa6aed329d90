"""Simulation of the slider-crank under a controller and impact (docs/simulation.md).

Two integrators sample the run on the grid tau = 0, dt, 2 dt, ..., tau_end:

* ``"reference"``: SciPy ``solve_ivp`` (DOP853, rtol 1e-10, atol 1e-12 per component) with event
  location for contact onset/offset and GMB jumps; independent Python impact code.
* ``"rk4"``: the fast path. Compiled fixed-step RK4 (``sc_gym.physics.kernels``) with contact onset and
  end located by root-finding on the step length inside the sub-step, sub-steps refined to 64
  per contact half-period while a CFM contact lasts.

Units at this boundary: ``q = [theta (rad), g (m)]``, ``dq = dq/dtau`` (rad/tau, m/tau),
``x_P`` (m), ``v_P = dx_P/dtau`` (m/tau), ``u`` (A), ``F`` (N), tau = omega_ref t.

Controllers follow the python-control input/output convention (docs/simulation.md): ``n_states``,
``initial_state(plant)``, ``derivative(tau, xc, plant, u_applied)`` and
``current(tau, xc, plant)``; their states are integrated with the plant by both integrators.
A plain callable ``(tau, plant) -> amperes`` is a stateless controller.

Prescribed crank motion (``theta_profile=f``, ``f(tau) -> (theta, theta', theta'')``; docs/fidelity.md):
theta follows f exactly and g, x_P, v_P are integrated with it (the g-rows of eq. 17);
``traj.u`` is the current the motor must supply (inverse dynamics from the theta-row).  The
reference integrator calls f at every right-hand-side and event evaluation.  The rk4 path calls
f once per run on a node grid of spacing substep/2 (the stage times of the regular sub-steps;
vectorised when f accepts an array and agrees with its scalar calls) and the compiled kernel
interpolates between nodes by quintic Hermite polynomials from (theta, theta', theta''),
exact at the nodes and O(h^6) between them (contact root-finding, refined contact sub-steps);
the grid samples hold f's own values.  An impact then meets a crank of infinite drive
stiffness: GMB gives H = (1 + r_e) m_P xi_dot^- and no jump of the mechanism's velocities (the
impulsive motor torque is not in ``traj.u``); CFM's force acts on B and, with
``axial_stiffening``, on the rod's bending through the axial force.

Validity figures (docs/fidelity.md): every Trajectory has ``deflection_ratio`` = ||G||/l and
``axial_load_ratio`` = the largest compressive axial force along the rod over P_cr, from the
rigid-body axial force at each sample (``sc_gym.physics.fidelity``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np

from sc_gym.simulation.controller import PlantState, as_controller, checked_current, resolve_controller
from sc_gym.physics.dynamics import SliderCrankModel, resolve_substep
from sc_gym.simulation.integrate_common import CrankProfile, drive
from sc_gym.simulation.integrate_reference import ReferenceRun
from sc_gym.simulation.integrate_rk4 import RK4Run, controller_rk4, impact_events
from sc_gym.physics.params import (
    HOLDS,
    IMPACT_MODELS,
    INTEGRATORS,
    ConfigError,
    Scenario,
    positive_number,
)
from sc_gym.simulation.trajectory import Trajectory, grid_of

__all__ = ["PlantState", "Trajectory", "simulate", "as_controller", "DEFAULT_SUBSTEP", "grid_of", "controller_rk4",
           "impact_events", "checked_current"]

#: largest RK4 sub-step in tau outside contact (the accuracy contract of docs/simulation.md holds with it)
DEFAULT_SUBSTEP = 0.005


def finite_vector(v, name: str, n_q: int) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1)
    if arr.shape[0] > n_q:
        raise ConfigError(f"{name} has {arr.shape[0]} entries; at most n_modes + 1 = {n_q} allowed")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name} = {arr.tolist()}: all entries must be finite")
    out = np.zeros(n_q)
    out[: arr.shape[0]] = arr
    return out





def simulate(
    model: SliderCrankModel,
    *,
    tau_end: Optional[float] = None,
    q0: Optional[Sequence[float]] = None,
    dq0: Optional[Sequence[float]] = None,
    impact: Optional[str] = None,
    controller=None,
    integrator: Optional[str] = None,
    dt: Optional[float] = None,
    hold: Optional[str] = None,
    scenario: Optional[Scenario] = None,
    x_P0: Optional[float] = None,
    side: Optional[int] = None,
    current_limit: Optional[float] = None,
    theta_profile: Optional[Callable] = None,
    substep: Optional[float] = None,
) -> Trajectory:
    """Simulate the mechanism on the grid tau = 0, dt, ..., tau_end.

    Every keyword left at None takes the scenario's value when ``scenario`` is given, else its
    fallback: ``tau_end`` required; ``q0``, ``dq0`` zeros; ``impact`` "none"; ``integrator``
    "rk4"; ``dt`` 0.02; ``hold`` "zoh" for rk4, "continuous" for reference; no current limit.
    A keyword given explicitly always wins.

    Parameters
    ----------
    model : SliderCrankModel
    tau_end : float
        End of the run, tau.
    q0, dq0 : array_like
        Initial [theta (rad), g (m)] and [theta' (rad/tau), g' (m/tau)]; shorter than n+1 is
        padded with zeros for the modes.
    impact : {"none", "gmb", "cfm", "cfm_emc"}
    controller : controller object, callable ``(tau, plant) -> A``, or None (no current)
    integrator : {"reference", "rk4"}
    dt : float
        Output grid and control interval, tau.
    hold : {"zoh", "continuous"}
        ``zoh``: the current is sampled at each grid instant and held; ``continuous``: evaluated
        at every right-hand-side call (reference integrator only).
    scenario : Scenario, optional
    x_P0 : float
        Initial position of P (m); with ``side`` required by any impact model.
    side : {+1, -1}
        P lies on B's +x (+1) or -x (-1) side.
    current_limit : float, optional
        Clip the applied current to +-limit (A).  A bare call applies none; a scenario applies
        its own (or the rig's rating where the scenario leaves it out).
    theta_profile : callable, optional
        ``f(tau) -> (theta, theta', theta'')``: the crank follows f exactly (inverse dynamics);
        ``traj.u`` is then the current the motor must supply.
    substep : float, optional
        rk4 only: the largest sub-step in tau (default ``DEFAULT_SUBSTEP``).

    Returns
    -------
    Trajectory
    """
    if not isinstance(model, SliderCrankModel):
        raise ConfigError(f"model = {model!r}: must be a SliderCrankModel")
    o = RunOptions.resolve(model, scenario, tau_end=tau_end, q0=q0, dq0=dq0, impact=impact, controller=controller,
                           integrator=integrator, dt=dt, hold=hold, x_P0=x_P0, side=side,
                           current_limit=current_limit, theta_profile=theta_profile, substep=substep)
    grid = grid_of(o.tau_end, o.dt)
    if o.integrator == "rk4":
        prof = o.profile.table(o.tau_end, o.substep) if o.profile is not None else None
        run = RK4Run(model, o.impact, o.side, o.ctrl, o.substep, prof)
    else:
        run = ReferenceRun(model, o.impact, o.side, o.ctrl, o.current_limit, o.hold == "continuous", o.profile)
    return drive(run, model, grid, o.q0, o.dq0, o.x_P0, o.ctrl, o.current_limit, o.impact, o.integrator, o.hold,
                 o.dt, o.side, o.profile)


@dataclass(frozen=True)
class RunOptions:
    """The keywords of :func:`simulate` resolved: explicit > scenario > fallback, each checked.

    ``q0``, ``dq0`` padded to n+1 (rad, m; rad/tau, m/tau), ``x_P0`` m, ``dt`` and ``substep`` tau,
    ``current_limit`` A or None, ``ctrl`` a protocol controller or None, ``profile`` a
    :class:`~sc_gym.simulation.integrate_common.CrankProfile` or None.
    """

    tau_end: float
    q0: np.ndarray
    dq0: np.ndarray
    impact: str
    integrator: str
    dt: float
    hold: str
    x_P0: float
    side: Optional[int]
    current_limit: Optional[float]
    ctrl: object
    profile: Optional[CrankProfile]
    substep: float

    @classmethod
    def resolve(cls, model, sc, *, tau_end, q0, dq0, impact, controller, integrator, dt, hold, x_P0, side,
                current_limit, theta_profile, substep) -> "RunOptions":
        """Resolve and check :func:`simulate`'s keywords against the scenario ``sc`` (or None)."""
        if sc is not None and not isinstance(sc, Scenario):
            raise ConfigError(f"scenario = {sc!r}: must be a Scenario (sc_gym.load_scenario(name))")

        def pick(value, field, fallback):  # explicit > scenario > fallback
            if value is not None:
                return value
            return getattr(sc, field) if sc is not None else fallback

        if tau_end is None and sc is None:
            raise ConfigError("tau_end is required (or pass scenario=)")
        tau_end = positive_number("tau_end", pick(tau_end, "tau_end", None))
        given = (q0 is not None and np.size(q0) > 0, dq0 is not None and np.size(dq0) > 0)
        q0 = finite_vector(q0 if q0 is not None else ([sc.theta0] if sc is not None else []), "q0", model.n_q)
        dq0 = finite_vector(dq0 if dq0 is not None else ([sc.dtheta0] if sc is not None else []), "dq0", model.n_q)
        impact = _one_of("impact", pick(impact, "impact", "none"), IMPACT_MODELS)
        integrator = _one_of("integrator", pick(integrator, "integrator", "rk4"), INTEGRATORS)
        dt = positive_number("dt", pick(dt, "control_dt", 0.02))
        if dt > tau_end:
            raise ConfigError(f"dt = {dt!r}: must be <= tau_end = {tau_end!r}")
        hold = _hold(hold, sc, integrator)
        x_P0, side = pick(x_P0, "x_P0", None), pick(side, "side", None)
        if current_limit is None and sc is not None:
            current_limit = sc.resolved_current_limit(model.rig)
        if current_limit is not None:
            current_limit = positive_number("current_limit", current_limit)
        profile = _profile(theta_profile, controller, q0, dq0, given) if theta_profile is not None else None
        if controller is None and sc is not None and sc.controller and profile is None:
            controller = resolve_controller(sc.controller, model, sc, current_limit)
        substep = resolve_substep(model, substep, DEFAULT_SUBSTEP)
        x_P0 = _impact_start(model, impact, q0, x_P0, side)
        return cls(tau_end, q0, dq0, impact, integrator, dt, hold, x_P0, side, current_limit,
                   as_controller(controller), profile, substep)


def _one_of(name: str, value, allowed) -> str:
    if value not in allowed:
        raise ConfigError(f"{name} = {value!r}: must be one of {list(allowed)}")
    return value


def _hold(hold, sc, integrator: str) -> str:
    """The hold: explicit, else the scenario's, else by integrator.  A scenario written for the
    reference integrator's continuous hold, run with integrator="rk4", gets rk4's only mode."""
    if hold is None:
        hold = sc.hold if sc is not None else None
        if hold is None or (hold == "continuous" and integrator == "rk4" and integrator != sc.integrator):
            hold = "zoh" if integrator == "rk4" else "continuous"
    _one_of("hold", hold, HOLDS)
    if hold == "continuous" and integrator == "rk4":
        raise ConfigError("hold = 'continuous' needs integrator = 'reference'; the rk4 path holds the current "
                          "over each dt (hold = 'zoh')")
    return hold


def _profile(theta_profile, controller, q0, dq0, given) -> CrankProfile:
    """The prescribed crank motion; sets q0[0], dq0[0] from it (a given start must agree)."""
    if controller is not None:
        raise ConfigError("theta_profile prescribes the crank's motion; controller must be None with it "
                          f"(got {controller!r})")
    profile = CrankProfile(theta_profile)
    th0, thp0, _ = profile(0.0)
    for g, name, val, ref in ((given[0], "q0[0]", q0[0], th0), (given[1], "dq0[0]", dq0[0], thp0)):
        if g and abs(val - ref) > 1e-9 * max(1.0, abs(ref)):
            raise ConfigError(f"{name} = {val!r} disagrees with theta_profile at tau = 0 ({ref!r}); "
                              "leave it out or make them equal")
    q0[0] = th0
    dq0[0] = thp0
    return profile


def _impact_start(model, impact: str, q0, x_P0, side) -> float:
    """P's start x_P0 (m), checked: an impact model needs x_P0 and side, and P on its side of B."""
    if impact == "none":
        return float(x_P0) if x_P0 is not None else 0.0
    if x_P0 is None or side is None:
        raise ConfigError(f"impact = {impact!r} needs x_P0 (m) and side (+1/-1), from the scenario or the call; "
                          f"got x_P0 = {x_P0!r}, side = {side!r}")
    if side not in (1, -1):
        raise ConfigError(f"side = {side!r}: must be +1 or -1")
    x_P0 = float(x_P0)
    if not math.isfinite(x_P0):
        raise ConfigError(f"x_P0 = {x_P0!r}: must be finite (m)")
    xi0 = side * (model.x_B(q0) - x_P0)
    if xi0 > 0:
        raise ConfigError(f"start in penetration: x_P0 = {x_P0!r} m puts P {xi0:.3g} m inside B "
                          f"(x_B(0) = {model.x_B(q0):.6g} m, side = {side}); P must start on its side of B")
    return x_P0
