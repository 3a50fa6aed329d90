"""The fine gap feature computed inside the policy (agents.features).

Ground truth is the plant's own geometry: the gap from B to P, m, from the state vector (crank
angle, x_P) and the rig's crank and rod lengths, by the slider-crank's closed-form x_B; the
feature must be tanh(gap / scale) of it, recovered from the normalized observation the policy sees.
"""

import json
import math

import numpy as np
import pytest

from agents.agent import CLIP_OBS, load_agent, load_config, make_env
from agents.features import FineGapFeatures, resolve_policy_kwargs
from agents.training import distill as dm
from sc_gym import ConfigError
from sc_gym.env.single import env_config

from test_distill import small_config

SCALE = 0.003  # m


def contact_episode(seed=3):
    """Raw observations of a nominal CFM position episode under lqr_reward (a zero residual) and
    the plant's gap, m, at each of them (positive: apart)."""
    cfg = load_config("configs/agents/ppo_position_distill.yaml")
    env = make_env(cfg, impact="cfm", randomize=False)
    u = env.unwrapped
    rig, side = u.plant_rig, u.side
    r, l, k = rig.crank_length, rig.rod_length, u.plant_model.n_q
    obs, gaps = [], []
    o, _ = env.reset(seed=seed)
    for _ in range(300):
        y = u.state_vector
        x_b = r * math.cos(y[0]) + math.sqrt(l * l - (r * math.sin(y[0])) ** 2)
        obs.append(o)
        gaps.append(-side * (x_b - y[2 * k]))  # the penetration's opposite
        o, *_ = env.step(np.zeros(1, np.float32))
    return np.array(obs), np.array(gaps), u.observation_names


def extractor_for(obs, names):
    import gymnasium as gym

    kw = resolve_policy_kwargs({"features_extractor": "fine_gap", "features_extractor_kwargs": {"scale": SCALE}},
                               names, env_config()["observation_scales"], "test")
    ex = kw["features_extractor_class"](gym.spaces.Box(-1, 1, (obs.shape[1],), np.float32),
                                        **kw["features_extractor_kwargs"])
    norm = dm.obs_statistics(obs, CLIP_OBS)
    ex.set_statistics(norm, obs)
    return ex, norm


def test_the_fine_gap_feature_is_tanh_of_the_plant_gap_on_its_scale():
    """From the normalized observation, the extractor's added column is tanh(gap / 3 mm) of the
    plant's gap (normalized by its own statistics), in the approach, the contact and the rebound;
    the observation's own columns pass unchanged."""
    import torch

    obs, gaps, names = contact_episode()
    assert (gaps < 0).any() and (np.abs(gaps) < SCALE).sum() >= 5  # the episode has a contact and its last mm
    ex, norm = extractor_for(obs, names)
    x = torch.as_tensor(norm(obs))
    with torch.no_grad():
        out = ex(x).numpy()
    assert out.shape == (len(obs), obs.shape[1] + 1)
    np.testing.assert_array_equal(out[:, :-1], x.numpy())
    feature = out[:, -1] * float(ex.feature_std) + float(ex.feature_mean)
    near = np.abs(gaps) < 0.03  # where tanh(gap / 0.05) is not flat in float32
    np.testing.assert_allclose(feature[near], np.tanh(gaps[near] / SCALE), atol=2e-3)
    assert np.abs(feature[near]).min() < 0.5  # the fine feature resolves the contact's millimetres


def test_the_statistics_normalize_the_added_feature():
    """After set_statistics the added column has mean 0 and std 1 over the data it was set on."""
    import torch

    obs, _, names = contact_episode()
    ex, norm = extractor_for(obs, names)
    with torch.no_grad():
        f = ex(torch.as_tensor(norm(obs))).numpy()[:, -1]
    assert abs(f.mean()) < 1e-3 and f.std() == pytest.approx(1.0, rel=1e-3)


@pytest.mark.parametrize("kwargs, match", [
    ({"features_extractor": "finer_gap"}, r"features_extractor = 'finer_gap': must be one of \['fine_gap'\]"),
    ({"features_extractor": "fine_gap", "features_extractor_kwargs": {"width": 1}}, r"\['width'\] unknown; allowed"),
    ({"features_extractor": "fine_gap", "features_extractor_kwargs": {"scale": -0.003}}, r"scale = -0.003: must be"),
    ({"features_extractor": "fine_gap", "features_extractor_kwargs": {"scale": True}}, r"scale = True: must be"),
])
def test_a_bad_extractor_is_refused_by_name(kwargs, match):
    names = make_env(load_config("configs/agents/ppo_position_distill.yaml")).unwrapped.observation_names
    with pytest.raises(ConfigError, match=match):
        resolve_policy_kwargs(kwargs, names, env_config()["observation_scales"], "config 'x'")


@pytest.fixture(scope="module")
def gap_run(tmp_path_factory):
    """A smoke-size distill + fine-tune run with the fine gap feature, on CFM plants."""
    from agents.training.train import train

    cfg = small_config(name="tiny_distill_gap")
    cfg["env_kwargs"] = {**cfg["env_kwargs"], "impact": "cfm"}
    hp = cfg["hyperparameters"]
    hp["policy_kwargs"] = {**hp["policy_kwargs"], "features_extractor": "fine_gap",
                           "features_extractor_kwargs": {"scale": SCALE}}
    return cfg, train(cfg, 0, tmp_path_factory.mktemp("runs"), progress=False)


def test_a_run_with_the_feature_ships_an_agent_that_computes_it(gap_run):
    """The trained agent loads with its extractor, whose statistics are the distillation's (the
    gap column's normalization, the feature's over round 0's labels); its action is the policy's
    mean on the observation plus the feature computed independently (NumPy, float64); the
    students' sidecars name the extractor."""
    import torch

    cfg, run = gap_run
    agent = load_agent(run)
    ex = agent.model.policy.features_extractor
    assert isinstance(ex, FineGapFeatures) and agent.model.policy.mlp_extractor.policy_net[0].in_features == 18
    gi = ex.gap_index
    norm = agent.obs_normalizer
    assert float(ex.gap_mean) == pytest.approx(norm.mean[gi], rel=1e-6)
    assert float(ex.gap_std) == pytest.approx(math.sqrt(norm.var[gi] + norm.eps), rel=1e-6)
    round0 = dm.load_labels(sorted((run / "distill" / "labels" / "round0").glob("seed*.npz")))["obs"]
    f0 = np.tanh(np.arctanh(np.clip(round0[:, gi].astype(np.float64), -1 + 1e-6, 1 - 1e-6)) * 0.05 / SCALE)
    assert float(ex.feature_mean) == pytest.approx(f0.mean(), abs=1e-6)
    assert float(ex.feature_std) == pytest.approx(f0.std(), rel=1e-4)
    side = json.loads((run / "distill" / "student_round1.residual.json").read_text())
    assert side["features"] == {"name": "fine_gap", "kwargs": {"scale": SCALE}}

    env = agent.make_env()
    obs, _ = env.reset(seed=7)
    for _ in range(5):
        obs, *_ = env.step(agent.predict(obs))
    x = norm(obs[None])
    gap = np.arctanh(np.clip(x[0, gi] * math.sqrt(norm.var[gi] + norm.eps) + norm.mean[gi], -1 + 1e-6, 1 - 1e-6)) * 0.05
    feats = np.concatenate([x[0], [(np.tanh(gap / SCALE) - f0.mean()) / f0.std()]]).astype(np.float32)
    pol = agent.model.policy
    with torch.no_grad():
        mean = pol.action_net(pol.mlp_extractor.forward_actor(torch.as_tensor(feats[None]))).numpy()
    np.testing.assert_allclose(agent.predict(obs), np.clip(mean[0], -1, 1), atol=1e-4)


def test_a_config_without_an_extractor_keeps_its_students_sidecar():
    """The sidecar of a config without an extractor is what it was (earlier runs' students stay
    candidates on resume)."""
    side = dm._residual(small_config())
    assert "features" not in side and set(side) == {"base", "scale", "fit"}
