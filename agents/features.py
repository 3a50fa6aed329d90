"""Policy input features computed inside the policy (an SB3 features extractor), so the env, its
observation normalization and every caller of the policy stay as they are (docs/agents.md,
"A finer gap feature").

:class:`FineGapFeatures` appends one feature to the normalized observation: the gap from B to P on a
finer scale, ``tanh(gap / scale)``.  The env's own ``gap`` feature is ``tanh(gap / 0.05 m)``
(``configs/env.yaml``); normalized over whole episodes, the last millimetres before a contact and the
contact's penetration move it by a few thousandths, too little for a small network to resolve, while
the MPC's currents change most there.  The extractor recovers the gap in metres from the normalized
feature (the normalizer's mean and std of the gap column, kept as buffers), and normalizes the new
feature by its own statistics over the distillation's first round (buffers too, so they are saved in
``model.zip`` and restored by ``PPO.load``).

A config names the extractor in ``hyperparameters.policy_kwargs``::

    policy_kwargs: {features_extractor: fine_gap, features_extractor_kwargs: {scale: 0.003}}

and :func:`resolve_policy_kwargs` turns the name into the class with the env's gap column and scale.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FEATURE_EXTRACTORS", "FineGapFeatures", "resolve_policy_kwargs", "set_feature_statistics"]


def _base():
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    return BaseFeaturesExtractor


class FineGapFeatures(_base()):
    """The normalized observation and ``tanh(gap / scale)``, normalized (module docstring).

    Parameters
    ----------
    observation_space : gymnasium.spaces.Box
        The env's observation space (1-D).
    gap_index : int
        The column of the env's ``gap`` feature.
    env_scale : float
        The env's gap scale, m: its feature is ``tanh(gap / env_scale)``.
    scale : float
        The new feature's scale, m.
    """

    #: a tanh feature is clamped this far inside (-1, 1) before atanh (float32: |t| < 1 - 6e-8)
    EDGE = 1e-6

    def __init__(self, observation_space, gap_index: int = 14, env_scale: float = 0.05, scale: float = 0.003):
        import torch

        super().__init__(observation_space, features_dim=int(observation_space.shape[0]) + 1)
        if not 0 <= int(gap_index) < observation_space.shape[0]:
            raise ValueError(f"gap_index = {gap_index}: the observation has {observation_space.shape[0]} features")
        for name, v in (("env_scale", env_scale), ("scale", scale)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v) and v > 0):
                raise ValueError(f"FineGapFeatures: {name} = {v!r} m: must be a number > 0")
        self.gap_index, self.env_scale, self.scale = int(gap_index), float(env_scale), float(scale)
        # statistics: the gap column's normalization (mean, std) and the new feature's own
        for name, v in (("gap_mean", 0.0), ("gap_std", 1.0), ("feature_mean", 0.0), ("feature_std", 1.0)):
            self.register_buffer(name, torch.tensor(v, dtype=torch.float32))

    def fine_gap(self, normalized_gap):
        """``tanh(gap / scale)`` from the normalized gap column (a tensor)."""
        import torch

        t = (normalized_gap * self.gap_std + self.gap_mean).clamp(-1.0 + self.EDGE, 1.0 - self.EDGE)
        return torch.tanh(torch.atanh(t) * (self.env_scale / self.scale))

    def forward(self, observations):
        import torch

        f = (self.fine_gap(observations[:, self.gap_index]) - self.feature_mean) / self.feature_std
        return torch.cat([observations, f.unsqueeze(1)], dim=1)

    def set_statistics(self, normalizer, raw_obs: np.ndarray) -> None:
        """Take the gap column's normalization from ``normalizer`` (an
        :class:`agents.agent.ObsNormalizer`) and the new feature's mean and std from the raw
        observations ``raw_obs`` (rows)."""
        import torch

        i = self.gap_index
        gap_std = float(np.sqrt(normalizer.var[i] + normalizer.eps))
        t = np.clip(np.asarray(raw_obs, np.float64)[:, i], -1.0 + self.EDGE, 1.0 - self.EDGE)
        f = np.tanh(np.arctanh(t) * self.env_scale / self.scale)
        with torch.no_grad():
            self.gap_mean.fill_(float(normalizer.mean[i]))
            self.gap_std.fill_(gap_std)
            self.feature_mean.fill_(float(f.mean()))
            self.feature_std.fill_(float(np.sqrt(f.var() + normalizer.eps)))


#: the extractors a config may name in ``policy_kwargs.features_extractor``
FEATURE_EXTRACTORS = {"fine_gap": FineGapFeatures}


def resolve_policy_kwargs(policy_kwargs: dict, observation_names, observation_scales: dict, where: str) -> dict:
    """``policy_kwargs`` with a named ``features_extractor`` replaced by SB3's
    ``features_extractor_class`` and its kwargs completed with the env's gap column and scale.

    Raises ConfigError naming ``where`` (the config) for an unknown name or kwarg."""
    from sc_gym.physics.params import ConfigError

    kw = dict(policy_kwargs or {})
    name = kw.pop("features_extractor", None)
    if name is None:
        return kw
    if name not in FEATURE_EXTRACTORS:
        raise ConfigError(f"{where}: policy_kwargs.features_extractor = {name!r}: must be one of "
                          f"{sorted(FEATURE_EXTRACTORS)}")
    given = dict(kw.get("features_extractor_kwargs") or {})
    unknown = sorted(set(given) - {"scale"})
    if unknown:
        raise ConfigError(f"{where}: policy_kwargs.features_extractor_kwargs {unknown} unknown; allowed: ['scale'] "
                          "(m, the fine gap feature's scale)")
    scale = given.get("scale", 0.003)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (np.isfinite(scale) and scale > 0):
        raise ConfigError(f"{where}: policy_kwargs.features_extractor_kwargs.scale = {scale!r}: must be a number "
                          "> 0 (m)")
    names = list(observation_names)
    kw["features_extractor_class"] = FEATURE_EXTRACTORS[name]
    kw["features_extractor_kwargs"] = {"gap_index": names.index("gap"), "env_scale": float(observation_scales["gap"]),
                                       "scale": float(scale)}
    return kw


def set_feature_statistics(policy, normalizer, raw_obs: np.ndarray) -> None:
    """Set the statistics of ``policy``'s features extractor(s) that have any (a no-op for SB3's own)."""
    seen = set()
    for ex in (policy.features_extractor, getattr(policy, "pi_features_extractor", None),
               getattr(policy, "vf_features_extractor", None)):
        if ex is not None and id(ex) not in seen and hasattr(ex, "set_statistics"):
            ex.set_statistics(normalizer, raw_obs)
        seen.add(id(ex))
