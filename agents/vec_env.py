"""Compatibility alias of :mod:`agents.training.vec_env` (``from agents.vec_env import Sb3VecEnv``
keeps working)."""

from agents.training.vec_env import Sb3VecEnv, unbatch_info

__all__ = ["Sb3VecEnv", "unbatch_info"]
