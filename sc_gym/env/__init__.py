"""The environment layer: ``SliderCrankImpact-v0`` / ``-v1`` (see ``docs/env.md``).

* ``core``, ``step``, ``handoff``: the compiled env core (N envs in arrays), its compiled step and
  the hand-off of env ranges to worker threads;
* ``tracking``, ``reward``, ``observation``, ``termination``, ``randomization``: the task's
  swappable parts;
* ``single``, ``vector``: the single-env and vector faces; ``wrappers``; ``render``.

``sc_gym.env:SliderCrankImpactEnv`` is the registered entry point.
"""

from sc_gym.env.single import SliderCrankImpactEnv

__all__ = ["SliderCrankImpactEnv"]
