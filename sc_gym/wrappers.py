"""Compatibility alias of :mod:`sc_gym.env.wrappers` (``from sc_gym.wrappers import
ResidualWrapper`` keeps working)."""

from sc_gym.env.wrappers import ResidualVectorWrapper, ResidualWrapper

__all__ = ["ResidualVectorWrapper", "ResidualWrapper"]
