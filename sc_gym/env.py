"""``SliderCrankImpact-v0``: tracking control of the flexible slider-crank under impact.

## Description

A PM synchronous servo drives the crank of a slider-crank mechanism whose connecting rod is a
flexible spring-steel strip (Euler-Bernoulli, ``n_modes`` assumed modes; the paper's reduced model,
``sc_gym.dynamics``).  On its way slider B strikes a free slider P (impact model ``none``, ``gmb``,
``cfm`` or ``cfm_emc``).  The agent commands the motor current.  The task is the paper's: track
the crank angle from pi to 2 pi (``position``) or the crank speed to theta'* (``speed``) along the
paper's reference model, while keeping the rod's vibration ``||G||`` small.  The default ``lab``
scenario is the paper's task slowed to kappa = 0.1 so that the rod stays in the range of linear
rod theory (SPEC §7): tau_end = 100, control_dt = 0.1 (1000 steps), the drive's 20 A limit.

Time is the paper's dimensionless tau = omega_1 t (omega_1 = 79.894 rad/s on the documented rig).

## Action space

``Box(-1, 1, (1,), float32)``: the q-axis current demand as a fraction of the drive's current limit,
``U = a * current_limit`` (A), held over the control interval (zero-order hold).  The plant
saturates the current at the limit (the only clipping anywhere).  A non-finite action raises
``ValueError`` and leaves the state untouched.

## Observation space

``Box(-1, 1, (n,), float32)``.  ``env.unwrapped.observation_names`` lists the features:
``sin_theta``, ``cos_theta``, ``tau_frac`` (tau / tau_end) as they are, and every unbounded
feature x as ``tanh(x / scale)`` with its scale in ``configs/env.yaml``: the tracking error ``e``
and its rate ``de``, its integral ``z_s``, the crank speed ``dtheta``, the reference terms
(position: ``ref = theta_rm - theta*``, ``dref = theta_rm'``, ``ddref = theta_rm''``; speed:
``ref = omega_rm - theta'*``, ``dref = omega_rm'``), the modal co-ordinates ``g1..gn`` and rates
``dg1..dgn``, and the ``gap`` from B to P and B's ``closing_speed`` toward P.

## Rewards

Per step ``-dtau * [w_e (e/e_scale)^2 + w_G (||G||/G_scale)^2 + w_u (U/current_limit)^2]`` at the end of
the step, with ``e_scale = 0.05 rad``, ``G_scale = 0.003 m`` (1 % of l), ``w_e = w_G = 1``,
``w_u = 0.01``; the terms are in ``info["reward_terms"]``.  In the position task
``e = theta - theta_rm``; in the speed task e is the angle error of eq. (44).

## Starting state

theta(0), theta'(0) from the scenario (position: pi at rest; speed: 0 at rest), the rod undeflected,
P at rest at ``x_P0`` on its side of B.  With ``randomize=True`` every reset draws, from the env's
RNG, m_B, m_P and J within +-20 %, EI within +-10 %, r_e in [0.4, 0.8], x_P0 within +-0.01 m and
theta(0) within +-0.05 rad (the scenario's ``randomize_ranges``, or a dict given as ``randomize``).
Controllers and observation scales keep the nominal model; tau keeps the nominal omega_1.

## Episode end

Truncation at tau_end.  Termination on divergence: a non-finite state, ``||G|| > g_max``
(0.5 l) or ``|e| > e_max`` (2 pi); that step costs, besides its own (capped) cost, the largest
per-step cost ``c_max`` for every step left, so failing never pays.  ``info["success"]`` at the end:
no divergence and (position) ``|theta(tau_end) - theta*| <= 0.01 rad`` or (speed)
``|theta' - theta'*| <= 0.01 theta'*`` over the last 10 % of the episode.

## Arguments

``gymnasium.make("SliderCrankImpact-v0", task="position", impact="cfm", scenario="lab", rig=None,
control_dt=None, tau_end=None, randomize=False, render_mode=None)``

* ``task``: ``"position"`` or ``"speed"``.
* ``impact``: ``"none"``, ``"gmb"``, ``"cfm"``, ``"cfm_emc"``.
* ``scenario``: ``"lab"`` (default), ``"paper"`` (the paper's timing with the 20 A limit), another
  scenario name, or a ``Scenario``.
* ``rig``: a ``Rig``, a dict of rig overrides, or None (``configs/rig.yaml``).
* ``control_dt``, ``tau_end``: override the scenario's (tau).
* ``randomize``: False, True, or a dict of ranges.
* ``render_mode``: ``"rgb_array"`` or ``"human"``.

## Version History

* v0: initial version.
"""

from __future__ import annotations

import math
from typing import Any, Optional

import gymnasium as gym
import numpy as np
import yaml
from gymnasium import spaces

from . import _kernels as kern
from .dynamics import SliderCrankModel
from .params import IMPACT_MODELS, ConfigError, Rig, Scenario, config_dir, load_rig, load_scenario
from .simulate import DEFAULT_SUBSTEP, PlantState, _apply_limit, _grid, _RK4Run
from .tracking import CompositeStates, TrackingReference

__all__ = ["SliderCrankImpactEnv", "DEFAULT_RANDOMIZE_RANGES", "env_config"]

#: SPEC §7 defaults: relative (+-) spreads, or absolute [lo, hi] ranges
DEFAULT_RANDOMIZE_RANGES = {
    "slider_mass": 0.20,
    "free_slider_mass": 0.20,
    "crank_inertia": 0.20,
    "EI": 0.10,
    "restitution": [0.4, 0.8],
    "x_P0": 0.01,
    "theta0": 0.05,
}


def env_config() -> dict:
    """The env's settings (``configs/env.yaml``)."""
    with open(config_dir() / "env.yaml", "r", encoding="utf-8") as fh:
        return yaml.safe_load(fh)


class SliderCrankImpactEnv(gym.Env):
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def __init__(
        self,
        task: str = "position",
        impact: str = "cfm",
        scenario: Any = "lab",
        rig: Any = None,
        control_dt: Optional[float] = None,
        tau_end: Optional[float] = None,
        randomize: Any = False,
        render_mode: Optional[str] = None,
    ):
        if task not in ("position", "speed"):
            raise ConfigError(f"task = {task!r}: must be 'position' or 'speed'")
        if impact not in IMPACT_MODELS:
            raise ConfigError(f"impact = {impact!r}: must be one of {list(IMPACT_MODELS)}")
        if isinstance(scenario, str):
            sc = load_scenario(scenario, task=task)
        elif isinstance(scenario, Scenario):
            sc = scenario
        else:
            raise ConfigError(f"scenario = {scenario!r}: must be a scenario name or a Scenario")
        if sc.task != task:
            raise ConfigError(f"scenario '{sc.name}' is a {sc.task} task; the env was asked for task = {task!r}")
        if rig is None:
            rig = load_rig()
        elif isinstance(rig, dict):
            rig = load_rig(overrides=rig)
        elif not isinstance(rig, Rig):
            raise ConfigError(f"rig = {rig!r}: must be a Rig, a dict of rig overrides or None")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode = {render_mode!r}: must be one of {self.metadata['render_modes']} or None")
        self.task = task
        self.impact = impact
        self.scenario = sc
        self.rig = rig
        self.model = SliderCrankModel(rig)  # the nominal model (controllers, scales)
        self.render_mode = render_mode
        self.control_dt = float(sc.control_dt if control_dt is None else control_dt)
        self.tau_end = float(sc.tau_end if tau_end is None else tau_end)
        for name, v in (("control_dt", self.control_dt), ("tau_end", self.tau_end)):
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} = {v!r}: must be a finite number > 0 (tau)")
        if self.control_dt > self.tau_end:
            raise ConfigError(f"control_dt = {self.control_dt!r}: must be <= tau_end = {self.tau_end!r}")
        self.grid = _grid(self.tau_end, self.control_dt)
        self.n_steps = len(self.grid) - 1
        limit = sc.resolved_current_limit(rig)
        if limit is None:
            raise ConfigError(f"scenario '{sc.name}' has no current limit; the env scales its action by the limit "
                              "(use a scenario with current_limit set, e.g. 'lab' or 'paper')")
        self.current_limit = float(limit)
        if impact != "none" and (sc.x_P0 is None or sc.side is None):
            raise ConfigError(f"impact = {impact!r} needs x_P0 and side in scenario '{sc.name}'")
        self.side = int(sc.side) if sc.side is not None else 1
        self.target = float(sc.theta_star if task == "position" else sc.dtheta_star)
        self.randomize_ranges = self._ranges(randomize, sc)
        cfg = env_config()
        self._scales = cfg["observation_scales"]
        rw = cfg["reward"]
        self.e_scale, self.G_scale = float(rw["e_scale"]), float(rw["G_scale"])
        self.w_e, self.w_G, self.w_u = float(rw["w_e"]), float(rw["w_G"]), float(rw["w_u"])
        dv = cfg["divergence"]
        self.g_max = float(dv["g_max_over_l"]) * rig.rod_length
        self.e_max = float(dv["e_max"])
        self._success_cfg = cfg["success"]
        n = rig.n_modes
        names = ["sin_theta", "cos_theta", "tau_frac", "e", "de", "z_s", "dtheta", "ref", "dref"]
        if task == "position":
            names.append("ddref")
        names += [f"g{i}" for i in range(1, n + 1)] + [f"dg{i}" for i in range(1, n + 1)]
        names += ["gap", "closing_speed"]
        self.observation_names = names
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(len(names),), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._base = None
        self._renderer = None
        self._run = None
        self._done = False

    # ----------------------------------------------------------------------------------
    @staticmethod
    def _ranges(randomize, sc):
        if randomize is False or randomize is None:
            return None
        if randomize is True:
            return dict(sc.randomize_ranges or DEFAULT_RANDOMIZE_RANGES)
        if isinstance(randomize, dict):
            unknown = sorted(set(randomize) - set(DEFAULT_RANDOMIZE_RANGES))
            if unknown:
                raise ConfigError(f"randomize: unknown field(s) {unknown}; allowed {sorted(DEFAULT_RANDOMIZE_RANGES)}")
            return {**(sc.randomize_ranges or DEFAULT_RANDOMIZE_RANGES), **randomize}
        raise ConfigError(f"randomize = {randomize!r}: must be True, False or a dict of ranges")

    def _draw(self, name, nominal, relative=True):
        """Draw one randomized value: a pair is an absolute range; a number a spread around the
        nominal value, relative (+- fraction) or absolute (+- amount)."""
        spec = self.randomize_ranges.get(name)
        if spec is None:
            return nominal
        if isinstance(spec, (list, tuple)):
            return float(self.np_random.uniform(float(spec[0]), float(spec[1])))
        spread = float(spec) * (abs(nominal) if relative else 1.0)
        return float(nominal + self.np_random.uniform(-spread, spread))

    def attach_controller(self, controller) -> None:
        """Integrate a (base) controller's states with the plant from the next reset on.

        Used by :class:`sc_gym.wrappers.ResidualWrapper` and the evaluation harness; the env
        itself still takes its current from the action."""
        self._base = controller

    # ----------------------------------------------------------------------------------
    @property
    def plant_state(self) -> PlantState:
        """The exact plant state at the current instant (tau units)."""
        return self._run.plant(self.tau, self._y)

    @property
    def controller_state(self) -> np.ndarray:
        """States of the attached controller (empty without one)."""
        return self._xc[4:].copy()

    @property
    def reference_state(self) -> np.ndarray:
        return self._xc[:4].copy()

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        rig = self.rig
        sc = self.scenario
        theta0, x_P0 = sc.theta0, sc.x_P0
        if self.randomize_ranges is not None:
            EI_factor = self._draw("EI", 1.0)
            rig = rig.replace(
                slider_mass=self._draw("slider_mass", rig.slider_mass),
                free_slider_mass=self._draw("free_slider_mass", rig.free_slider_mass),
                crank_inertia=self._draw("crank_inertia", rig.crank_inertia),
                rod_youngs_modulus=rig.rod_youngs_modulus * EI_factor,
                restitution=self._draw("restitution", rig.restitution),
            )
            theta0 = self._draw("theta0", theta0, relative=False)
            if x_P0 is not None:
                x_P0 = self._draw("x_P0", x_P0, relative=False)
        self.plant_rig = rig
        self.plant_model = SliderCrankModel(rig, omega_ref=self.model.omega_ref)
        k = self.plant_model.n_q
        y = np.zeros(2 * k + 3)
        y[0] = theta0
        y[k] = sc.dtheta0
        y[2 * k] = x_P0 if x_P0 is not None else 0.0
        if self.impact != "none":
            xi0 = self.side * (self.plant_model.x_B(y[:k]) - y[2 * k])
            if xi0 > 0:
                raise ConfigError(f"reset: x_P0 = {y[2 * k]!r} m starts P inside B (penetration {xi0:.3g} m)")
        self._tracker = TrackingReference(self.task, self.target, sc.reference_time_scale, sc.reference_form)
        self._states = CompositeStates([self._tracker, self._base])
        self._run = _RK4Run(self.plant_model, self.impact, self.side, self._states, DEFAULT_SUBSTEP)
        self._y = y
        self._k = 0
        self.tau = 0.0
        self._xc = self._states.initial_state(self._run.plant(0.0, y))
        self._n_events = 0
        self._dtheta_tail = []
        self._done = False
        obs = self._observation()
        info = self._info(0.0, 0.0, [], None)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self._run is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended (terminated or truncated); call reset() before step()")
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (1,):
            raise ValueError(f"action = {action!r}: must hold one number (shape (1,))")
        if not np.isfinite(a[0]):
            raise ValueError(f"action = {action!r}: must be finite (the state was not changed)")
        u_cmd = float(a[0]) * self.current_limit
        u = _apply_limit(u_cmd, self.current_limit)
        t0, t1 = self.grid[self._k], self.grid[self._k + 1]
        dtau = t1 - t0
        diverged = False
        try:
            y, xc = self._run.interval(t0, t1, self._y.copy(), self._xc.copy(), u)
        except RuntimeError:
            y, xc, diverged = self._y, self._xc, True
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(xc))):
            diverged = True
        if not diverged:
            self._y, self._xc = y, xc
        self._k += 1
        self.tau = float(t1)
        new_events = self._run.events[self._n_events:]
        self._n_events = len(self._run.events)
        e, _ = self._tracker.error(self._xc[:4], self._y[: self.plant_model.n_q], self._y[self.plant_model.n_q:])
        G = float(np.linalg.norm(self._y[1: self.plant_model.n_q]))
        diverged = diverged or G > self.g_max or abs(e) > self.e_max
        terms = {  # a diverged step's own terms are capped at e_max, g_max
            "tracking": -dtau * self.w_e * (min(abs(float(e)), self.e_max) / self.e_scale) ** 2,
            "vibration": -dtau * self.w_G * (min(G, self.g_max) / self.G_scale) ** 2,
            "current": -dtau * self.w_u * (u / self.current_limit) ** 2,
        }
        reward = sum(terms.values())
        steps_left = self.n_steps - self._k
        if diverged:
            terms["divergence"] = -steps_left * self.c_max(dtau)
            reward += terms["divergence"]
        truncated = (not diverged) and self._k >= self.n_steps
        if self.task == "speed" and self._k >= 0.9 * self.n_steps:
            self._dtheta_tail.append(float(self._y[self.plant_model.n_q]))
        obs = self._observation()
        info = self._info(u, u_cmd, new_events, terms)
        self._done = diverged or truncated
        if diverged or truncated:
            info["success"] = bool((not diverged) and self._success())
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(diverged), bool(truncated), info

    def c_max(self, dtau: Optional[float] = None) -> float:
        """The largest per-step cost of a non-diverged step."""
        dtau = self.control_dt if dtau is None else dtau
        return dtau * (self.w_e * (self.e_max / self.e_scale) ** 2 + self.w_G * (self.g_max / self.G_scale) ** 2
                       + self.w_u)

    def _success(self) -> bool:
        if self.task == "position":
            return abs(self._y[0] - self.target) <= self._success_cfg["position_tol"]
        tail = np.asarray(self._dtheta_tail)
        return bool(tail.size) and bool(np.all(np.abs(tail - self.target) <= self._success_cfg["speed_rel_tol"] * abs(self.target)))

    # ----------------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        sc = self._scales
        k = self.plant_model.n_q
        y, x = self._y, self._xc
        q, dq = y[:k], y[k: 2 * k]
        e, de = self._tracker.error(x[:4], q, dq)
        feats = [math.sin(q[0]), math.cos(q[0]), self.tau / self.tau_end]
        raw = [(e, sc["e"]), (de, sc["de"]), (x[3], sc["z_s"]), (dq[0], sc["dtheta"]),
               (x[0] - self.target, sc["ref"]), (x[1], sc["dref"])]
        if self.task == "position":
            raw.append((x[2], sc["ddref"]))
        raw += [(g, sc["g"]) for g in q[1:]] + [(g, sc["dg"]) for g in dq[1:]]
        xB = self.plant_model.x_B(q)
        gap = -self.side * (xB - y[2 * k])
        closing = self.side * (float(self.plant_model.J_B(q)[0]) * dq[0] - y[2 * k + 1])
        raw += [(gap, sc["gap"]), (closing, sc["closing_speed"])]
        feats += [math.tanh(v / s) for v, s in raw]
        return np.asarray(feats, dtype=np.float32)  # tanh, sin, cos and tau/tau_end lie in [-1, 1]

    def _info(self, u, u_cmd, events, terms) -> dict:
        k = self.plant_model.n_q
        q = self._y[:k]
        e, _ = self._tracker.error(self._xc[:4], q, self._y[k: 2 * k])
        G = float(np.linalg.norm(q[1:]))
        # validity (SPEC §11): largest compressive axial force / P_cr at this state, with the current
        # of the step just taken and the contact force now
        ratio = np.empty(1)
        kern.sample_figures(self._y[None, :], np.array([float(u)]), np.array([self._run.force(self._y)]),
                            np.zeros(1), False, float(self.side), *self.plant_model.kernel_args, np.empty(1), ratio)
        return {
            "tau": self.tau,
            "reference": self._tracker.reference_value(self._xc[:4]),
            "tracking_error": float(e),
            "G_norm": G,
            "current": float(u),
            "current_demand": float(u_cmd),
            "contact": bool(self._run.cs[kern.CS_ACTIVE] != 0.0),
            "impacts": list(events),
            "reward_terms": dict(terms) if terms else {},
            "validity": {"deflection_ratio": G / self.rig.rod_length, "axial_load_ratio": float(ratio[0])},
        }

    # ----------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.plant_model, mode=self.render_mode, fps=self.metadata["render_fps"])
        k = self.plant_model.n_q
        frame = self._renderer.draw(self._y[:k], float(self._y[2 * k]), self.tau,
                                    bool(self._run.cs[kern.CS_ACTIVE] != 0.0))
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
