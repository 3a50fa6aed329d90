"""The scenario switch of an agent (docs/agents.md, "The scenario switch").

The env tells a policy whether the running episode has the free slider P (the ``p_present``
observation bit, :class:`sc_gym.env.wrappers.PPresentObservation`), as the MPC is told. An agent with
a ``scenario_switch`` section acts with its own policy when P is absent and hands the episodes
with P to another trained agent, kept in a folder of its own inside the agent's folder::

    scenario_switch: {p_present: p_present}

Gain scheduling on an observed scenario variable: neither policy sees which contact model the
plant has, and at inference neither calls an expert.  The agent's own config must observe
``p_present`` (its policy was trained with the bit); the inner agent is a complete agent folder
(``model.zip``, ``config.yaml``, its own observation normalizer) of the same task, env and
residual wrapper, trained with or without the bit (without it, it gets the observation minus the
bit).  :func:`agents.agent.load_agent` loads both; :func:`agents.training.ship.ship_switch`
composes one from two finished agents.
"""

from __future__ import annotations

from pathlib import PurePosixPath
from typing import Callable, Optional

import numpy as np

from sc_gym.physics.params import ConfigError

__all__ = ["SWITCH_FIELDS", "SwitchedPolicy", "check_switch_pair", "switch_settings"]

#: the ``scenario_switch`` fields: the inner agent's folder (relative to the agent's folder)
SWITCH_FIELDS = ("p_present",)
#: the config fields the two agents of a switch must share (one env, one action)
SHARED_FIELDS = ("task", "env_id", "env_kwargs", "wrapper", "algo")


def switch_settings(cfg: dict) -> Optional[dict]:
    """The config's ``scenario_switch`` section, or None without one (ConfigError naming the
    field, its value and what is allowed)."""
    section = cfg.get("scenario_switch")
    if section is None:
        return None
    name = cfg.get("name")
    if not isinstance(section, dict):
        raise ConfigError(f"config '{name}': scenario_switch = {section!r}: must be a mapping "
                          f"{{p_present: <folder of the agent that acts when P is present>}}")
    unknown = sorted(set(section) - set(SWITCH_FIELDS))
    missing = [k for k in SWITCH_FIELDS if k not in section]
    if unknown or missing:
        raise ConfigError(f"config '{name}': scenario_switch fields {sorted(section)}: must be exactly "
                          f"{list(SWITCH_FIELDS)}")
    folder = section["p_present"]
    parts = PurePosixPath(folder).parts if isinstance(folder, str) else ()
    if not parts or PurePosixPath(folder).is_absolute() or ".." in parts or "\\" in folder:
        raise ConfigError(f"config '{name}': scenario_switch.p_present = {folder!r}: must be a folder name inside "
                          "the agent's folder (relative, without '..')")
    if not cfg.get("observe_p_present", False):
        raise ConfigError(f"config '{name}': scenario_switch needs observe_p_present: true (the switch reads the "
                          "observation's p_present bit, and the agent's own policy acts when it is 0)")
    return {"p_present": folder}


def check_switch_pair(cfg: dict, inner: dict, where) -> None:
    """The inner agent's config fits the switching agent's (ConfigError naming ``where`` and the
    field): the fields of :data:`SHARED_FIELDS` equal, and no switch of its own."""
    if inner.get("scenario_switch") is not None:
        raise ConfigError(f"{where}: the agent a scenario switch hands P's episodes to has a scenario_switch of its "
                          "own; one level is allowed")
    for key in SHARED_FIELDS:
        if cfg.get(key) != inner.get(key):
            raise ConfigError(f"{where}: {key} = {inner.get(key)!r}, but the switching agent's is {cfg.get(key)!r}; "
                              f"the two agents of a switch must share {list(SHARED_FIELDS)}")


class SwitchedPolicy:
    """The action of a scenario switch on raw observations (one, or a batch; the ``p_present``
    bit last): ``absent`` (a callable ``obs -> action``) on the rows whose bit is 0, ``present``
    (an :class:`agents.agent.Agent`) on the rows whose bit is 1, given the observation without the
    bit unless its config observes it."""

    def __init__(self, absent: Callable, present, present_sees_bit: bool):
        self.absent, self.present, self.present_sees_bit = absent, present, bool(present_sees_bit)

    def predict(self, obs, deterministic: bool = True) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        batch = obs[None] if obs.ndim == 1 else obs
        has_p = batch[:, -1] > 0.5
        out = None
        for rows, act in ((~has_p, self.absent), (has_p, self._present)):
            if rows.any():
                a = np.asarray(act(batch[rows], deterministic))
                if out is None:
                    out = np.empty((len(batch),) + a.shape[1:], a.dtype)
                out[rows] = a
        return out[0] if obs.ndim == 1 else out

    def _present(self, obs, deterministic):
        return self.present.predict(obs if self.present_sees_bit else obs[:, :-1], deterministic=deterministic)

    def __repr__(self) -> str:
        return f"SwitchedPolicy(p_present -> {self.present.name!r})"
