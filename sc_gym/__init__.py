"""sc-gym: a motion-control benchmark of the motor-driven flexible slider-crank under impact.

Layers (imports point down only): physics (``params``, ``dynamics``, ``impact``, ``simulate``),
controllers (the top-level ``baselines`` package), environment, agents.
"""

from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.impact import ImpactEvent
from sc_gym.physics.params import ConfigError, Rig, Scenario, load_rig, load_scenario, scenario_names
from sc_gym.simulation.simulate import PlantState, Trajectory, simulate

__version__ = "0.1.0"

ENV_ID = "SliderCrankImpact-v0"
#: v1 (docs/env.md): current-rate and speed-error terms, running costs integrated over the interval,
#: the previous current in the observation; v0 stays registered, frozen
ENV_ID_V1 = "SliderCrankImpact-v1"


def _register() -> None:
    """Register the env with Gymnasium (by entry point: nothing heavy is imported here)."""
    from gymnasium.envs.registration import register, registry

    # the env truncates itself at tau_end, so make-time overrides of tau_end/control_dt work; with no
    # TimeLimit here the made env's spec reports its own step count (SliderCrankImpactEnv.spec)
    for env_id, version in ((ENV_ID, 0), (ENV_ID_V1, 1)):
        if env_id not in registry:
            register(id=env_id, entry_point="sc_gym.env:SliderCrankImpactEnv",
                     vector_entry_point="sc_gym.env.vector:SliderCrankImpactVectorEnv", max_episode_steps=None,
                     kwargs={"version": version})


_register()

__all__ = [
    "ENV_ID",
    "ENV_ID_V1",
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
