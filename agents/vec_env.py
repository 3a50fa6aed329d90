"""Compatibility alias of :mod:`agents.training.vec_env` (``from agents.vec_env import Sb3VecEnv``
keeps working)."""

from agents.training.vec_env import Sb3VecEnv, make_sb3_vec_env, unbatch_info

__all__ = ["Sb3VecEnv", "make_sb3_vec_env", "unbatch_info"]
