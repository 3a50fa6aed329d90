"""sc-gym: a motion-control benchmark of the motor-driven flexible slider-crank under impact.

Layers (imports point down only): physics (``params``, ``dynamics``, ``impact``, ``simulate``),
controllers (the top-level ``baselines`` package), environment, agents.
"""

from .dynamics import SliderCrankModel
from .impact import ImpactEvent
from .params import ConfigError, Rig, Scenario, load_rig, load_scenario, scenario_names
from .simulate import PlantState, Trajectory, simulate

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "ImpactEvent",
    "PlantState",
    "Rig",
    "Scenario",
    "SliderCrankModel",
    "Trajectory",
    "load_rig",
    "load_scenario",
    "scenario_names",
    "simulate",
]
