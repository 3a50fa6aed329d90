"""``SliderCrankImpact-v0``: tracking control of the flexible slider-crank under impact.

## Description

A PM synchronous servo drives the crank of a slider-crank mechanism whose connecting rod is a
flexible spring-steel strip (Euler-Bernoulli, ``n_modes`` assumed modes; the paper's reduced model,
``sc_gym.physics.dynamics``).  On its way slider B strikes a free slider P (impact model ``none``, ``gmb``,
``cfm`` or ``cfm_emc``).  The agent commands the motor current.  The task is the paper's: track
the crank angle from pi to 2 pi (``position``) or the crank speed to theta'* (``speed``) along the
paper's reference model, while keeping the rod's vibration ``||G||`` small.  The default ``lab``
scenario is the paper's task slowed to kappa = 0.1 so that the rod stays in the range of linear
rod theory (docs/env.md): tau_end = 100, control_dt = 0.1 (1000 steps), the drive's 20 A limit.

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

Truncation at tau_end, after ``n_steps`` steps: the made env's ``spec.max_episode_steps`` (with
the make-time overrides of tau_end and control_dt; ``gymnasium.make`` adds no ``TimeLimit``).
Termination on divergence: a non-finite state, ``||G|| > g_max``
(0.5 l) or ``|e| > e_max`` (2 pi); that step costs, besides its own (capped) cost, the largest
per-step cost ``c_max`` for every step left, so failing never pays.  ``info["success"]`` at the end:
no divergence and (position) ``|theta(tau_end) - theta*| <= 0.01 rad`` or (speed)
``|theta' - theta'*| <= 0.01 theta'*`` over the last 10 % of the episode.

## Arguments

``gymnasium.make("SliderCrankImpact-v0", task="position", impact="cfm", scenario="lab", rig=None,
control_dt=None, tau_end=None, randomize=False, render_mode=None)``

* ``task``: ``"position"`` or ``"speed"``.
* ``impact``: ``"none"``, ``"gmb"``, ``"cfm"``, ``"cfm_emc"``; ``"random"`` draws one of the four per
  episode from the env's RNG (after the plant draw), a list of models draws from those (so an agent
  can train on every model).  ``env.unwrapped.episode_impact`` is the model of the running episode.
* ``scenario``: ``"lab"`` (default), ``"paper"`` (the paper's timing with the 20 A limit), another
  scenario name, or a ``Scenario``.
* ``rig``: a ``Rig``, a dict of rig overrides, or None (``configs/rig.yaml``).
* ``control_dt``, ``tau_end``: override the scenario's (tau).
* ``randomize``: False, True, or a dict of ranges.
* ``render_mode``: ``"rgb_array"`` or ``"human"``.
* ``reset(seed=None | int >= 0)``; the single env takes no reset ``options`` (an unknown one is a
  ``ValueError``).  A rejected reset or step changes nothing, the RNG included.  Sizes are bounded
  (``sc_gym.env.sizes``): an episode must fit in memory and take at most 60 s on the compiled core.
* ``substep``: the largest RK4 sub-step, tau (default 1/60: six per 0.1 tau step; ``simulate`` uses
  0.005).  An interval that is not a whole number of sub-steps is split into equal ones.  The default
  is shortened to RK4's stability bound of the highest bending mode where that needs it (from
  n_modes = 13 on: mode n runs at n^2 rad/tau), and a larger ``substep`` is refused
  (``sc_gym.physics.dynamics.max_stable_substep``).

The env is the compiled core of ``sc_gym.env.core`` with one env; ``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")`` gives N of them in one compiled call
(``sc_gym.env.vector``).  ``sc_gym.env.wrappers.ResidualWrapper`` runs a classical base controller under
the agent's residual (its compiled law inside the core).

## Version History

* v0: initial version.  Stepped by the compiled core since issue 7: the recorded episodes of the
  pure-Python stepping are reproduced to 1e-9 at ``substep=0.005``; the default sub-step is 1/60 tau
  (within 8.1e-7 rad, 5.6e-6 rad/tau of the reference integrator on the regression episodes).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding

from sc_gym.env import observation as obsm
from sc_gym.env import reward as rwm
from sc_gym.env import termination as tmm
from sc_gym.simulation.controller import PlantState, checked_current
from sc_gym.env.core import (
    END_INFO,
    IN_TERM,
    IN_TRUNC,
    IN_U,
    N_INFO,
    RESIDUAL_INFO,
    STEP_INFO,
    VALIDITY_INFO,
    CoreSpec,
    EnvCore,
    info_reader,
    write_start_figures,
)
from sc_gym.physics.dynamics import SliderCrankModel, resolve_substep
from sc_gym.physics.impact import MODEL_CODES
from sc_gym.simulation.integrate_rk4 import controller_rk4
from sc_gym.physics.params import (
    IMPACT_MODELS,
    ConfigError,
    Rig,
    Scenario,
    config_dir,
    load_rig,
    load_scenario,
    positive_number,
    read_yaml,
)
from sc_gym.env.sizes import check_episode
from sc_gym.env.randomization import DEFAULT_RANDOMIZE_RANGES, draw_plant, resolve_ranges, shown
from sc_gym.env.tracking import TrackingReference
from sc_gym.simulation.trajectory import grid_of

#: the single env's info of a step and of a reset: one dict display each (``core.info_reader``), with
#: the finished impacts and the reward terms as arguments; a residual run's steps add the base's
#: and the residual's currents
_READ_STEP = info_reader(STEP_INFO, "impacts", "reward_terms", ("validity", VALIDITY_INFO))
_READ_RESIDUAL_STEP = info_reader(STEP_INFO, "impacts", "reward_terms", ("validity", VALIDITY_INFO), RESIDUAL_INFO)

#: env versions: 0 = SliderCrankImpact-v0 (its reward and observation frozen), 1 = -v1 (docs/env.md)
ENV_VERSIONS = (0, 1)

__all__ = ["SliderCrankImpactEnv", "DEFAULT_RANDOMIZE_RANGES", "env_config", "EnvSpec"]

#: the env's RK4 sub-step settings: the largest sub-step (tau) and the crank rotation allowed per
#: sub-step through its speed and through the motor's acceleration bound (rad); see the README's
#: "Speed and vectorized training" section for the accuracy they give
ENV_SUBSTEP = 1.0 / 60.0
ENV_MAX_DTHETA = 0.01
ENV_MAX_DDTHETA = 2.5e-3


def env_config() -> dict:
    """The env's settings (``configs/env.yaml``)."""
    return read_yaml(config_dir() / "env.yaml", "env settings")


class EnvSpec:
    """The env's arguments, validated and resolved (shared by the single and the vector face)."""

    def __init__(self, task="position", impact="cfm", scenario="lab", rig=None, control_dt=None, tau_end=None,
                 randomize=False, substep=None, version=0):
        if version not in ENV_VERSIONS:
            raise ConfigError(f"version = {shown(version)}: must be one of {list(ENV_VERSIONS)} (SliderCrankImpact-v0, -v1)")
        self.version = int(version)
        if task not in ("position", "speed"):
            raise ConfigError(f"task = {shown(task)}: must be 'position' or 'speed'")
        self.impact_choices = impact_choices(impact)
        if isinstance(scenario, str):
            sc = load_scenario(scenario, task=task)
        elif isinstance(scenario, Scenario):
            sc = scenario
        else:
            raise ConfigError(f"scenario = {shown(scenario)}: must be a scenario name or a Scenario")
        if sc.task != task:
            raise ConfigError(f"scenario '{sc.name}' is a {sc.task} task; the env was asked for task = {shown(task)}")
        if rig is None:
            rig = load_rig()
        elif isinstance(rig, dict):
            rig = load_rig(overrides=rig)
        elif not isinstance(rig, Rig):
            raise ConfigError(f"rig = {shown(rig)}: must be a Rig, a dict of rig overrides or None")
        self.task, self.impact, self.scenario, self.rig = task, impact, sc, rig
        self.model = SliderCrankModel(rig)  # the nominal model (controllers, scales)
        self.control_dt = positive_number("control_dt", sc.control_dt if control_dt is None else control_dt, "tau")
        self.tau_end = positive_number("tau_end", sc.tau_end if tau_end is None else tau_end, "tau")
        if self.control_dt > self.tau_end:
            raise ConfigError(f"control_dt = {self.control_dt!r}: must be <= tau_end = {self.tau_end!r}")
        self.substep = resolve_substep(self.model, substep, ENV_SUBSTEP)
        given = tuple(n for n, v in (("control_dt", control_dt), ("tau_end", tau_end), ("substep", substep)) if v is not None)
        check_episode(self.tau_end, self.control_dt, self.substep, given)  # before the grid is allocated
        self.grid = grid_of(self.tau_end, self.control_dt)
        self.n_steps = len(self.grid) - 1
        limit = sc.resolved_current_limit(rig)
        if limit is None:
            raise ConfigError(f"scenario '{sc.name}' has no current limit; the env scales its action by the limit "
                              "(use a scenario with current_limit set, e.g. 'lab' or 'paper')")
        self.current_limit = float(limit)
        if self.impact_choices != ("none",) and (sc.x_P0 is None or sc.side is None):
            raise ConfigError(f"impact = {shown(impact)} needs x_P0 and side in scenario '{sc.name}'")
        self.side = int(sc.side) if sc.side is not None else 1
        self.target = float(sc.theta_star if task == "position" else sc.dtheta_star)
        start = (self.model, self.side) if self.impact_choices != ("none",) else None
        self.randomize_ranges = resolve_ranges(randomize, sc, rig, start)
        self.tracker = TrackingReference(task, self.target, sc.reference_time_scale, sc.reference_form)
        cfg = env_config()
        self.config = cfg
        self.g_max = float(cfg["divergence"]["g_max_over_l"]) * rig.rod_length
        self.e_max = float(cfg["divergence"]["e_max"])
        self.observation_names = obsm.observation_names(task, rig.n_modes, self.version)
        self.term_columns = rwm.term_names(self.version, task)

    def core_spec(self) -> CoreSpec:
        cfg = self.config
        return CoreSpec(
            task=self.task, model=self.model, grid=self.grid, current_limit=self.current_limit, side=self.side,
            target=self.target, reference_a=self.tracker.coef.a,
            reward=rwm.reward_params(cfg["reward"], self.e_max, self.g_max, self.current_limit, self.version,
                                     cfg["reward_v1"], self.target if self.task == "speed" else 0.0),
            termination=tmm.termination_params(cfg["divergence"], cfg["success"], self.rig.rod_length),
            observation=obsm.observation_params(cfg["observation_scales"]),
            substep=self.substep, max_dtheta=ENV_MAX_DTHETA, max_ddtheta=ENV_MAX_DDTHETA, version=self.version)

    def episode_start(self, rng):
        """(plant model, y0, xr0, plant state, impact model) of one episode from the RNG (a
        randomized plant or the nominal one, then the impact model when it is drawn); the tracker's
        states xr0 start at the plant's."""
        rig, theta0, x_P0 = draw_plant(rng, self.randomize_ranges, self.rig, self.scenario)
        choices = self.impact_choices
        impact = choices[0] if len(choices) == 1 else choices[int(rng.integers(len(choices)))]
        plant = self.model if rig is self.rig else SliderCrankModel(rig, omega_ref=self.model.omega_ref)
        q0 = np.zeros(plant.n_q)
        q0[0] = theta0
        dq0 = np.zeros(plant.n_q)
        dq0[0] = self.scenario.dtheta0
        start = PlantState(0.0, q0, dq0, float(x_P0) if x_P0 is not None else 0.0, 0.0)
        if impact != "none":
            xi0 = self.side * (plant.x_B(q0) - start.x_P)
            if xi0 > 0:
                raise ConfigError(f"reset: x_P0 = {start.x_P!r} m starts P inside B (penetration {xi0:.3g} m)")
        return plant, start.vector(), self.tracker.initial_state(start), start, impact

    def start_figures(self, core: EnvCore, i: int) -> tuple:
        """(reference, tracking error, ||G|| (m), axial load ratio) of env i of ``core`` at its
        reset state: the figures of the reset info of both faces."""
        plant = core.plant_state(i)
        xr = core.xr(i)
        e = self.tracker.error(xr, plant.q, plant.dq)[0]
        return float(xr[0]), float(e), float(np.linalg.norm(plant.q[1:])), core.axial_ratio_now(i)


def impact_choices(impact) -> tuple:
    """The impact models an episode draws from: one model, ``"random"`` (all four) or a list."""
    if isinstance(impact, str):
        if impact == "random":
            return tuple(IMPACT_MODELS)
        if impact in IMPACT_MODELS:
            return (impact,)
    elif isinstance(impact, (list, tuple)) and impact and all(isinstance(m, str) for m in impact):
        bad = [m for m in impact if m not in IMPACT_MODELS]
        if not bad and len(set(impact)) == len(impact):
            return tuple(impact)
    raise ConfigError(f"impact = {shown(impact)}: must be one of {list(IMPACT_MODELS)}, 'random', or a list of distinct "
                      "models from them")


def residual_base(core_env, base):
    """The controller object for a residual wrapper's ``base`` ("default", a name, or an object)."""
    import baselines

    if isinstance(base, str):
        name = baselines.default_for(core_env.task) if base == "default" else base
        base = baselines.make(name, core_env.model, scenario=env_scenario(core_env), current_limit=core_env.current_limit)
    if getattr(base, "task", core_env.task) not in (None, core_env.task):
        raise ConfigError(f"base controller '{base.name}' is for the {base.task} task; the env's task is {core_env.task}")
    return base


def env_scenario(core_env):
    """The scenario as the env runs it: its own, with the env's impact model and control step (the
    env's arguments override the scenario's), for a base controller built by name."""
    sc = core_env.scenario
    changes = {}
    if core_env.impact != sc.impact and core_env.impact in IMPACT_MODELS:  # not a per-episode mix ("random")
        changes["impact"] = core_env.impact
    if float(core_env.spec_.control_dt) != float(sc.control_dt):
        changes["control_dt"] = float(core_env.spec_.control_dt)
    return sc.replace(**changes) if changes else sc


def residual_scale(scale, current_limit: float) -> float:
    """The residual's amperes per unit action (default 10 % of the limit)."""
    return positive_number("scale", 0.1 * current_limit if scale is None else scale, "A per unit action")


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
        substep: Optional[float] = None,
        version: int = 0,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode = {shown(render_mode)}: must be one of {self.metadata['render_modes']} or None")
        spec = EnvSpec(task, impact, scenario, rig, control_dt, tau_end, randomize, substep, version)
        self.spec_ = spec
        self.task, self.impact, self.scenario, self.rig, self.model = spec.task, spec.impact, spec.scenario, spec.rig, spec.model
        self.version = spec.version
        self.render_mode = render_mode
        self.control_dt, self.tau_end, self.grid, self.n_steps = spec.control_dt, spec.tau_end, spec.grid, spec.n_steps
        self.current_limit, self.side, self.target = spec.current_limit, spec.side, spec.target
        self.randomize_ranges = spec.randomize_ranges
        rw = spec.config["reward"]
        self.e_scale, self.G_scale = float(rw["e_scale"]), float(rw["G_scale"])
        self.w_e, self.w_G, self.w_u = float(rw["w_e"]), float(rw["w_G"]), float(rw["w_u"])
        self.g_max, self.e_max = spec.g_max, spec.e_max
        self.observation_names = spec.observation_names
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(len(spec.observation_names),), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._core = EnvCore(spec.core_spec(), 1)
        self.episode_impact = None  # the impact model of the running episode (drawn at reset)
        self._base = None  # a Python base controller (slow path) or None
        self._base_xc = np.zeros(0)
        self._mask = np.ones(1, dtype=bool)
        self._act = np.zeros(1)
        self._ub = np.zeros(1)
        self._renderer = None
        self._started = False
        self._residual = False

    # ----------------------------------------------------------------------------------
    def set_residual(self, base, scale: float) -> None:
        """Residual control over ``base`` from the next reset on: the applied current is
        ``clip(base.current(tau, xc, plant) + scale a)``.  A controller with a compiled law
        (``baselines.compiled``) runs inside the core; any other controller object (the docs/simulation.md
        protocol) is evaluated in Python at each step and its states integrated along the
        recorded RK4 stages (the slow path); so is a compiled one whose reference model differs
        from the env's (e.g. made for another scenario or with other reference gains)."""
        from baselines.compiled import compiled_law

        law = compiled_law(base)
        if law is not None and self._core.integrates_reference_of(law):
            self._core = EnvCore(self._core.spec, 1)
            self._core.set_base(law, scale)
            self._base = None
        else:
            self._core = EnvCore(self._core.spec, 1, record=True)
            self._core.set_base(None, scale)
            self._base = base
        self._base_obj = base
        self._residual = True
        self._started = False

    # ----------------------------------------------------------------------------------
    @property
    def spec(self):
        """The ``gymnasium.envs.registration.EnvSpec`` that ``gymnasium.make`` gave the env (None when
        the class is made directly).  Its ``max_episode_steps`` is the env's own episode length,
        ``n_steps`` (tau_end / control_dt, with the make-time overrides of either), where the
        registration leaves it None (``sc_gym._register``): tools that read it (rl_zoo3, SB3's
        callbacks) see the true length, and ``gymnasium.make`` adds no ``TimeLimit`` of its own,
        since the env truncates itself at tau_end.  A spec made from this one (``gymnasium.make(
        env.spec)``) gets a ``TimeLimit`` of the same length, which ends the episode at the step
        the env does.  A ``max_episode_steps`` given to ``gymnasium.make`` is left as it is."""
        return self.__dict__.get("_registration_spec")

    @spec.setter
    def spec(self, value) -> None:
        if value is not None and value.max_episode_steps is None:
            value = dataclasses.replace(value, max_episode_steps=int(self.n_steps))
        self.__dict__["_registration_spec"] = value

    @property
    def tau(self) -> float:
        return float(self.grid[self._core.step_index(0)]) if self._started else 0.0

    @property
    def plant_state(self) -> PlantState:
        """The exact plant state at the current instant (tau units)."""
        return self._core.plant_state(0) if self._started else PlantState.from_vector(0.0, self._core.y(0))

    @property
    def controller_state(self) -> np.ndarray:
        """States of the base controller in its own layout (empty without one)."""
        if self._base is not None:
            return self._base_xc.copy()
        return self._core.base_state(0) if self._core.n_shared else np.zeros(0)

    @property
    def state_vector(self) -> np.ndarray:
        """The plant's state vector ``[q, q', x_P, v_P, I]`` (tau units; I the contact impulse, N s)."""
        return self._core.y(0).copy()

    @property
    def reference_state(self) -> np.ndarray:
        """The tracker's states (``sc_gym.env.tracking``)."""
        return self._core.xr(0).copy()

    @property
    def plant_model(self) -> SliderCrankModel:
        return self._core.plant_models[0]

    @property
    def plant_rig(self) -> Rig:
        return self.plant_model.rig

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Start an episode (seeding the env's RNG with ``seed`` first).  The single env takes no
        ``options``.  A bad seed or option is a ValueError and changes nothing (its RNG included):
        every draw is made before the env's state is written."""
        seed = checked_seed(seed, "seed")
        checked_options(options, ())
        if seed is not None:
            rng, np_seed = seeding.np_random(seed)
        else:
            rng, np_seed = self.np_random, self._np_random_seed
        saved = rng.bit_generator.state
        try:
            plant, y, xr0, plant_state, impact = self.spec_.episode_start(rng)
            core = self._core
            xo0 = np.zeros(core.layout.n_own)
            base_xc = self._base_xc
            if self._base is not None:
                base_xc = np.asarray(self._base.initial_state(plant_state), float).reshape(-1).copy()
            elif core.n_shared:
                x0 = np.asarray(self._base_obj.initial_state(plant_state), float).reshape(-1)
                xo0 = x0[core.n_shared:].copy()
        except BaseException:
            rng.bit_generator.state = saved  # a failed reset leaves the RNG as it was, then the error goes on
            raise
        # every check passed: change everything
        self._np_random, self._np_random_seed = rng, np_seed
        self._base_xc = base_xc
        core.load_plant(0, plant)
        core.set_impact(0, MODEL_CODES[impact])
        self.episode_impact = impact
        core.reset_state(0, y, xr0, xo0)
        core.observe(self._mask)
        self._started = True
        info = self._info_reset()
        if self.render_mode == "human":
            self.render()
        return core.obs[0].copy(), info

    def step(self, action):
        core = self._core
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if core.done(0):
            raise RuntimeError("the episode has ended (terminated or truncated); call reset() before step()")
        a = _checked_action(action)
        if self._base is not None:  # the slow path: a Python base controller
            self._ub[0] = checked_current(self._base, self.tau, self._base_xc, self.plant_state)  # may raise: first
        self._act[0] = a
        core.step(self._act, self._mask, self._ub)
        if self._base is not None and core.ok(0):
            self._base_xc = controller_rk4(self._base, core.recorded_stages(0), self._base_xc,
                                           float(core.info[0, IN_U]))
        term = core.info[0, IN_TERM] != 0.0
        trunc = core.info[0, IN_TRUNC] != 0.0
        info = self._info(term, trunc)
        if self.render_mode == "human":
            self.render()
        return core.obs[0].copy(), float(core.rew[0]), bool(term), bool(trunc), info

    def c_max(self, dtau: Optional[float] = None) -> float:
        """The largest per-step cost of a non-diverged step."""
        dtau = self.control_dt if dtau is None else dtau
        return float(rwm.c_max(dtau, self._core.spec.reward))

    # ----------------------------------------------------------------------------------
    def _info_reset(self) -> dict:
        values = [0.0] * N_INFO
        write_start_figures(values, self.spec_.start_figures(self._core, 0))
        return _READ_STEP(values, self.rig.rod_length, [], {})

    def _info(self, term: bool, trunc: bool) -> dict:
        core = self._core
        values = core.info[0].tolist()
        terms = core.terms[0].tolist()
        rt = {name: terms[c] for name, c in self.spec_.term_columns.items() if name != "divergence" or term}
        read = _READ_RESIDUAL_STEP if self._residual else _READ_STEP
        info = read(values, self.rig.rod_length, core.finished_impacts(0), rt)
        if term or trunc:
            info.update(END_INFO.read(values, self.rig.rod_length))
        return info

    # ----------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from sc_gym.env.render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(self.plant_model, mode=self.render_mode, fps=self.metadata["render_fps"])
        self._renderer.model = self.plant_model
        plant = self.plant_state
        frame = self._renderer.draw(plant.q, plant.x_P, self.tau, self._core.contact(0))
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def checked_seed(seed, name: str = "seed"):
    """``seed`` as a Python int (None stays None), or ValueError naming it: a seed is None or a
    whole number >= 0 (a Python or numpy integer; numpy's SeedSequence takes any size)."""
    if seed is None:
        return None
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)) and seed >= 0:
        return int(seed)
    raise ValueError(f"{name} = {shown(seed)}: must be None or an integer >= 0 (the state was not changed)")


def checked_options(options, allowed: tuple) -> dict:
    """``options`` as a dict (None: empty), or ValueError naming an unknown key or a non-dict."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"options = {shown(options)}: must be None or a dict (the state was not changed)")
    unknown = [k for k in options if k not in allowed]
    if unknown:
        what = f"allowed: {list(allowed)}" if allowed else "this env takes no reset options"
        raise ValueError(f"options has unknown key(s) {', '.join(map(shown, unknown))}; {what} (the state was not changed)")
    return dict(options)


def _checked_action(action) -> float:
    """The action's one number as a float, or a clear ValueError (the state is not touched)."""
    if type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind == "f":  # the common case, fast
        a = float(action[0])
        if math.isfinite(a):
            return a
    a = real_array(action, "action")
    if a.size != 1:
        raise ValueError(f"action = {shown(action)}: must hold one number (shape (1,)), got shape {a.shape}")
    a = a.reshape(-1)
    if not np.isfinite(a[0]):
        raise ValueError(f"action = {shown(action)}: must be finite (the state was not changed)")
    return float(a[0])


def real_array(value, name: str) -> np.ndarray:
    """``value`` as a float64 array of real numbers (ints, unsigned or floats), or ValueError naming
    it: a bool, complex, string or object value is not an action."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as err:  # a ragged nested list
        raise ValueError(f"{name} = {shown(value)}: must be an array of real numbers ({err}); the state was not changed") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} = {shown(value)}: must be real numbers (int or float), not dtype {arr.dtype}; the state "
                         "was not changed")
    return arr.astype(np.float64, copy=False)
