"""The contact gate of a fine-tuned policy (docs/agents.md, "The contact gate").

A speed policy fine-tuned from its distilled start tracks more tightly; on some plants that changes
how slider B meets slider P, from the start's yielding contact (a long, soft force pulse) to a hard
one that costs up to 27 % more. Which of the two happens is decided in the last few centimetres of
B's approach. A config's ``contact_gate`` section hands that window back to the start:

    contact_gate: {distance_m: 0.03, penetration_m: 0.005}

Inside ``-penetration_m < gap < distance_m`` (``gap``: B to P, m, read from the observation's
``gap`` feature, tanh(gap / scale) with the scale of ``configs/env.yaml``) the agent applies its
start's action, elsewhere its own.  ``penetration_m`` bounds the window on the contact side: a
contact model lets B into P by well under a millimetre, and without an impact model (``none``) P
is not there and the gap turns negative as B passes its place, where the fine-tuned policy acts.

The start's weights are ``<agent>/contact_gate/start.zip`` (the distilled policy, the same
observation normalizer as the agent's); :func:`agents.agent.load_agent` loads both, and
:func:`agents.agent.contact_gate_of` builds a config's gate from its env.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from sc_gym.physics.params import ConfigError

__all__ = ["GATE_DEFAULTS", "START_FILE", "ContactGate", "GatedModel", "gate_settings"]

#: the ``contact_gate`` fields (m) and their defaults (``distance_m`` has none)
GATE_DEFAULTS = {"distance_m": None, "penetration_m": 0.005}
#: the start's weights inside an agent's folder
START_FILE = "contact_gate/start.zip"


def gate_settings(cfg: dict) -> Optional[dict]:
    """The config's ``contact_gate`` section with its defaults, or None without one (ConfigError
    naming the field, its value and what is allowed)."""
    section = cfg.get("contact_gate")
    if section is None:
        return None
    name = cfg.get("name")
    if not isinstance(section, dict):
        raise ConfigError(f"config '{name}': contact_gate = {section!r}: must be a mapping of {sorted(GATE_DEFAULTS)}")
    unknown = sorted(set(section) - set(GATE_DEFAULTS))
    if unknown:
        raise ConfigError(f"config '{name}': contact_gate field(s) {unknown} unknown; allowed: {sorted(GATE_DEFAULTS)}")
    out = {**GATE_DEFAULTS, **section}
    for key, v in out.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ConfigError(f"config '{name}': contact_gate.{key} = {v!r}: must be a distance in metres > 0")
    if cfg.get("task") != "speed":
        raise ConfigError(f"config '{name}': contact_gate is for the speed task (its distilled start's contact), "
                          f"not task = {cfg.get('task')!r}")
    return {k: float(v) for k, v in out.items()}


class ContactGate:
    """Where the start acts: ``near(obs)`` is True on the raw observations (one, or a batch)
    whose gap lies in ``(-penetration_m, distance_m)``.

    Parameters
    ----------
    index : int
        The ``gap`` feature's position in the observation.
    scale_m : float
        Its scale (m): the feature is tanh(gap / scale_m).
    distance_m, penetration_m : float
        The window (m), as in the config's ``contact_gate``.
    """

    def __init__(self, index: int, scale_m: float, distance_m: float, penetration_m: float):
        self.index = int(index)
        self.distance_m, self.penetration_m = float(distance_m), float(penetration_m)
        self.lo, self.hi = math.tanh(-self.penetration_m / scale_m), math.tanh(self.distance_m / scale_m)

    @classmethod
    def of(cls, settings: dict, observation_names, scale_m: float) -> "ContactGate":
        """The gate of a config's ``contact_gate`` settings (:func:`gate_settings`) for an env with
        these observation names and gap scale (m)."""
        names = list(observation_names)
        if "gap" not in names:
            raise ConfigError(f"contact_gate: the env's observation has no 'gap' feature ({names})")
        return cls(names.index("gap"), scale_m, settings["distance_m"], settings["penetration_m"])

    def near(self, obs) -> np.ndarray:
        g = np.asarray(obs)[..., self.index]
        return (g > self.lo) & (g < self.hi)

    def __repr__(self) -> str:
        return f"ContactGate(-{self.penetration_m} m < gap < {self.distance_m} m)"


class GatedModel:
    """A policy and its start behind a :class:`ContactGate`, with SB3's ``predict`` on the raw
    observation: the start's action where ``gate.near(obs)``, the policy's elsewhere (both on the
    observation normalized by ``normalizer``, deterministic or not as asked)."""

    def __init__(self, model, start_model, gate: ContactGate, normalizer=None):
        self.model, self.start_model, self.gate, self.normalizer = model, start_model, gate, normalizer

    def predict(self, obs, deterministic: bool = True):
        x = obs if self.normalizer is None else self.normalizer(obs)
        action, _ = self.model.predict(x, deterministic=deterministic)
        near = self.gate.near(obs)
        if np.any(near):
            start, _ = self.start_model.predict(x, deterministic=deterministic)
            action = np.where(np.asarray(near)[..., None], start, action)
        return action, None
