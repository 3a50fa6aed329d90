"""The physics layer: the rig and scenario configs, the reduced flexible slider-crank model
(paper eq. 3-5, 17), the impact models (GMB, CFM, CFM+EMC), the task's reference models (eq. 46, 47),
the compiled kernels and validity figures, and the FE fidelity cross-check.

Nothing here runs a simulation loop, a controller or an env (see ``docs/architecture.md``).
"""

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.impact import ImpactEvent
from sc_gym.physics.params import ConfigError, Rig, Scenario, load_rig, load_scenario, scenario_names

__all__ = ["ConfigError", "ImpactEvent", "Rig", "Scenario", "SliderCrankModel", "load_rig", "load_scenario",
           "scenario_names"]
