"""The env's parts, each alone (docs/env.md): reward, termination/success, observation, randomization."""

import math

import numpy as np
import pytest

import sc_gym
from sc_gym import ConfigError, load_rig, load_scenario
from sc_gym.env import observation as obsm
from sc_gym.env import reward as rwm
from sc_gym.env import termination as tmm
from sc_gym.env.single import env_config
from sc_gym.env.randomization import DEFAULT_RANDOMIZE_RANGES, draw_plant, resolve_ranges

CFG = env_config()
L = load_rig().rod_length
RP = rwm.reward_params(CFG["reward"], e_max=2 * math.pi, g_max=0.5 * L, current_limit=20.0)
TP = tmm.termination_params(CFG["divergence"], CFG["success"], L)


@pytest.mark.parametrize("e, G, u, dtau", [(0.01, 1e-3, 5.0, 0.1), (-0.2, 0.0, -20.0, 0.05), (0.0, 4e-3, 0.0, 0.1)])
def test_reward_terms_are_the_spec_formula(e, G, u, dtau):
    out = np.zeros(4)
    r = rwm.step_terms(e, G, u, dtau, RP, out)
    expected = [-dtau * (e / 0.05) ** 2, -dtau * (G / 0.003) ** 2, -dtau * 0.01 * (u / 20.0) ** 2]
    np.testing.assert_allclose(out[:3], expected, rtol=1e-15, atol=0)
    assert r == pytest.approx(sum(expected), rel=1e-15)


def test_diverged_terms_are_capped_and_c_max_bounds_every_step():
    out = np.zeros(4)
    rwm.step_terms(1e3, 10.0, 20.0, 0.1, RP, out)  # far past both bounds
    c_max = rwm.c_max(0.1, RP)
    assert sum(out[:3]) == pytest.approx(-c_max, rel=1e-14)
    assert c_max == pytest.approx(0.1 * ((2 * math.pi / 0.05) ** 2 + (0.5 * L / 0.003) ** 2 + 0.01), rel=1e-14)
    rng = np.random.default_rng(0)
    for _ in range(200):  # any non-diverged step costs at most c_max
        e, G, u = rng.uniform(-2 * math.pi, 2 * math.pi), rng.uniform(0, 0.5 * L), rng.uniform(-20, 20)
        assert -rwm.step_terms(e, G, u, 0.1, RP, out) <= c_max


def test_divergence_and_success_rules():
    assert not tmm.diverged(0.1, 0.01, TP)
    assert tmm.diverged(0.0, 0.5 * L * 1.0001, TP) and tmm.diverged(2 * math.pi * 1.0001, 0.0, TP)
    assert tmm.diverged(float("nan"), 0.0, TP) and tmm.diverged(0.0, float("nan"), TP)
    assert tmm.position_success(2 * math.pi + 0.0099, 2 * math.pi, TP)
    assert not tmm.position_success(2 * math.pi + 0.0101, 2 * math.pi, TP)
    assert tmm.speed_in_band(0.1009, 0.1, TP) and not tmm.speed_in_band(0.1011, 0.1, TP)


def test_observation_features_by_hand():
    sc = CFG["observation_scales"]
    sp = obsm.observation_params(sc)
    k = 3  # two modes
    y = np.array([2.0, 1e-3, -2e-3, 0.3, 4e-3, -5e-3, 0.31, 0.02, 0.0])
    xr = np.array([1.9, 0.25, 0.1, 0.04])
    out = np.zeros(len(obsm.observation_names("position", 2)), np.float32)
    obsm.observe(True, 0.4, y[0] - xr[0], y[k] - xr[1], xr, 2 * math.pi, y, k, 0.012, -0.03, sp, out)
    t = math.tanh
    expected = [math.sin(2.0), math.cos(2.0), 0.4, t(0.1 / sc["e"]), t(0.05 / sc["de"]), t(0.04 / sc["z_s"]),
                t(0.3 / sc["dtheta"]), t((1.9 - 2 * math.pi) / sc["ref"]), t(0.25 / sc["dref"]), t(0.1 / sc["ddref"]),
                t(1e-3 / sc["g"]), t(-2e-3 / sc["g"]), t(4e-3 / sc["dg"]), t(-5e-3 / sc["dg"]),
                t(0.012 / sc["gap"]), t(-0.03 / sc["closing_speed"])]
    np.testing.assert_allclose(out, np.float32(expected), rtol=0, atol=1e-7)
    assert obsm.observation_names("speed", 2)[9] == "g1"  # no ddref in the speed task


def test_randomization_draws_within_ranges_and_per_seed():
    rig, sc = load_rig(), load_scenario("lab")
    ranges = resolve_ranges(True, sc)
    assert resolve_ranges(False, sc) is None and draw_plant(None, None, rig, sc) == (rig, sc.theta0, sc.x_P0)
    draws = [draw_plant(np.random.default_rng(s), ranges, rig, sc) for s in range(50)]
    for r, th0, xP in draws:
        assert abs(r.slider_mass / rig.slider_mass - 1) <= 0.2 and abs(r.crank_inertia / rig.crank_inertia - 1) <= 0.2
        assert abs(r.free_slider_mass / rig.free_slider_mass - 1) <= 0.2 and abs(r.EI / rig.EI - 1) <= 0.1 + 1e-12
        assert 0.4 <= r.restitution <= 0.8 and abs(th0 - sc.theta0) <= 0.05 and abs(xP - sc.x_P0) <= 0.01
    again = draw_plant(np.random.default_rng(3), ranges, rig, sc)
    assert again[0] == draws[3][0] and again[1:] == draws[3][1:]
    assert len({d[0].restitution for d in draws}) == 50
    fixed = resolve_ranges({"restitution": [0.5, 0.5]}, sc)
    assert draw_plant(np.random.default_rng(0), fixed, rig, sc)[0].restitution == 0.5
    with pytest.raises(ConfigError, match="unknown field"):
        resolve_ranges({"rod_length": 0.1}, sc)
    with pytest.raises(ConfigError, match="randomize"):
        resolve_ranges("yes", sc)
    assert set(DEFAULT_RANDOMIZE_RANGES) == {"slider_mass", "free_slider_mass", "crank_inertia", "EI", "restitution",
                                             "x_P0", "theta0"}
    assert sc_gym.ENV_ID == "SliderCrankImpact-v0"
