"""Wrappers of ``SliderCrankImpact-v0`` (docs/env.md): residual control on a classical base, and the
``p_present`` observation feature, for the single env and for the native vector env."""

from __future__ import annotations

from typing import Optional

import gymnasium as gym

from sc_gym.physics.params import ConfigError

__all__ = ["ResidualWrapper", "ResidualVectorWrapper", "PPresentObservation", "PPresentVectorObservation"]


def _check_base(core, base, who: str) -> None:
    """``base`` is "default", a controller name of the env's task or a controller object
    (docs/simulation.md's protocol), or ConfigError naming it, its value and what is allowed;
    checked when the wrapper is built, before the env is touched."""
    import baselines

    allowed = ["default"] + baselines.names(core.task)
    if isinstance(base, str):
        if base not in allowed:
            raise ConfigError(f"{who} base = {base!r}: must be one of {allowed} (the {core.task} task's controllers) "
                              "or a controller object")
        return
    missing = [a for a in ("n_states", "initial_state", "derivative", "current") if not hasattr(base, a)]
    if missing:
        raise ConfigError(f"{who} base = {base!r}: must be one of {allowed} or a controller object "
                          f"(n_states, initial_state, derivative, current; it lacks {', '.join(missing)})")


class ResidualWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Residual control on top of a classical base controller.

    The applied current is ``clip(base.current(tau, xc, plant) + scale * a, -limit, limit)`` for the
    agent's action ``a`` in [-1, 1]; the base controller reads the exact plant state (not the
    observation), is re-initialised at every reset, and its states are integrated with the plant
    by the env.  With ``a = 0`` the episode is exactly the base controller's.  ``info`` gains
    ``base_current`` and ``residual_current`` (A).

    A base with a compiled law (every ``baselines`` controller but ``vsc_shaped``) runs inside the
    env's compiled core; any other object of the controller protocol (docs/simulation.md: ``n_states``,
    ``initial_state``, ``derivative``, ``current``) works too, evaluated in Python once per step
    with its states integrated along the RK4 stages (the slow path, about 10x slower).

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
        gym.utils.RecordConstructorArgs.__init__(self, base=base, scale=scale)
        gym.Wrapper.__init__(self, env)
        from sc_gym.env.single import residual_base, residual_scale

        core = env.unwrapped
        if not hasattr(core, "set_residual"):
            raise ConfigError("ResidualWrapper needs a SliderCrankImpact-v0 env")
        _check_base(core, base, "ResidualWrapper")
        self.base = residual_base(core, base)
        self.scale = residual_scale(scale, core.current_limit)
        core.set_residual(self.base, self.scale)


class ResidualVectorWrapper(gym.vector.VectorWrapper):
    """:class:`ResidualWrapper`'s contract for the native vector env
    (``gymnasium.make_vec("SliderCrankImpact-v0", vectorization_mode="vector_entry_point")``): every
    sub-env runs residual on its own copy of the base controller's states, inside the compiled
    core (the base needs a compiled law).

    Parameters
    ----------
    env : gymnasium.vector.VectorEnv
        A ``SliderCrankImpactVectorEnv`` (possibly wrapped).
    base, scale : as :class:`ResidualWrapper`.
    """

    def __init__(self, env, base="default", scale: Optional[float] = None):
        super().__init__(env)
        from sc_gym.env.single import residual_base, residual_scale

        core = env.unwrapped
        if not hasattr(core, "set_residual"):
            raise ConfigError("ResidualVectorWrapper needs the native SliderCrankImpact-v0 vector env "
                              "(vectorization_mode='vector_entry_point')")
        _check_base(core, base, "ResidualVectorWrapper")
        self.base = residual_base(core, base)
        self.scale = residual_scale(scale, core.current_limit)
        core.set_residual(self.base, self.scale)


def _p_present_space(space):
    """The observation space with one more feature, ``p_present`` in [0, 1] (inside the env's box)."""
    import numpy as np

    return gym.spaces.Box(np.append(space.low, -1.0).astype(np.float32), np.append(space.high, 1.0).astype(np.float32),
                          dtype=np.float32)


class PPresentObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Append ``p_present`` to the observation: 1.0 when the running episode's impact model has the
    free slider P (gmb, cfm, cfm_emc), 0.0 for ``none``.

    In the impact ``none`` cells the plant ignores P, but the observation still gives the gap to its
    place, and B runs through it; a controller made for the scenario is told whether it has P (the
    MPC's contact prediction follows the scenario's impact model), and this feature tells a policy
    the same, never which contact model it is.  With ``impact="random"`` it follows each episode's
    draw (``env.unwrapped.episode_impact``).
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        if not hasattr(env.unwrapped, "episode_impact"):
            raise ConfigError("PPresentObservation needs a SliderCrankImpact env")
        self.observation_space = _p_present_space(env.observation_space)

    def observation(self, observation):
        import numpy as np

        flag = np.float32(self.env.unwrapped.episode_impact != "none")
        return np.append(np.asarray(observation, np.float32), flag)


class PPresentVectorObservation(gym.vector.VectorObservationWrapper):
    """:class:`PPresentObservation` for the native vector env: one ``p_present`` per sub-env, from its
    own episode's impact model (after an autoreset, the new episode's)."""

    def __init__(self, env):
        super().__init__(env)
        if not hasattr(env.unwrapped, "episode_impacts"):
            raise ConfigError("PPresentVectorObservation needs the native SliderCrankImpact vector env")
        self.single_observation_space = _p_present_space(env.single_observation_space)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)

    def observations(self, observations):
        import numpy as np

        flags = np.array([imp != "none" for imp in self.env.unwrapped.episode_impacts], dtype=np.float32)
        return np.column_stack([np.asarray(observations, np.float32), flags])
