"""SliderCrankImpact-v0 (docs/env.md): API conformance, exactness against simulate, reward, episode end."""

import os
import subprocess
import sys
import warnings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numpy as np
import pytest

import baselines
import sc_gym
from sc_gym.simulation.simulate import DEFAULT_SUBSTEP
from sc_gym import ConfigError
from sc_gym.env.wrappers import ResidualWrapper
from sc_gym.env.core import LAW_EXTERNAL


@pytest.mark.parametrize("task", ["position", "speed"])
@pytest.mark.parametrize("env_id", [sc_gym.ENV_ID, sc_gym.ENV_ID_V1])
def test_env_checkers_pass_without_warnings(task, env_id):
    """Gymnasium's and SB3's env checkers raise no warning (making v0 warns, by Gymnasium's rule,
    that v1 exists: the envs are made before the checks)."""
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        envs = [gym.make(env_id, task=task, tau_end=2.0) for _ in range(2)]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(envs[0].unwrapped)
        sb3_check_env(envs[1])
    assert [str(w.message) for w in caught] == []


def _rollout(env, policy=lambda obs: np.zeros(1), seed=0):
    obs, info = env.reset(seed=seed)
    out = {"obs": [obs], "rew": [], "info": [info], "theta": [env.unwrapped.plant_state.q.copy()]}
    while True:
        obs, r, term, trunc, info = env.step(policy(obs))
        out["obs"].append(obs)
        out["rew"].append(r)
        out["info"].append(info)
        out["theta"].append(env.unwrapped.plant_state.q.copy())
        if term or trunc:
            out["term"], out["trunc"] = term, trunc
            return out


@pytest.mark.parametrize("task", ["position", "speed"])
def test_residual_zero_equals_base_controller_in_simulate(task):
    """ResidualWrapper with a = 0 is exactly the default controller run by simulate (rk4, zoh),
    and every reward is the formula of docs/env.md recomputed from that independent run."""
    env = ResidualWrapper(gym.make(sc_gym.ENV_ID, task=task, substep=DEFAULT_SUBSTEP))  # simulate's sub-step
    core = env.unwrapped
    run = _rollout(env)
    sc = core.scenario
    ctrl = baselines.make(baselines.default_for(task), core.model, scenario=sc)
    traj = sc_gym.simulation.simulate(core.model, scenario=sc, controller=ctrl, integrator="rk4")
    q_env = np.array(run["theta"])
    np.testing.assert_allclose(q_env, traj.q, rtol=0, atol=1e-12)
    assert [e["tau"] for e in run["info"]] == list(traj.tau)
    assert sum(len(i["impacts"]) for i in run["info"]) == len(traj.impacts) >= 1
    # reward from the simulate run: e from the controller's own reference-model states
    if task == "position":
        e = traj.q[:, 0] - traj.xc[:, 0]
    else:
        e = traj.xc[:, 2]
    G = traj.G_norm
    dtau = np.diff(traj.tau)
    expected = -dtau * ((e[1:] / 0.05) ** 2 + (G[1:] / 0.003) ** 2 + 0.01 * (traj.u[:-1] / 20.0) ** 2)
    np.testing.assert_allclose(run["rew"], expected, rtol=1e-9, atol=1e-15)
    for info, r in zip(run["info"][1:], run["rew"]):
        assert sum(info["reward_terms"].values()) == pytest.approx(r, rel=1e-12)
    assert run["trunc"] and not run["term"] and run["info"][-1]["success"]


def test_observation_bounds_and_names():
    env = gym.make(sc_gym.ENV_ID, impact="cfm", tau_end=20.0)
    rng = np.random.default_rng(0)
    run = _rollout(env, policy=lambda obs: rng.uniform(-1, 1, 1).astype(np.float32))
    obs = np.array(run["obs"])
    assert obs.dtype == np.float32 and obs.shape[1] == len(env.unwrapped.observation_names)
    assert np.all(np.abs(obs) <= 1.0)
    assert env.observation_space.contains(run["obs"][-1])


def test_randomize_is_deterministic_per_seed_and_within_ranges():
    env = gym.make(sc_gym.ENV_ID, randomize=True, tau_end=1.0)
    core = env.unwrapped
    o1, _ = env.reset(seed=5)
    r1 = core.plant_rig
    o2, _ = env.reset(seed=5)
    r2 = core.plant_rig
    assert r1 == r2 and np.array_equal(o1, o2)
    nominal = core.rig
    seen = set()
    for seed in range(20):
        env.reset(seed=seed)
        r = core.plant_rig
        seen.add(r.slider_mass)
        assert abs(r.slider_mass / nominal.slider_mass - 1) <= 0.2
        assert abs(r.free_slider_mass / nominal.free_slider_mass - 1) <= 0.2
        assert abs(r.crank_inertia / nominal.crank_inertia - 1) <= 0.2
        assert abs(r.EI / nominal.EI - 1) <= 0.1 + 1e-12
        assert 0.4 <= r.restitution <= 0.8
        assert abs(core.plant_state.q[0] - np.pi) <= 0.05
        assert abs(core.plant_state.x_P - 0.30) <= 0.01
        assert core.plant_model.omega_ref == core.model.omega_ref  # tau keeps the nominal omega_1
    assert len(seen) == 20
    # an explicit dict overrides ranges
    env2 = gym.make(sc_gym.ENV_ID, randomize={"restitution": [0.5, 0.5]}, tau_end=1.0)
    env2.reset(seed=1)
    assert env2.unwrapped.plant_rig.restitution == 0.5


def test_divergence_terminates_and_never_pays():
    env = gym.make(sc_gym.ENV_ID, impact="none")
    core = env.unwrapped
    run = _rollout(env, policy=lambda obs: np.ones(1, dtype=np.float32))  # 20 A for ever: the crank runs away
    assert run["term"] and not run["trunc"] and run["info"][-1]["success"] is False
    k = len(run["rew"])
    assert k < core.n_steps
    c_max = core.c_max()
    assert run["info"][-1]["reward_terms"]["divergence"] == pytest.approx(-(core.n_steps - k) * c_max)
    # the failed episode costs more than any episode that never diverges can (n_steps * c_max)
    assert -sum(run["rew"]) >= (core.n_steps - k) * c_max
    held = _rollout(ResidualWrapper(gym.make(sc_gym.ENV_ID, impact="none")))
    assert sum(run["rew"]) < sum(held["rew"])


def test_non_finite_action_is_rejected_and_state_kept():
    env = gym.make(sc_gym.ENV_ID, tau_end=5.0)
    env.reset(seed=0)
    env.step(np.array([0.3], np.float32))
    before = env.unwrapped.plant_state
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([np.nan], np.float32))
    after = env.unwrapped.plant_state
    assert before.tau == after.tau and np.array_equal(before.q, after.q) and np.array_equal(before.dq, after.dq)


def test_make_time_overrides_and_truncation():
    env = gym.make(sc_gym.ENV_ID, tau_end=10.0, control_dt=0.05)
    run = _rollout(env)
    assert len(run["rew"]) == 200 and run["trunc"]
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.step(np.zeros(1, np.float32))
    env.reset(seed=0)
    env.step(np.zeros(1, np.float32))  # usable again after reset
    assert run["info"][-1]["tau"] == 10.0
    assert env.unwrapped.task == "position"
    paper = gym.make(sc_gym.ENV_ID, task="speed", scenario="paper")
    assert paper.unwrapped.n_steps == 1000 and paper.unwrapped.scenario.name == "paper_speed"


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    venv = gym.make_vec(sc_gym.ENV_ID, num_envs=2, vectorization_mode=mode, tau_end=1.0)
    obs, _ = venv.reset(seed=[1, 2])
    assert obs.shape == (2, venv.single_observation_space.shape[0])
    obs, r, term, trunc, _ = venv.step(np.zeros((2, 1), np.float32))
    assert r.shape == (2,) and np.all(np.isfinite(r))
    venv.close()


@pytest.mark.filterwarnings("ignore:.*render_mode.*:UserWarning")  # gymnasium's own note before our error
@pytest.mark.parametrize("kw, words", [
    (dict(task="balance"), "task"),
    (dict(impact="sticky"), "impact"),
    (dict(scenario="fig3"), "free"),
    (dict(scenario="fig5"), "current limit"),
    (dict(rig=3), "rig"),
    (dict(rig={"slider_mass": -1.0}), "slider_mass"),
    (dict(control_dt=-0.1), "control_dt"),
    (dict(randomize={"gravity": 0.1}), "randomize"),
    (dict(render_mode="ascii"), "render_mode"),
])
def test_bad_env_arguments(kw, words):
    with pytest.raises(ConfigError, match=words):
        gym.make(sc_gym.ENV_ID, **kw)


def test_render_rgb_array():
    env = gym.make(sc_gym.ENV_ID, render_mode="rgb_array", tau_end=1.0)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something is drawn
    env.close()


def test_import_registers_env_without_torch_or_sb3():
    code = ("import sys, sc_gym, gymnasium as gym; assert sc_gym.ENV_ID in gym.registry; "
            "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("task, name", [("position", "lqr_reward"), ("speed", "lqr_speed")])
def test_laws_reading_the_previous_current_equal_simulate(task, name):
    """A base law that reads the previous step's applied current (``PlantState.u_prev``: the
    reward-weighted LQRs) runs in the env's compiled core exactly as simulate (rk4, zoh) runs its
    Python object: the env's u_prev and simulate's are the same current, step by step."""
    env = ResidualWrapper(gym.make(sc_gym.ENV_ID_V1, task=task, substep=DEFAULT_SUBSTEP), base=name)
    core = env.unwrapped
    ctrl = baselines.make(name, core.model, scenario=core.scenario)
    assert ctrl.rate and core._core.law not in (LAW_EXTERNAL, 0)  # the compiled law, with the current-rate state
    run = _rollout(env)
    traj = sc_gym.simulation.simulate(core.model, scenario=core.scenario, controller=ctrl, integrator="rk4")
    np.testing.assert_allclose(np.array(run["theta"]), traj.q, rtol=0, atol=1e-10)
    np.testing.assert_allclose([i["current"] for i in run["info"][1:]], traj.u[:-1], rtol=0, atol=1e-9)
    assert sum(len(i["impacts"]) for i in run["info"]) == len(traj.impacts) >= 1


@pytest.mark.parametrize("impact", ["gmb", "cfm"])
def test_lqr_speed_impact_feedforward_lowers_the_cost(impact):
    """The impact feed-forward answers the contact in its own step: the episode costs less than the
    same law without it, and the speed term (the dip the impact causes) is what it cuts."""
    def episode(**gains):
        env = gym.make(sc_gym.ENV_ID_V1, task="speed", impact=impact, disable_env_checker=True)
        ctrl = baselines.make("lqr_speed", env.unwrapped.model, scenario=env.unwrapped.scenario, **gains)
        env = ResidualWrapper(env, base=ctrl)
        run = _rollout(env, policy=lambda obs: np.zeros(1, dtype=np.float32))
        speed = -sum(i["reward_terms"]["speed"] for i in run["info"][1:])
        return -sum(run["rew"]), speed, ctrl

    on, speed_on, ctrl = episode()
    off, speed_off, _ = episode(impact_feedforward=False)
    assert ctrl.impact is not None
    assert on < 0.8 * off and speed_on < 0.7 * speed_off
