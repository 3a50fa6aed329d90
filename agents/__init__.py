"""RL agents and the evaluation harness (layer 4: on the environment, controllers and physics).

* ``sc-gym train`` / ``python -m agents.train --algo sac --config configs/agents/sac_position.yaml
  --seed 0``: training (Stable-Baselines3, rl-zoo-style YAML configs).
* ``agents.load_agent(path)``: a trained or shipped agent with ``make_env``, ``predict``, ``name``,
  ``task``, ``config``.
* ``sc-gym evaluate`` / ``python -m agents.evaluate``: every classical controller and every agent
  over the suite, with statistics, tables and plots (``agents.evaluation.rollout``: the evaluated entries and
  the episode loop; ``agents.evaluation.metrics``; ``agents.evaluation.report``).

The command modules (``train``, ``evaluate``) expose ``add_arguments(parser)`` and ``run(args)``
for the ``sc-gym`` tree (``sc_gym.apps.cli``, the layer above; nothing here imports it).

Importing this package does not import torch; loading an agent does.
"""

from agents.agent import Agent, load_agent, shipped_agents

__all__ = ["Agent", "load_agent", "shipped_agents"]
