"""The p_present observation feature (sc_gym.env.wrappers.PPresentObservation and its vector face):
1.0 in an episode whose impact model has P, 0.0 in an impact-"none" episode, appended to the env's
own observation; ground truth is the single env's draw of the episode's impact model for the same
seed, and the unwrapped env's observation."""

import numpy as np
import pytest

from agents.agent import load_config, make_env, make_native_vec_env
from agents.training import distill as dm
from sc_gym import ConfigError
from sc_gym.env.wrappers import PPresentObservation

from test_distill import small_config


def config(**kw):
    cfg = load_config("configs/agents/ppo_position_distill.yaml")
    cfg = {**cfg, "observe_p_present": True, **kw}
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "tau_end": 3.0}  # 30 steps: autoresets within the test
    return cfg


def test_the_single_env_appends_whether_the_episode_has_p():
    cfg = config()
    env = make_env(cfg)
    plain = make_env({**cfg, "observe_p_present": False})
    assert env.observation_space.shape == (plain.observation_space.shape[0] + 1,)
    seen = set()
    for seed in range(12):
        obs, _ = env.reset(seed=seed)
        ref, _ = plain.reset(seed=seed)
        imp = env.unwrapped.episode_impact
        seen.add(imp)
        assert obs[-1] == float(imp != "none") and np.array_equal(obs[:-1], ref)
        for _ in range(3):
            obs, *_ = env.step(np.zeros(1, np.float32))
            ref, *_ = plain.step(np.zeros(1, np.float32))
            assert obs[-1] == float(imp != "none") and np.array_equal(obs[:-1], ref)
    assert "none" in seen and len(seen) > 1  # both values occur
    assert env.observation_space.contains(obs)


def test_the_vector_env_follows_each_sub_envs_episode_through_autoresets():
    """At reset, sub-env i's flag is the single env's for its seed; after every autoreset it is
    the new episode's; the other features are the unwrapped vector env's."""
    cfg = config()
    seeds = list(range(100, 108))
    venv = make_native_vec_env(cfg, len(seeds))
    plain = make_native_vec_env({**cfg, "observe_p_present": False}, len(seeds))
    single = make_env(cfg)
    obs, _ = venv.reset(seed=seeds)
    ref, _ = plain.reset(seed=seeds)
    for i, s in enumerate(seeds):
        single.reset(seed=s)
        assert obs[i, -1] == float(single.unwrapped.episode_impact != "none")
    np.testing.assert_array_equal(obs[:, :-1], ref)
    resets = 0
    for _ in range(70):  # past two episode ends: the autoresets draw new episodes
        obs, _, term, trunc, _ = venv.step(np.zeros((len(seeds), 1), np.float32))
        ref, *_ = plain.step(np.zeros((len(seeds), 1), np.float32))
        flags = np.array([imp != "none" for imp in venv.unwrapped.episode_impacts], np.float32)
        np.testing.assert_array_equal(obs[:, -1], flags)
        np.testing.assert_array_equal(obs[:, :-1], ref)
        resets += int(np.sum(term | trunc))
    assert resets >= len(seeds)
    assert venv.single_observation_space.shape == (ref.shape[1] + 1,)


def test_the_distillation_labels_carry_the_flag():
    cfg = small_config(observe_p_present=True)
    ep = dm.label_episode(cfg, "none", 123, "lqr_reward")
    assert ep["obs"].shape == (400, 18) and (ep["obs"][:, -1] == 0.0).all()
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "impact": "cfm"}
    ep = dm.label_episode(cfg, "cfm", 123, "lqr_reward")
    assert (ep["obs"][:, -1] == 1.0).all()


def test_a_bad_flag_is_refused(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("name: x\nalgo: ppo\ntask: position\nenv_kwargs: {task: position}\nobserve_p_present: 1\n")
    with pytest.raises(ConfigError, match=r"observe_p_present = 1: must be true or false"):
        load_config(p)
    with pytest.raises(ConfigError, match="needs a SliderCrankImpact env"):
        import gymnasium as gym

        PPresentObservation(gym.make("CartPole-v1"))
