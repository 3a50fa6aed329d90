"""Wrappers of ``SliderCrankImpact-v0`` (SPEC §7)."""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np

from .params import ConfigError

__all__ = ["ResidualWrapper"]


class ResidualWrapper(gym.ActionWrapper):
    """Residual control on top of a classical base controller.

    The applied current is ``clip(base.current(tau, xc, plant) + scale * a, -limit, limit)`` for the
    agent's action ``a`` in [-1, 1]; the base controller reads the exact plant state (not the
    observation), is re-initialised at every reset, and its states are integrated with the plant
    by the env.  With ``a = 0`` the episode is exactly the base controller's.

    Parameters
    ----------
    env : gymnasium.Env
        A ``SliderCrankImpact-v0`` env (possibly wrapped).
    base : str or controller
        ``"default"`` (``baselines.default_for(task)``: ``vsc_stabilizer`` or ``vsc_speed``), any
        name of ``baselines.make``, or a controller object designed on ``env.unwrapped.model``.
    scale : float, optional
        Amperes per unit of action; default 10 % of the current limit (2 A on the rig).
    """

    def __init__(self, env: gym.Env, base="default", scale: Optional[float] = None):
        super().__init__(env)
        import baselines

        core = env.unwrapped
        if not hasattr(core, "attach_controller"):
            raise ConfigError("ResidualWrapper needs a SliderCrankImpact-v0 env")
        if isinstance(base, str):
            name = baselines.default_for(core.task) if base == "default" else base
            base = baselines.make(name, core.model, scenario=core.scenario, current_limit=core.current_limit)
        if getattr(base, "task", core.task) not in (None, core.task):
            raise ConfigError(f"base controller '{base.name}' is for the {base.task} task; the env's task is {core.task}")
        if scale is None:
            scale = 0.1 * core.current_limit
        scale = float(scale)
        if not (np.isfinite(scale) and scale > 0):
            raise ConfigError(f"scale = {scale!r}: must be a finite number > 0 (A per unit action)")
        self.base = base
        self.scale = scale
        core.attach_controller(base)
        self.action_space = core.action_space

    def action(self, action):
        core = self.env.unwrapped
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (1,) or not np.isfinite(a[0]):
            raise ValueError(f"action = {action!r}: must be one finite number")
        u_base = float(self.base.current(core.tau, core.controller_state, core.plant_state))
        limit = core.current_limit
        u = min(max(u_base + self.scale * float(a[0]), -limit), limit)
        return np.array([u / limit], dtype=np.float64)
