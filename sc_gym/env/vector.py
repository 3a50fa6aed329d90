"""The native vector face of ``SliderCrankImpact-v0``: N envs stepped by one compiled call.

``gymnasium.make_vec("SliderCrankImpact-v0", num_envs=N, vectorization_mode="vector_entry_point",
**env_kwargs)`` returns a :class:`SliderCrankImpactVectorEnv`, a Gymnasium 1.x ``VectorEnv`` over
the same compiled core as the single env (``sc_gym.env.core``), ranges of envs stepped in threads
(``numba.get_num_threads()``, i.e. ``NUMBA_NUM_THREADS``; the compiled step releases the GIL).  Sub-env i behaves exactly as the single env reset with the same seed.

* Spaces: ``single_observation_space`` / ``single_action_space`` as the single env's; the batched
  ``observation_space`` (N, n_obs) float32 and ``action_space`` (N, 1) float32.
* Autoreset: next-step (``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP``), as Gymnasium's
  CartPole vector env: the step after env i ended resets it (its action is ignored, its reward 0,
  its observation the reset one).  ``reset(options={"reset_mask": m})`` resets only the envs of m.
* Seeding: ``reset(seed=s)`` seeds env i with s + i, ``reset(seed=[s0, s1, ...])`` each with its
  own; every env keeps its own RNG (plant randomization) across its episodes.
* Info: a dict of arrays (first axis N) with a boolean ``_key`` mask each, nested for
  ``reward_terms`` and ``validity``, the single env's keys: ``tau``, ``reference``,
  ``tracking_error``, ``G_norm``, ``current``, ``current_demand``, ``contact``, ``validity``, and
  ``n_impacts`` and ``impacts`` (an object array of the ImpactEvent lists, masked where an impact
  finished); ``reward_terms`` masked where an env stepped (``divergence`` where it diverged),
  ``success`` where an episode ended and, under :class:`sc_gym.env.wrappers.ResidualVectorWrapper`,
  ``base_current`` and ``residual_current`` where an env stepped.  An env reset by the autoreset
  carries its reset info (tau 0), as Gymnasium's sync vector env does.
* A wrong-shaped or non-finite action raises ``ValueError`` and changes no env's state.
* ``render_mode="rgb_array"`` draws env 0.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from sc_gym.env import core as cm
from sc_gym.env.randomization import shown
from sc_gym.env.single import EnvSpec, checked_options, checked_seed, real_array
from sc_gym.env.sizes import check_num_envs, env_bytes
from sc_gym.physics.impact import MODEL_CODES
from sc_gym.physics.params import ConfigError

__all__ = ["SliderCrankImpactVectorEnv", "NoVectorFace"]


class NoVectorFace(ConfigError):
    """A residual base the vector face cannot run (no compiled law, or another reference model than
    the env's scenario): it runs on the single env (:class:`sc_gym.env.wrappers.ResidualWrapper`)."""


class SliderCrankImpactVectorEnv(gym.vector.VectorEnv):
    """N envs of ``SliderCrankImpact-v0`` in one compiled core (see the module docstring); the
    keyword arguments are the single env's."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, task: str = "position", impact: str = "cfm", scenario: Any = "lab",
                 rig: Any = None, control_dt: Optional[float] = None, tau_end: Optional[float] = None,
                 randomize: Any = False, render_mode: Optional[str] = None, substep: Optional[float] = None,
                 version: int = 0):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ConfigError(f"num_envs = {shown(num_envs)}: must be an integer >= 1")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode = {shown(render_mode)}: must be 'rgb_array' or None (env 0 is drawn)")
        spec = EnvSpec(task, impact, scenario, rig, control_dt, tau_end, randomize, substep, version)
        check_num_envs(int(num_envs), env_bytes(spec.core_spec()))  # before the spaces and tables are allocated
        self.spec_ = spec
        self.num_envs = int(num_envs)
        self.task, self.impact, self.scenario, self.rig, self.model = spec.task, spec.impact, spec.scenario, spec.rig, spec.model
        self.current_limit = spec.current_limit
        self.n_steps = spec.n_steps
        self.observation_names = spec.observation_names
        self.render_mode = render_mode
        self.single_observation_space = spaces.Box(-1.0, 1.0, shape=(len(spec.observation_names),), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._base = None
        self._scale = 0.0
        self._build_core(None, 0.0)
        self._rngs = [None] * self.num_envs
        self._seeds = [None] * self.num_envs
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = np.zeros(self.num_envs, dtype=bool)
        self.episode_impacts = np.full(self.num_envs, None, dtype=object)  # per env, drawn at reset
        self._renderer = None

    def _build_core(self, law, scale):
        if getattr(self, "_core", None) is not None:
            self._core.close()
        self._core = cm.EnvCore(self.spec_.core_spec(), self.num_envs, parallel=True)
        self._core.set_base(law, scale)

    # ----------------------------------------------------------------------------------
    def set_residual(self, base, scale: float) -> None:
        """Residual control over ``base`` (a controller with a compiled law) in every sub-env,
        from the next reset on (:class:`sc_gym.env.wrappers.ResidualVectorWrapper`)."""
        from baselines.compiled import compiled_law

        law = compiled_law(base)
        if law is None:
            raise NoVectorFace(f"base controller '{getattr(base, 'name', base)}' has no compiled law; it runs on the "
                              "single env (ResidualWrapper) only")
        if not self._core.integrates_reference_of(law):
            raise NoVectorFace(f"base controller '{getattr(base, 'name', base)}' tracks another reference model or "
                              f"target than the env's scenario '{self.scenario.name}'; the vector face integrates one "
                              "reference for the reward and the controller (the single env runs it on its slow path)")
        self._build_core(law, scale)
        self._base, self._scale = base, float(scale)
        self._started[:] = False

    @property
    def np_random_seeds(self) -> tuple:
        return tuple(self._seeds)

    def plant_state(self, i: int):
        """The exact plant state of env i (tau units)."""
        return self._core.plant_state(i)

    # ----------------------------------------------------------------------------------
    def _draw_starts(self, envs, seeds) -> list:
        """The next episode start of each env of ``envs`` (seeded with ``seeds[i]`` where not None),
        drawn before anything is written: [(i, rng, seed, plant, y0, xr0, xo0, impact)].  If a draw
        fails, every RNG it used is put back as it was and the error goes on (nothing changed)."""
        core = self._core
        saved, plan = [], []
        try:
            for i in envs:
                i = int(i)
                rng, sd = self._rngs[i], self._seeds[i]
                if seeds[i] is not None or rng is None:
                    rng, sd = seeding.np_random(seeds[i])  # a new RNG: nothing to put back
                else:
                    saved.append((rng, rng.bit_generator.state))
                plant, y, xr0, plant_state, impact = self.spec_.episode_start(rng)
                xo0 = np.zeros(core.layout.n_own)
                if core.n_shared:
                    xo0 = np.asarray(self._base.initial_state(plant_state), float).reshape(-1)[core.n_shared:].copy()
                plan.append((i, rng, sd, plant, y, xr0, xo0, impact))
        except BaseException:
            for rng, state in reversed(saved):
                rng.bit_generator.state = state
            raise
        return plan

    def _start_envs(self, plan) -> None:
        """Write the episode starts of :meth:`_draw_starts` (every check has passed)."""
        core = self._core
        for i, rng, sd, plant, y, xr0, xo0, impact in plan:
            self._rngs[i], self._seeds[i] = rng, sd
            core.load_plant(i, plant)
            core.set_impact(i, MODEL_CODES[impact])
            self.episode_impacts[i] = impact
            core.reset_state(i, y, xr0, xo0)
            self._started[i] = True

    def _seed_list(self, seed) -> list:
        """One seed (or None) per env, or ValueError naming the bad one (nothing changed)."""
        N = self.num_envs
        if seed is None:
            return [None] * N
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
            s = checked_seed(seed, "seed")
            return [s + i for i in range(N)]
        if not isinstance(seed, (list, tuple, np.ndarray)) or np.ndim(seed) != 1:
            raise ValueError(f"seed = {shown(seed)}: must be None, an integer >= 0 (env i gets seed + i) or a list of "
                             f"num_envs = {N} of them (the state was not changed)")
        seeds = list(seed)
        if len(seeds) != N:
            raise ValueError(f"seed has {len(seeds)} entries; the vector env has num_envs = {N} (the state was not "
                             "changed)")
        return [checked_seed(s, f"seed[{i}]") for i, s in enumerate(seeds)]

    def reset(self, *, seed=None, options: Optional[dict] = None):
        """Reset every env (or those of ``options["reset_mask"]``); see the module docstring.  A bad
        seed or option is a ValueError and changes nothing: every env's episode start is drawn
        before any env is written."""
        options = checked_options(options, ("reset_mask",))
        mask = options.get("reset_mask")
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] = {shown(options['reset_mask'])}: must be a bool array of shape "
                                 f"({self.num_envs},) (the state was not changed)")
            mask = mask.copy()
        seeds = self._seed_list(seed)
        self._start_envs(self._draw_starts(np.flatnonzero(mask), seeds))
        self._core.observe(mask)
        self._autoreset[mask] = False
        return self._core.obs.copy(), self._reset_info(mask)

    def step(self, actions):
        if not np.all(self._started):
            raise RuntimeError("call reset() before step()")
        a = real_array(actions, "actions")
        if a.shape not in ((self.num_envs, 1), (self.num_envs,)):
            raise ValueError(f"actions of shape {a.shape}: must be ({self.num_envs}, 1) (no env's state was changed)")
        a = np.ascontiguousarray(a.reshape(self.num_envs))
        if not np.all(np.isfinite(a)):
            bad = np.flatnonzero(~np.isfinite(a)).tolist()
            raise ValueError(f"actions of env(s) {bad} are not finite; no env's state was changed")
        resetting = self._autoreset.copy()
        if resetting.any():  # the autoreset: every env's start drawn first, then written
            self._start_envs(self._draw_starts(np.flatnonzero(resetting), [None] * self.num_envs))
        stepping = ~resetting
        core = self._core
        if resetting.any():
            core.observe(resetting)
        core.step(a, stepping)
        info = core.info
        rew = np.where(stepping, core.rew, 0.0)
        term = stepping & (info[:, cm.IN_TERM] != 0.0)
        trunc = stepping & (info[:, cm.IN_TRUNC] != 0.0)
        self._autoreset = term | trunc
        return core.obs.copy(), rew, term, trunc, self._step_info(stepping, resetting, term, trunc)

    # ----------------------------------------------------------------------------------
    def _reset_info(self, mask) -> dict:
        """Info of a reset: the single env's reset info of each env of ``mask``, as arrays."""
        N = self.num_envs
        values = np.zeros((cm.N_INFO, N))  # the info table transposed, filled with the reset's figures
        for i in np.flatnonzero(mask):
            cm.write_start_figures(values[:, i], self.spec_.start_figures(self._core, int(i)))
        empty = np.empty(N, dtype=object)
        for i in range(N):
            empty[i] = []
        rod = self.rig.rod_length
        out = cm.STEP_INFO.read(values, rod)
        out["impacts"] = empty
        out = _masked(out, mask)
        out["reward_terms"], out["_reward_terms"] = {}, np.asarray(mask, dtype=bool).copy()
        out["validity"] = _masked(cm.VALIDITY_INFO.read(values, rod), mask)
        out["_validity"] = np.asarray(mask, dtype=bool).copy()
        return out

    def _step_info(self, stepping, resetting, term, trunc) -> dict:
        """Info of a step: stepped envs' step info, autoreset envs' reset info (single env's keys).
        The values are rows of one fresh copy of each core table; every mask is its own array."""
        core = self._core
        values = core.info.T.copy()  # (N_INFO, N)
        for i in np.flatnonzero(resetting):
            cm.write_start_figures(values[:, i], self.spec_.start_figures(core, int(i)))
        ones = np.ones(self.num_envs, dtype=bool)
        rod = self.rig.rod_length
        out = _masked(cm.STEP_INFO.read(values, rod), ones)
        if self._scale > 0:
            out.update(_masked(cm.RESIDUAL_INFO.read(values, rod), stepping))
        cols = self.spec_.term_columns
        tt = core.terms.T.copy()
        terms = _masked({name: tt[c] for name, c in cols.items() if name != "divergence"}, stepping)
        terms["divergence"] = tt[cols["divergence"]]
        terms["_divergence"] = term.copy()
        out["reward_terms"] = terms
        out["_reward_terms"] = stepping.copy()
        out["validity"] = _masked(cm.VALIDITY_INFO.read(values, rod), ones)
        out["_validity"] = ones.copy()
        out.update(_masked(cm.END_INFO.read(values, rod), term | trunc))
        n_imp, impacts = self._gather_impacts(stepping)
        out["n_impacts"] = n_imp
        out["_n_impacts"] = ones.copy()
        out["impacts"] = impacts
        out["_impacts"] = n_imp > 0
        return out

    def _gather_impacts(self, stepping):
        core = self._core
        n_imp = np.zeros(self.num_envs, dtype=np.int64)
        impacts = np.empty(self.num_envs, dtype=object)
        for i in np.flatnonzero(stepping & core.touched()):  # only envs whose step saw a contact
            evs = core.finished_impacts(int(i))
            if evs:
                impacts[i] = evs
                n_imp[i] = len(evs)
        return n_imp, impacts

    # ----------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'")
            return None
        from sc_gym.env.render import Renderer

        plant = self._core.plant_models[0]
        if self._renderer is None:
            self._renderer = Renderer(plant, mode="rgb_array", fps=self.metadata["render_fps"])
        self._renderer.model = plant
        state = self._core.plant_state(0)
        return self._renderer.draw(state.q, state.x_P, state.tau, self._core.contact(0))

    def close_extras(self, **kwargs):
        self._core.close()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def _masked(values: dict, mask) -> dict:
    """``values`` with a ``_key`` mask each, a copy of ``mask`` (a bool array)."""
    out = {}
    for k, v in values.items():
        out[k] = v
        out["_" + k] = mask.copy()
    return out
