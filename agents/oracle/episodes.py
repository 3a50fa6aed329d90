"""A cell's episodes in the real env: a classical controller's closed-loop episode (the warm starts) and the open-loop replay of a current sequence, which prices every oracle solution (see ``docs/oracle.md``)."""

from __future__ import annotations

from typing import Optional

import gymnasium as gym
import numpy as np

from agents.oracle.cache import DEFAULT_VERSION, SCENARIO, cell_env, env_id, reset_seed
from sc_gym.env.episode import record_episode
from sc_gym.env.wrappers import ResidualWrapper
from sc_gym.oracle.problem import OracleError

__all__ = ["cell_episode", "run_controller", "replay", "env_state_after"]


def cell_episode(env, actions) -> dict:
    """Step ``env`` (reset) with the actions, collecting cost (-return), its terms and the trace."""
    core = env.unwrapped
    fields = {"current_A": lambda info: info["current"], "theta_rad": lambda info: float(core.plant_state.q[0]),
              "G_norm_m": lambda info: info["G_norm"], "tau": lambda info: info["tau"],
              "reference": lambda info: info["reference"]}
    rec = record_episode(env, actions, fields, reset=False, terms=core.spec_.term_columns)
    out = dict(rec.series)
    out["impacts"] = rec.impacts
    out["cost"] = -rec.ret
    out["terms"] = {k: -v for k, v in rec.terms.items()}
    out["diverged"] = rec.terminated
    return out


def run_controller(task: str, impact: str, seed: Optional[int], name: str, version: str = DEFAULT_VERSION) -> dict:
    """A classical controller's episode in the env (ResidualWrapper, zero residual)."""
    env = ResidualWrapper(gym.make(env_id(version), task=task, impact=impact, scenario=SCENARIO,
                                   randomize=seed is not None, disable_env_checker=True), base=name)
    env.reset(seed=reset_seed(seed))
    zero = np.zeros(1)
    return cell_episode(env, (zero for _ in range(env.unwrapped.n_steps)))


def replay(task: str, impact: str, seed: Optional[int], u, version: str = DEFAULT_VERSION) -> dict:
    """Replay the currents ``u`` (A) open-loop in the raw env (action = U / current_limit)."""
    env = cell_env(task, impact, seed, version)
    limit = env.unwrapped.current_limit
    return cell_episode(env, (np.array([float(x) / limit]) for x in u))


def env_state_after(task, impact, seed, u, n_steps, version: str = DEFAULT_VERSION) -> np.ndarray:
    """The env's plant state vector ``[q, q', x_P, v_P]`` (tau units) after replaying the first
    ``n_steps`` currents of ``u`` (A)."""
    env = cell_env(task, impact, seed, version)
    limit = env.unwrapped.current_limit
    for x in u[:n_steps]:
        _, _, term, _, _ = env.step(np.array([float(x) / limit]))
        if term:
            raise OracleError("the replay diverged before the stage cut", 0)
    return env.unwrapped.state_vector[: 2 * env.unwrapped.plant_model.n_q + 2].copy()

