"""An env that draws the impact model per episode (``impact="random"`` or a list) runs each episode
as an env of that one model does (docs/env.md, "Impact models").

Ground truth: the episode of an env built with the drawn model alone, same seed, same base. The
case that once failed: ``lqr_speed``'s impact feed-forward is made for the scenario's impact, and
in the mix's ``none`` episodes it fired its pulse as B passed the place of a P that is not there
(a +-5 A current for one step; two such episodes cost 3.6 and 3.9x the none env's).
"""

import numpy as np
import pytest

from agents.agent import make_env, make_native_vec_env
from agents.evaluation.rollout import rollout, vector_rollout, zero_residual

SEEDS = [500000, 500001, 500002, 500003, 500004, 500005]  # draws none, gmb, cfm and cfm_emc among them


def config(base):
    return {"env_id": "SliderCrankImpact-v1", "task": "speed", "env_kwargs": {"task": "speed", "randomize": True},
            "wrapper": {"residual": True, "base": base}}


@pytest.mark.parametrize("base", ["lqr_speed", "vsc_speed"])
def test_mix_episodes_are_the_single_model_envs_episodes(base):
    cfg = config(base)
    mix = make_native_vec_env(cfg, len(SEEDS), impact="random")
    try:
        costs = [-ep.ret for ep in vector_rollout(mix, zero_residual, SEEDS)]
        drawn = list(mix.unwrapped.episode_impacts)
    finally:
        mix.close()
    assert "none" in drawn and len(set(drawn)) >= 3
    for imp in set(drawn):
        seeds = [s for s, d in zip(SEEDS, drawn) if d == imp]
        alone = make_native_vec_env(cfg, len(seeds), impact=imp)
        try:
            expected = [-ep.ret for ep in vector_rollout(alone, zero_residual, seeds)]
        finally:
            alone.close()
        np.testing.assert_allclose([c for c, d in zip(costs, drawn) if d == imp], expected, rtol=1e-12, err_msg=imp)


def test_list_of_none_is_the_none_env_on_the_single_face():
    cfg = config("lqr_speed")
    costs = {}
    for imp in ("none", ["none"]):
        env = make_env(cfg, impact=imp)
        try:
            costs[str(imp)] = rollout(env, zero_residual, 500001).ret
        finally:
            env.close()
    assert costs["none"] == pytest.approx(costs["['none']"], rel=1e-12)
