"""Properties of SliderCrankImpact-v0 over random valid arguments and action sequences (hypothesis),
for the single env and a 2-env native vector face (docs/env.md, docs/architecture.md):

* no exception for valid arguments and finite actions, including the extremes +-1, 0, subnormal
  and tiny values and values outside [-1, 1] (accepted; only the current limit clips them:
  the applied current is clip(a * limit, -limit, limit), the demand a * limit);
* every observation finite and inside [-1, 1] (the observation space); every reward finite and
  <= 0, at least -c_max on a step that did not diverge, and on divergence the penalty
  -(steps left) * c_max on top of that step's own cost;
* truncation exactly at tau_end, termination only with the divergence term, never both;
* replay: the same seed and actions give bit-identical observations, rewards and currents.
"""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import sc_gym
from sc_gym.env.wrappers import ResidualWrapper

ENV_ID = sc_gym.ENV_ID
LIMIT = 20.0  # A, the lab rig's current limit


EXTREMES = [1.0, -1.0, 0.0, -0.0, 1e-12, -1e-12, 5e-324, -5e-324, 1e-300, 1.0 + 1e-9, -1.0 - 1e-9,
            1.5, -1.5, 1.05, -1.05]
ACTION = st.one_of(st.sampled_from(EXTREMES), st.floats(-1.5, 1.5, allow_nan=False, allow_infinity=False))
ENV_ARGS = st.fixed_dictionaries({
    "task": st.sampled_from(["position", "speed"]),
    "impact": st.sampled_from(["none", "gmb", "cfm", "cfm_emc"]),
    "randomize": st.booleans(),
    "tau_end": st.floats(0.3, 15.0, allow_nan=False, allow_infinity=False),
    "control_dt": st.sampled_from([0.05, 0.1, 0.2]),
})
SEED = st.integers(0, 2**32 - 1)
ACTIONS = st.lists(ACTION, min_size=1, max_size=40)


def _grid(env):
    return env.unwrapped.grid


def check_step(env, k, a, obs, r, term, trunc, info):
    """The per-step properties of the single env (k: steps done after this one)."""
    core = env.unwrapped
    assert obs.dtype == np.float32 and env.observation_space.contains(obs), (k, obs)
    assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= 1.0)
    assert isinstance(r, float) and np.isfinite(r) and r <= 0.0, (k, r)
    assert not (term and trunc)
    u = info["current"]
    assert abs(u) <= LIMIT and u == min(max(a * LIMIT, -LIMIT), LIMIT), (a, u)
    assert info["current_demand"] == a * LIMIT
    n_left = core.n_steps - k
    dtau = _grid(env)[k] - _grid(env)[k - 1]
    c_max = core.c_max(dtau)
    if term:
        pen = info["reward_terms"]["divergence"]
        assert pen == pytest.approx(-n_left * core.c_max(), rel=1e-12, abs=1e-12)
        assert r <= pen
    else:
        assert "divergence" not in info["reward_terms"]
        assert r >= -c_max * (1.0 + 1e-12), (k, r, c_max)
    assert trunc == (not term and k == core.n_steps)
    assert info["tau"] == _grid(env)[k]
    assert sum(info["reward_terms"].values()) == pytest.approx(r, rel=1e-12, abs=1e-300)


def run_single(env, seed, actions):
    obs, info = env.reset(seed=seed)
    assert env.observation_space.contains(obs) and np.all(np.isfinite(obs))
    out = {"obs": [obs], "rew": [], "current": [], "ended": None}
    k = 0
    while True:
        a = actions[k % len(actions)]
        obs, r, term, trunc, info = env.step(np.array([a]))
        k += 1
        check_step(env, k, a, obs, r, term, trunc, info)
        out["obs"].append(obs)
        out["rew"].append(r)
        out["current"].append(info["current"])
        if term or trunc:
            out["ended"] = (k, term, trunc)
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1))
    return out


def _same_runs(a, b):
    assert a["ended"] == b["ended"]
    assert np.array_equal(np.array(a["obs"]), np.array(b["obs"]))
    assert np.array_equal(np.array(a["rew"]), np.array(b["rew"]))
    assert np.array_equal(np.array(a["current"]), np.array(b["current"]))


@settings(max_examples=120, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(kw=ENV_ARGS, seed=SEED, actions=ACTIONS)
def test_single_env_properties(kw, seed, actions):
    env = gym.make(ENV_ID, **kw)
    first = run_single(env, seed, actions)
    k, term, trunc = first["ended"]
    event("terminated" if term else "truncated")
    assert k <= env.unwrapped.n_steps and (term or k == env.unwrapped.n_steps)
    _same_runs(first, run_single(env, seed, actions))  # the same env, reset with the seed again
    _same_runs(first, run_single(gym.make(ENV_ID, **kw), seed, actions))  # a fresh env


def run_vector(kw, seed, actions):
    """Two envs: env 0 plays the sequence, env 1 it negated and reversed; one episode, its end and
    the autoreset after it."""
    n = 2
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    core = venv.unwrapped
    n_steps = core.n_steps + 2
    c_max = gym.make(ENV_ID, **kw).unwrapped.c_max()  # the largest cost of a full step that did not diverge
    seq = np.array([actions, [-x for x in reversed(actions)]])
    obs, _ = venv.reset(seed=seed)
    assert venv.observation_space.contains(obs) and np.all(np.isfinite(obs))
    out = {"obs": [obs], "rew": [], "current": [], "term": [], "trunc": []}
    pending = np.zeros(n, bool)
    steps = np.zeros(n, int)
    for j in range(n_steps):
        a = seq[:, j % len(actions)].reshape(n, 1)
        obs, rew, term, trunc, info = venv.step(a)
        assert obs.dtype == np.float32 and venv.observation_space.contains(obs)
        assert np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= 1.0)
        assert rew.shape == (n,) and np.all(np.isfinite(rew)) and np.all(rew <= 0.0)
        assert not (term & trunc).any()
        stepped = ~pending
        assert info["_current"].all()  # stepped envs: their step; autoreset envs: their reset info
        u = info["current"][stepped]
        assert np.all(np.abs(u) <= LIMIT)
        assert np.array_equal(u, np.clip(a[stepped, 0] * LIMIT, -LIMIT, LIMIT))
        assert np.array_equal(info["current_demand"][stepped], a[stepped, 0] * LIMIT)
        assert np.all(rew[pending] == 0.0) and not term[pending].any() and not trunc[pending].any()
        steps = np.where(pending, 0, steps + 1)
        assert np.array_equal(trunc, stepped & ~term & (steps == core.n_steps))
        assert np.array_equal(info["reward_terms"]["_divergence"], term)
        pen = info["reward_terms"]["divergence"]
        assert np.all(pen[stepped & ~term] == 0.0)
        for i in np.flatnonzero(term):
            assert pen[i] == pytest.approx(-(core.n_steps - steps[i]) * c_max, rel=1e-12, abs=1e-12)
            assert rew[i] <= pen[i]
        pending = term | trunc
        for key, v in (("obs", obs), ("rew", rew), ("current", info["current"]), ("term", term), ("trunc", trunc)):
            out[key].append(np.array(v, copy=True))
    return {k: np.array(v) for k, v in out.items()}


@settings(max_examples=50, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(kw=ENV_ARGS, seed=SEED, actions=ACTIONS)
def test_vector_env_properties(kw, seed, actions):
    first = run_vector(kw, seed, actions)
    assert (first["term"] | first["trunc"]).any(axis=0).all()  # every env ended within the run
    again = run_vector(kw, seed, actions)
    for key in first:
        assert np.array_equal(first[key], again[key]), key


@pytest.mark.parametrize("task", ["position", "speed"])
def test_env_checker_passes_under_residual_wrapper(task):
    """Gymnasium's checker on the wrapped env (its unwrapped env is checked in test_env.py); the
    close check re-makes the env from its spec, which the wrapper does not support yet (below)."""
    from gymnasium.utils.env_checker import check_env

    env = ResidualWrapper(gym.make(ENV_ID, task=task, tau_end=2.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_close_check=True, skip_render_check=True)
    # the checker notes that it was given a wrapper (it checks the outer env all the same)
    messages = [str(w.message) for w in caught if "different from the unwrapped version" not in str(w.message)]
    assert messages == []


def test_residual_wrapped_env_can_be_made_again_from_its_spec():
    from gymnasium.utils.env_checker import check_env

    env = ResidualWrapper(gym.make(ENV_ID, task="position", tau_end=2.0), base="lqr", scale=3.0)
    again = env.spec.make()
    assert isinstance(again, ResidualWrapper) and again.base.name == "lqr" and again.scale == 3.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env)
