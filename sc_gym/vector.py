"""Compatibility alias of :mod:`sc_gym.env.vector` (the vector face moved there; the registered
vector entry point ``sc_gym.vector:SliderCrankImpactVectorEnv`` keeps working)."""

from sc_gym.env.vector import NoVectorFace, SliderCrankImpactVectorEnv

__all__ = ["NoVectorFace", "SliderCrankImpactVectorEnv"]
