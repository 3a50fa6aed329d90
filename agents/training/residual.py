"""Residual agents start as their base (residual policy learning, Silver et al. 2018): the actor's
last layer is zero-initialised, so the untrained deterministic policy outputs a zero residual and
the episode is exactly the base controller's.  Exploration is untouched (SAC's log-std head,
PPO's ``log_std``, TD3's action noise).

Where the last layer is in SB3's policies: SAC ``actor.mu`` (a Linear; the action is tanh of it),
TD3 ``actor.mu`` (Linear ... Linear, Tanh: the last Linear; ``actor_target`` is copied after), PPO
``policy.action_net`` (the Gaussian's mean).
"""

from __future__ import annotations

__all__ = ["zero_init_actor"]


def _last_linear(module):
    import torch.nn as nn

    if isinstance(module, nn.Linear):
        return module
    linears = [m for m in module.modules() if isinstance(m, nn.Linear)]
    if not linears:
        raise ValueError(f"no Linear layer in {module!r}")
    return linears[-1]


def zero_init_actor(model) -> None:
    """Zero the weights and bias of the actor's output layer of an SB3 SAC, TD3 or PPO ``model``
    (in place), so its deterministic action is 0 for every observation."""
    import torch

    policy = model.policy
    if hasattr(policy, "action_net"):  # PPO / A2C
        layer = policy.action_net
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # SAC, TD3
        layer = _last_linear(policy.actor.mu)
    else:
        raise ValueError(f"zero_init_actor: no known actor output layer on {type(policy).__name__}")
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
    target = getattr(policy, "actor_target", None)
    if target is not None:  # TD3: the target actor starts equal to the actor
        target.load_state_dict(policy.actor.state_dict())
