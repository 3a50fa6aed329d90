"""An SB3 ``VecEnv`` over a Gymnasium 1.x ``VectorEnv`` with next-step autoreset.

Stable-Baselines3 expects *same-step* autoreset: when sub-env ``i`` ends at step t, ``step_wait``
returns ``done[i] = True``, the episode's last observation in ``infos[i]["terminal_observation"]``,
``infos[i]["TimeLimit.truncated"] = truncated and not terminated``, and, in ``obs[i]``, the
observation of the *next* episode.  A Gymnasium 1.x vector env with
``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP`` instead returns the last observation in
``obs[i]`` and resets env i on the following ``step`` (ignoring its action there, reward 0).

:class:`Sb3VecEnv` bridges the two with a partial reset: right after a step in which the envs
``done`` ended, it calls ``venv.reset(options={"reset_mask": done})`` (Gymnasium >= 1.1), which
resets just those envs and clears their pending autoreset, and splices their reset observations
into the step's observations.  Every step SB3 sees is then a real transition with the action SB3
chose.  (The alternative, letting the vector env autoreset on the next step and feeding it a dummy
action, would hand SB3 a transition from the terminal observation to the reset observation with
reward 0, or a step without a fresh observation at ``done``; both misalign the data SB3 trains on.)

What the wrapped vector env must provide:

* ``num_envs``, ``single_observation_space``, ``single_action_space``, ``metadata`` with
  ``"autoreset_mode"`` = ``AutoresetMode.NEXT_STEP`` (or its string value ``"NextStep"``),
  ``render_mode``;
* ``step(actions)`` with actions batched as ``(num_envs, *single_action_space.shape)``, returning
  batched obs, rewards ``(num_envs,)``, terminations and truncations ``(num_envs,)`` bool, and the
  info dict of arrays (below);
* ``reset(seed=None | int | list, options=None)``, and ``reset(options={"reset_mask": mask})`` for a
  ``(num_envs,)`` bool ndarray ``mask`` with at least one True: reset only the masked envs (new
  episodes, RNG continuing, no autoreset pending for them afterwards), leave the others untouched;
  it returns the batched observations (only the masked rows are read) and the reset infos
  (only the masked envs' entries are read);
* infos as Gymnasium's vector info: for a key ``k`` of the sub-envs' info, ``info[k]`` is an array
  (``(num_envs, ...)``; object dtype for non-numeric values) or, for a nested dict, a dict of the
  same form, and ``info["_k"]`` a ``(num_envs,)`` bool mask: env i's info has ``k`` iff
  ``info["_k"][i]``.  A key without a mask is taken to be present for every env.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

__all__ = ["Sb3VecEnv", "make_sb3_vec_env", "unbatch_info"]


def make_sb3_vec_env(env="SliderCrankImpact-v1", num_envs: Optional[int] = None, monitor_kwargs: Optional[dict] = None,
                     info_keys: Optional[Sequence[str]] = None, **env_kwargs):
    """A Stable-Baselines3 ``VecEnv`` with episode statistics over a Gymnasium vector env:
    ``VecMonitor(Sb3VecEnv(venv))``.

    SB3 logs episode returns and lengths (``rollout/ep_rew_mean``, ``model.ep_info_buffer``) from
    the ``info["episode"]`` entries a ``Monitor`` or ``VecMonitor`` writes; :class:`Sb3VecEnv` alone
    writes none, so without the monitor SB3 logs no episode at all.

    Parameters
    ----------
    env : str or gymnasium.vector.VectorEnv
        An env id (default ``"SliderCrankImpact-v1"``): its native vector env,
        ``gymnasium.make_vec(env, num_envs, vectorization_mode="vector_entry_point", **env_kwargs)``
        (N envs in one compiled call); or a vector env made already (then no ``num_envs`` nor
        ``env_kwargs``), e.g. ``agents.agent.make_vec_env``'s.
    num_envs : int, optional
        The number of envs for an env id (default 1).
    monitor_kwargs : dict, optional
        Passed to ``VecMonitor`` (``filename``, ``info_keywords``).
    info_keys : sequence of str, optional
        Passed to :class:`Sb3VecEnv`: the env info keys SB3's per-env infos carry (default all).
    **env_kwargs
        The env's arguments for an env id (``task``, ``impact``, ``tau_end``, ...).

    Examples
    --------
    >>> from stable_baselines3 import PPO
    >>> venv = make_sb3_vec_env("SliderCrankImpact-v1", num_envs=8, impact="cfm")  # doctest: +SKIP
    >>> PPO("MlpPolicy", venv).learn(10_000)  # doctest: +SKIP
    """
    from stable_baselines3.common.vec_env import VecMonitor

    if isinstance(env, str):
        import sc_gym  # noqa: F401 - registers the env ids

        venv = gym.make_vec(env, num_envs=1 if num_envs is None else int(num_envs),
                            vectorization_mode="vector_entry_point", **env_kwargs)
    else:
        if num_envs is not None or env_kwargs:
            raise TypeError("make_sb3_vec_env: num_envs and env arguments go with an env id, not with a vector env "
                            f"made already ({env!r})")
        venv = env
    return VecMonitor(Sb3VecEnv(venv, info_keys=info_keys), **(monitor_kwargs or {}))


def _is_next_step(mode) -> bool:
    if mode is None:
        return False
    if isinstance(mode, AutoresetMode):
        return mode == AutoresetMode.NEXT_STEP
    try:
        return AutoresetMode(mode) == AutoresetMode.NEXT_STEP
    except ValueError:
        return False


def _plain(value):
    """A numpy scalar as the Python scalar a single env would give (bool, int, float)."""
    return value.item() if isinstance(value, np.generic) else value


def unbatch_info(info: dict, num_envs: int) -> list[dict]:
    """Per-env info dicts from a Gymnasium vector info dict of arrays with ``_key`` masks.

    Env i gets key ``k`` only where ``info["_k"][i]`` is True (every env when there is no mask);
    nested dicts are unbatched likewise.  Mask keys themselves are dropped.
    """
    out: list[dict] = [{} for _ in range(num_envs)]
    for key, value in info.items():
        if isinstance(key, str) and key.startswith("_") and key[1:] in info:
            continue  # the mask of info[key[1:]]
        mask = info.get(f"_{key}")
        present = np.ones(num_envs, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if isinstance(value, dict):
            per_env = unbatch_info(value, num_envs)
            for i in np.flatnonzero(present):
                out[i][key] = per_env[i]
        else:
            if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype != object:
                values = value.tolist()  # Python scalars, as a single env gives (one call, not one per env)
            else:
                values = [_plain(v) for v in value]
            for i in np.flatnonzero(present).tolist():
                out[i][key] = values[i]
    return out


def _take(obs, space: spaces.Space, rows: np.ndarray):
    """A copy of the batched observation ``obs`` (rows ``rows`` only, or all for None), cast to the space's dtype."""
    if isinstance(space, spaces.Dict):
        return {k: _take(obs[k], s, rows) for k, s in space.spaces.items()}
    if isinstance(space, spaces.Tuple):
        return tuple(_take(o, s, rows) for o, s in zip(obs, space.spaces))
    a = np.asarray(obs)
    if rows is not None:
        a = a[rows]
    return np.array(a, dtype=space.dtype, copy=True)


def _splice(dst, src, space: spaces.Space, rows: np.ndarray) -> None:
    """``dst[rows] = src[rows]`` (in place) for a batched observation of ``space``."""
    if isinstance(space, spaces.Dict):
        for k, s in space.spaces.items():
            _splice(dst[k], src[k], s, rows)
    elif isinstance(space, spaces.Tuple):
        for d, s_, s in zip(dst, src, space.spaces):
            _splice(d, s_, s, rows)
    else:
        dst[rows] = np.asarray(src)[rows]


def _row(obs, space: spaces.Space, i: int):
    if isinstance(space, spaces.Dict):
        return {k: _row(obs[k], s, i) for k, s in space.spaces.items()}
    if isinstance(space, spaces.Tuple):
        return tuple(_row(o, s, i) for o, s in zip(obs, space.spaces))
    return obs[i].copy()


class Sb3VecEnv(VecEnv):
    """Stable-Baselines3 ``VecEnv`` over a Gymnasium 1.x ``VectorEnv`` with next-step autoreset.

    Parameters
    ----------
    venv : gymnasium.vector.VectorEnv
        E.g. ``gymnasium.make_vec("SliderCrankImpact-v0", num_envs=N, vectorization_mode=...)``;
        its ``metadata["autoreset_mode"]`` must be ``AutoresetMode.NEXT_STEP`` and its ``reset``
        must support ``options={"reset_mask": mask}`` (see the module docstring).
    info_keys : sequence of str, optional
        The top-level keys of the vector env's info that the per-env infos carry (their masks
        kept); None (the default): every key.  Unbatching the info into one dict per env is Python
        work per step and env; a training run that reads none of it passes ``()``, and its infos
        then carry only ``TimeLimit.truncated`` and, at an episode's end, ``terminal_observation``
        (all SB3's algorithms, ``VecMonitor`` and ``VecNormalize`` read).

    Notes
    -----
    ``seed(s)`` makes the next ``reset()`` seed env i with ``s + i`` (SB3's convention); later
    resets (the partial resets after an episode end, and ``reset()`` without a new ``seed``)
    continue each env's RNG.
    """

    def __init__(self, venv: gym.vector.VectorEnv, info_keys: Optional[Sequence[str]] = None):
        mode = (getattr(venv, "metadata", None) or {}).get("autoreset_mode")
        if not _is_next_step(mode):
            raise ValueError(
                f"Sb3VecEnv needs a Gymnasium vector env with metadata['autoreset_mode'] = AutoresetMode.NEXT_STEP; "
                f"{venv!r} has {mode!r}.  (SB3's same-step autoreset is rebuilt from next-step autoreset with "
                "reset(options={'reset_mask': ...}); make the vector env with autoreset_mode=NEXT_STEP, the default.)")
        self.venv = venv
        if info_keys is not None and (isinstance(info_keys, str) or not all(isinstance(k, str) for k in info_keys)):
            raise TypeError(f"Sb3VecEnv: info_keys = {info_keys!r}: must be a sequence of info key names or None")
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self._actions: Optional[np.ndarray] = None
        super().__init__(int(venv.num_envs), venv.single_observation_space, venv.single_action_space)

    # ------------------------------------------------------------------ reset / step
    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        opts = self._options
        if any(opts):
            if any(o != opts[0] for o in opts):
                raise NotImplementedError("Sb3VecEnv: a Gymnasium vector env takes one reset options dict for all envs; "
                                          "set_options() was given different options per env")
            options = dict(opts[0])
        else:
            options = None
        obs, info = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = unbatch_info(self._kept(info), self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return _take(obs, self.observation_space, None)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        if isinstance(self.action_space, spaces.Box):
            a = a.astype(self.action_space.dtype, copy=False).reshape((self.num_envs, *self.action_space.shape))
        self._actions = a

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("Sb3VecEnv.step_wait() without step_async()")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self.venv.step(actions)
        obs = _take(obs, self.observation_space, None)  # a copy: the partial reset may reuse the env's buffer
        terminated = np.asarray(terminated, dtype=bool).reshape(self.num_envs)
        truncated = np.asarray(truncated, dtype=bool).reshape(self.num_envs)
        dones = terminated | truncated
        infos = unbatch_info(self._kept(info), self.num_envs)
        for d, cut in zip(infos, (truncated & ~terminated).tolist()):
            d["TimeLimit.truncated"] = cut
        if dones.any():
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = _row(obs, self.observation_space, i)
            reset_obs, reset_info = self.venv.reset(options={"reset_mask": dones.copy()})
            _splice(obs, _take(reset_obs, self.observation_space, None), self.observation_space, dones)
            per_env = unbatch_info(self._kept(reset_info), self.num_envs)
            for i in np.flatnonzero(dones):
                self.reset_infos[i] = per_env[i]
        return obs, np.asarray(rewards, dtype=np.float32).reshape(self.num_envs), dones, infos

    def _kept(self, info: dict) -> dict:
        """The part of a vector info dict that the per-env infos carry (``info_keys`` and their masks)."""
        if self.info_keys is None:
            return info
        return {k: v for k, v in info.items() if k in self.info_keys or (k[:1] == "_" and k[1:] in self.info_keys)}

    # ------------------------------------------------------------------ the rest of the VecEnv API
    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[Optional[np.ndarray]]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)

    def render(self, mode: Optional[str] = None) -> Optional[np.ndarray]:
        if self.render_mode == "human" and mode in (None, "human"):
            self.venv.render()
            return None
        return super().render(mode=mode)

    def _sub_envs(self, indices: VecEnvIndices, what: str) -> list:
        """The sub-env objects of ``indices`` (a SyncVectorEnv's ``envs``)."""
        envs = getattr(self.venv, "envs", None)
        if envs is None:
            raise NotImplementedError(f"Sb3VecEnv.{what}: {type(self.venv).__name__} has neither per-env objects "
                                      "(SyncVectorEnv's envs) nor a batched method for all envs at once")
        return [envs[i] for i in self._get_indices(indices)]

    def _all(self, indices: VecEnvIndices) -> bool:
        return indices is None or sorted(self._get_indices(indices)) == list(range(self.num_envs))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per-env attributes through ``venv.get_attr`` (Sync/AsyncVectorEnv); for a vector env
        without ``get_attr`` (a native batched env), the vector env's own attribute, repeated."""
        idx = list(self._get_indices(indices))
        getter = getattr(self.venv, "get_attr", None)
        if getter is not None:
            values = getter(attr_name)
            return [values[i] for i in idx]
        if hasattr(self.venv, attr_name):
            return [getattr(self.venv, attr_name)] * len(idx)
        raise AttributeError(f"{type(self.venv).__name__} has no attribute {attr_name!r} and no get_attr()")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if self._all(indices) and hasattr(self.venv, "set_attr"):
            self.venv.set_attr(attr_name, value)
            return
        for env in self._sub_envs(indices, "set_attr"):
            env.set_wrapper_attr(attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        if self._all(indices) and hasattr(self.venv, "call"):
            return list(self.venv.call(method_name, *method_args, **method_kwargs))
        return [env.get_wrapper_attr(method_name)(*method_args, **method_kwargs)
                for env in self._sub_envs(indices, "env_method")]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Always False: the sub-envs of a vector env are not SB3-visible gym.Env wrappers."""
        return [False] * len(list(self._get_indices(indices)))

    def __repr__(self) -> str:
        return f"Sb3VecEnv({self.venv!r})"
