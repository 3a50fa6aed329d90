"""sc-gym: a motion-control benchmark of the motor-driven flexible slider-crank under impact.

Layers (imports point down only): physics (``params``, ``dynamics``, ``impact``, ``simulate``),
controllers (the top-level ``baselines`` package), environment, agents.
"""

from .dynamics import SliderCrankModel
from .impact import ImpactEvent
from .params import ConfigError, Rig, Scenario, load_rig, load_scenario, scenario_names
from .simulate import PlantState, Trajectory, simulate

__version__ = "0.1.0"

ENV_ID = "SliderCrankImpact-v0"


def _register() -> None:
    """Register the env with Gymnasium (by entry point: nothing heavy is imported here)."""
    from gymnasium.envs.registration import register, registry

    if ENV_ID not in registry:
        # the env truncates itself at tau_end, so make-time overrides of tau_end/control_dt work
        register(id=ENV_ID, entry_point="sc_gym.env:SliderCrankImpactEnv",
                 vector_entry_point="sc_gym.vector:SliderCrankImpactVectorEnv", max_episode_steps=None)


_register()

__all__ = [
    "ENV_ID",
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
