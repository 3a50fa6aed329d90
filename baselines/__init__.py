"""Classical controllers (layer 2, on the physics): the paper's VSC and stabilizer and further
baselines, in the controller protocol of docs/simulation.md.

Public API::

    ctrl = baselines.make(name, model, scenario=None, current_limit=None, **gains)
    baselines.default_for(task)            # "vsc_stabilizer" | "vsc_speed"
    baselines.names(task=None)             # registered names
    M_bar, Q_bar = baselines.linearized_model(model, theta_star, zeta, omega_n, k, eps)
    L = baselines.stabilizer_gain(M_bar, Q_bar, poles)
    law = baselines.compiled_law(ctrl)    # numba form (baselines.compiled), None for vsc_shaped / user code

A controller has ``name``, ``task``, ``n_states``, ``state_names``, ``initial_state(plant)``,
``derivative(tau, xc, plant, u_applied)`` and ``current(tau, xc, plant)`` (amperes, before the
limit).  Default gains live in ``configs/controllers.yaml``; every gain is overridable by keyword.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Optional

import numpy as np

from sc_gym.simulation.controller import register_controller_resolver
from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.params import (
    ConfigError,
    Scenario,
    config_dir,
    load_scenario,
    positive_number,
    read_yaml,
    register_controller_names,
)
from sc_gym.physics.reference import (
    REFERENCE_PARAMETERS,
    reference_coefficients,
    reference_parameters,
)

from .compiled import CompiledLaw, compiled_law
from .lqr import LQR, LQRSpeed
from .mpc import MPC, MPCSpeed
from .pid import PID, PISpeed
from .shaping import shaper, zv, zvd
from .stabilizer import linearized_model, paper_poles, stabilizer_gain
from .vsc import VSC, rigid_model

__all__ = [
    "make",
    "default_for",
    "names",
    "describe",
    "needs_extra",
    "extra_missing",
    "linearized_model",
    "stabilizer_gain",
    "paper_poles",
    "reference_coefficients",
    "REGISTRY",
    "Entry",
    "default_gains",
    "VSC",
    "PID",
    "PISpeed",
    "LQR",
    "LQRSpeed",
    "MPC",
    "MPCSpeed",
    "zv",
    "zvd",
    "shaper",
    "rigid_model",
    "CompiledLaw",
    "compiled_law",
]

@dataclass(frozen=True)
class Entry:
    """A registered controller: its class, task, the sections of ``configs/controllers.yaml`` it
    reads (besides the reference model's ``configs/reference.yaml``), a one-line description and
    the fixed design choice of the name (``variant``: rigid design, stabilizer, shaping, weights) and
    the optional extra of the package it needs (``extra``: ``"oracle"`` for CasADi; "" for none)."""

    cls: type
    task: str
    sections: tuple
    description: str
    variant: str = ""
    extra: str = ""


#: name -> Entry; default gains live only in configs/controllers.yaml (and reference.yaml)
REGISTRY = {
    "vsc": Entry(VSC, "position", ("vsc",),
                 "paper's VSC (eq. 24-27) tracking the position reference (47); A1, Nhat of the nominal flexible model"),
    "vsc_stabilizer": Entry(VSC, "position", ("vsc", "stabilizer"),
                            "VSC plus the paper's pole-placement stabilizer (eq. 28-43) from tau >= tau_t", "stabilizer"),
    "stabilizer_from_start": Entry(VSC, "position", ("vsc", "stabilizer"),
                                   "VSC plus the stabilizer from tau = 0 (tau_t = 0; far from theta* the linearization "
                                   "is poor, expect a large transient)", "from_start"),
    "vsc_shaped": Entry(VSC, "position", ("vsc", "shaper"),
                        "VSC on the task's reference convolved with a ZV/ZVD shaper for the rod's first "
                        "pinned-pinned mode(s), centred (led by the shaper's mean delay)",
                        "shaped"),
    "vsc_rigid": Entry(VSC, "position", ("vsc",),
                       "VSC designed on the rigid-rod (n_modes = 0) model, applied to the flexible plant", "rigid"),
    "pid": Entry(PID, "position", ("pid",),
                 "PID on theta tracking the reference (47), designed on the rigid-crank approximation, anti-windup"),
    "lqr": Entry(LQR, "position", ("lqr",),
                 "LQR (control.lqr) on the plant linearized at rest, gain-scheduled over theta, rigid-model reference "
                 "feed-forward; weights bryson (default) or reward"),
    "lqr_reward": Entry(LQR, "position", ("lqr",),
                        "lqr with the v1 reward's weights (weights: reward; a sampled-data design with the previous "
                        "step's current as a state)", "reward"),
    "mpc": Entry(MPC, "position", ("mpc",),
                 "nonlinear real-time-iteration MPC on the nominal CasADi model (v1 cost, Riccati terminal cost, "
                 "soft CFM contact; needs the oracle extra, Python path only)", extra="oracle"),
    "vsc_speed": Entry(VSC, "speed", ("vsc",), "paper's speed VSC (eq. 44-45) tracking the speed reference (46)"),
    "vsc_speed_rigid": Entry(VSC, "speed", ("vsc",),
                             "speed VSC designed on the rigid-rod (n_modes = 0) model, applied to the flexible plant",
                             "rigid"),
    "pid_speed": Entry(PISpeed, "speed", ("pid_speed",), "PI on theta' tracking the speed reference (46), anti-windup"),
    "lqr_speed": Entry(LQRSpeed, "speed", ("lqr_speed",),
                       "LQR on the plant linearized along the constant-speed motion, with the modal states and the "
                       "angle error (the integral of the speed error), gain-scheduled over theta, rigid-model "
                       "feed-forward; weights reward (default) or bryson"),
    "lqr_speed_bryson": Entry(LQRSpeed, "speed", ("lqr_speed",), "lqr_speed with Bryson's weights (weights: bryson)",
                              "bryson"),
    "mpc_speed": Entry(MPCSpeed, "speed", ("mpc",),
                       "nonlinear real-time-iteration MPC of the speed task on the nominal CasADi model (as mpc)",
                       extra="oracle"),
}

_DEFAULTS = {"position": "vsc_stabilizer", "speed": "vsc_speed"}

#: the paper's stabilizer switch time, used when neither the call nor the scenario gives one
PAPER_TAU_SWITCH = 10.0


@lru_cache(maxsize=1)
def _load_yaml() -> dict:
    path = config_dir() / "controllers.yaml"
    data = read_yaml(path, "controller defaults")
    needed = {s for e in REGISTRY.values() for s in e.sections}
    missing = sorted(needed - set(data))
    if missing:
        raise ConfigError(f"{path}: missing section(s) {missing}")
    for sec, body in data.items():
        if not isinstance(body, dict):
            raise ConfigError(f"{path}: section '{sec}' must be a mapping of gains")
    return data


def names(task: Optional[str] = None) -> list:
    """Registered controller names (of one task, or all)."""
    if task is not None and task not in ("position", "speed"):
        raise ConfigError(f"task = {task!r}: must be 'position' or 'speed'")
    return [n for n, e in REGISTRY.items() if task is None or e.task == task]


def needs_extra(name: str) -> str:
    """The optional extra a controller needs (``"oracle"``: CasADi, ``pip install 'sc-gym[oracle]'``)
    or "" when it needs none."""
    _check_name(name)
    return REGISTRY[name].extra


def extra_missing(name: str) -> Optional[str]:
    """None when the controller can be built here, else a one-line reason naming the extra to install."""
    extra = needs_extra(name)
    if not extra:
        return None
    try:
        import casadi  # noqa: F401 - only whether it imports
    except ImportError:
        return f"needs CasADi (the '{extra}' extra: pip install 'sc-gym[{extra}]')"
    return None


def describe(name: str) -> str:
    """One-line description of a controller."""
    _check_name(name)
    return REGISTRY[name].description


def default_for(task: str) -> str:
    """The default (reference) controller of a task: ``vsc_stabilizer`` (position), ``vsc_speed``
    (speed)."""
    if task not in _DEFAULTS:
        raise ConfigError(f"task = {task!r}: must be 'position' or 'speed' (the 'free' task has no controller)")
    return _DEFAULTS[task]


def default_gains(name: str) -> dict:
    """The default gains of a controller: the reference model's (``configs/reference.yaml``) and a
    copy of its sections of ``configs/controllers.yaml``."""
    _check_name(name)
    data = _load_yaml()
    out = reference_parameters()
    for sec in REGISTRY[name].sections:
        out.update(copy.deepcopy(data[sec]))
    return out


def _check_name(name):
    if name not in REGISTRY:
        raise ConfigError(f"controller = {name!r}: unknown; known controllers are "
                          f"position {names('position')}, speed {names('speed')}")


def _is_real(value) -> bool:
    return (not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))
            and math.isfinite(value))


def _check_gain(name: str, gain: str, value, default) -> None:
    """A gain given to :func:`make` has its default's kind (a flag, a whole number, a real number;
    None where the default is None: designed, or the reference model's own value), or ConfigError
    naming the gain, its value and what is allowed.  Ranges are the designs' own checks; the
    few the designs leave open are checked here (docs/controllers.md)."""
    where = f"controller '{name}' gain {gain} = {value!r}"
    if isinstance(default, str):  # poles ('paper' or a list), shaper ('zv' | 'zvd'), shaper_lead: checked by the design
        return
    if isinstance(default, bool):
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f"{where}: must be True or False")
        return
    if value is None and (default is None or gain in REFERENCE_PARAMETERS):
        return
    none = " or None" if default is None or gain in REFERENCE_PARAMETERS else ""
    if gain == "shaper_modes":
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ConfigError(f"{where}: must be a whole number >= 1 (shape modes 1..shaper_modes)")
        return
    if not _is_real(value):
        raise ConfigError(f"{where}: must be a finite real number{none}")
    if gain == "mode_pole_real" and not value < 0:
        raise ConfigError(f"{where}: must be < 0 (the real part of the stabilizer's mode poles)")
    if gain == "shaper_zeta" and not 0 <= value < 1:
        raise ConfigError(f"{where}: must be in [0, 1) (a damping ratio)")


def make(name: str, model: SliderCrankModel, scenario=None, current_limit: Optional[float] = None, **gains):
    """Build a controller.

    Parameters
    ----------
    name : str
        One of :func:`names` (position: vsc, vsc_stabilizer, stabilizer_from_start, pid, lqr,
        lqr_reward, vsc_shaped, vsc_rigid; speed: vsc_speed, pid_speed, vsc_speed_rigid, lqr_speed,
        lqr_speed_bryson).
    model : SliderCrankModel
        The nominal model the controller is designed on (the plant may differ).
    scenario : Scenario or str, optional
        Gives theta* / theta'*, kappa, the reference form, tau_t and the limit; default the
        ``lab`` scenario of the controller's task.
    current_limit : float, optional
        The limit the controller designs for (anti-windup), A; default the scenario's.
    **gains
        Overrides of the defaults in ``configs/controllers.yaml``.
    """
    _check_name(name)
    if not isinstance(model, SliderCrankModel):
        raise ConfigError(f"model = {model!r}: must be a SliderCrankModel (sc_gym.SliderCrankModel(rig))")
    entry = REGISTRY[name]
    task = entry.task
    if scenario is None:
        scenario = load_scenario("lab", task=task)
    elif isinstance(scenario, str):
        scenario = load_scenario(scenario, task=task)
    elif not isinstance(scenario, Scenario):
        raise ConfigError(f"scenario = {scenario!r}: must be a Scenario, a scenario name or None")
    if scenario.task != task:
        raise ConfigError(f"controller '{name}' is for the {task} task; scenario '{scenario.name}' has task "
                          f"'{scenario.task}' (use one of {names(scenario.task) if scenario.task != 'free' else []})")
    if current_limit is None:
        current_limit = scenario.resolved_current_limit(model.rig)
    if current_limit is not None:
        current_limit = positive_number("current_limit", current_limit, "A; or None for no limit")
    p = default_gains(name)
    unknown = sorted(set(gains) - set(p))
    if unknown:
        raise ConfigError(f"controller '{name}': unknown gain(s) {unknown}; allowed: {sorted(p)}")
    for g, v in gains.items():
        _check_gain(name, g, v, p[g])
    p.update(gains)
    target = scenario.theta_star if task == "position" else scenario.dtheta_star
    reference = dict(kappa=scenario.reference_time_scale, form=scenario.reference_form,
                     **{k: p.pop(k) for k in REFERENCE_PARAMETERS})
    common = dict(reference=reference, current_limit=current_limit, description=entry.description)
    if entry.cls in (LQR, LQRSpeed):  # weights: reward prices the current rate per control step
        common["control_dt"] = scenario.control_dt
        if entry.variant:  # the name fixes the weighting
            if gains.get("weights", entry.variant) != entry.variant:
                raise ConfigError(f"controller '{name}' has weights = {entry.variant!r} by definition (got "
                                  f"{gains['weights']!r}); use '{name.rsplit('_', 1)[0]}' with weights=...")
            p["weights"] = entry.variant
    if entry.cls in (MPC, MPCSpeed) or entry.cls is LQRSpeed:  # auto options follow the scenario's impact model
        common["scenario_impact"] = scenario.impact
    if entry.cls is LQRSpeed:
        common["side"] = scenario.side if scenario.side is not None else 1.0
    if entry.cls is not VSC:
        return entry.cls(name, model, target, **p, **common)
    return _vsc(name, entry.variant, model, target, scenario, p, common)


def _vsc(name, variant, model, target, scenario, p, common) -> VSC:
    """A member of the VSC family: its variant fixes the design model (rigid), the stabilizer
    (its switch time) or the shaped command."""
    gains = {g: p.pop(g) for g in ("zeta", "omega_n", "k", "eps")}
    nominal = rigid_model(model) if variant == "rigid" else model
    options = {}
    if variant in ("stabilizer", "from_start"):
        ts = p.pop("tau_switch")
        if variant == "from_start":
            if ts not in (None, 0, 0.0):
                raise ConfigError(f"controller 'stabilizer_from_start' has tau_switch = 0 by definition (got "
                                  f"{ts!r}); use 'vsc_stabilizer' with tau_switch=...")
            ts = 0.0
        elif ts is None:
            ts = scenario.tau_switch if scenario.tau_switch is not None else PAPER_TAU_SWITCH
        options["stabilizer"] = dict(tau_switch=float(ts), poles=p.pop("poles"),
                                     mode_pole_real=float(p.pop("mode_pole_real")))
    elif variant == "shaped":
        kind = p.pop("shaper")
        if kind not in ("zv", "zvd"):
            raise ConfigError(f"controller 'vsc_shaped' shaper = {kind!r}: must be 'zv' or 'zvd'")
        options["shaping"] = dict(kind=kind, modes=int(p.pop("shaper_modes")), zeta=float(p.pop("shaper_zeta")),
                                  lead=p.pop("shaper_lead"))
    if p:  # pragma: no cover - every section key is consumed above
        raise ConfigError(f"controller '{name}': gains {sorted(p)} are not used")
    return VSC(name, nominal, scenario.task, target, **gains, **options, **common)


# the physics layer resolves a scenario's named controller through this library (it never imports it)
register_controller_resolver(make)
register_controller_names(names)  # a scenario's `controller:` is checked against these when it is loaded
