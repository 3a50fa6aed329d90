"""Regression episodes of SliderCrankImpact-v0 (tests/data, made by tests/data/make_env_regression.py):
40 episodes, both tasks x 4 impact models x nominal/randomized x raw/residual over vsc_stabilizer,
lqr, vsc_speed.

* ``env_regression_v0.npz``: recorded from the pure-Python stepping of commit e0467c1, before the
  compiled core, at its RK4 sub-step of 0.005 tau; the core replays it at that sub-step.
* ``env_regression_v0_default.npz``: recorded by the compiled core at the env's default sub-step
  (1/60 tau, see bench/env_substep_accuracy.py), guarding it from here on."""

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import sc_gym
from sc_gym.wrappers import ResidualWrapper

HERE = Path(__file__).parent / "data"
FILES = {"pre_core": (HERE / "env_regression_v0.npz", 0.005), "default": (HERE / "env_regression_v0_default.npz", None)}
_DATA = {k: np.load(p) for k, (p, _) in FILES.items()}
CASES = [(k, c) for k in FILES for c in json.loads(str(_DATA[k]["meta"]))["cases"]]
TERMS = ("tracking", "vibration", "current", "divergence")


def replay(case, acts, substep):
    kw = {} if substep is None else {"substep": substep}
    env = gym.make(sc_gym.ENV_ID, task=case["task"], impact=case["impact"], randomize=case["randomize"], **kw)
    if case["base"]:
        env = ResidualWrapper(env, base=case["base"])
    core = env.unwrapped
    obs, info = env.reset(seed=case["seed"])
    out = {k: [] for k in ("obs", "y", "xr", "xb", "rewards", "terms", "current", "ratio", "impacts", "term",
                           "trunc", "tau")}
    out["obs"].append(obs)
    out["y"].append(core.state_vector)
    out["xr"].append(core.reference_state)
    out["xb"].append(core.controller_state)
    out["tau"].append(info["tau"])
    for k, a in enumerate(acts):
        obs, r, term, trunc, info = env.step(a)
        out["obs"].append(obs)
        out["y"].append(core.state_vector)
        out["xr"].append(core.reference_state)
        out["xb"].append(core.controller_state)
        out["rewards"].append(r)
        out["terms"].append([info["reward_terms"].get(t, 0.0) for t in TERMS])
        out["current"].append(info["current"])
        out["ratio"].append(info["validity"]["axial_load_ratio"])
        out["tau"].append(info["tau"])
        out["term"].append(term)
        out["trunc"].append(trunc)
        for ev in info["impacts"]:
            out["impacts"].append([k, ev.tau_start, ev.tau_end, ev.impulse, ev.peak_force, ev.xi_dot_in])
    out["success"] = bool(info.get("success", False))
    return out


@pytest.mark.parametrize("which, case", CASES, ids=[f"{k}-{c['name']}" for k, c in CASES])
def test_core_reproduces_the_recorded_v0_episode(which, case):
    name = case["name"]
    data = _DATA[which]
    d = {f: data[f"{name}/{f}"] for f in ("obs", "y", "xc", "rewards", "terms", "current", "axial_load_ratio",
                                             "impacts", "terminated", "truncated", "tau", "success")}
    out = replay(case, data[f"{name}/actions"], FILES[which][1])
    np.testing.assert_allclose(np.array(out["y"]), d["y"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.array(out["xr"]), d["xc"][:, :4], rtol=1e-9, atol=1e-12)
    if case["base"]:
        np.testing.assert_allclose(np.array(out["xb"]), d["xc"][:, 4:], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.array(out["obs"]), d["obs"], rtol=0, atol=2e-7)
    np.testing.assert_allclose(out["rewards"], d["rewards"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.array(out["terms"]), d["terms"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out["current"], d["current"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(out["ratio"], d["axial_load_ratio"], rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(out["term"], d["terminated"])
    np.testing.assert_array_equal(out["trunc"], d["truncated"])
    assert out["tau"] == list(d["tau"])
    assert out["success"] == bool(d["success"])
    imp = np.array(out["impacts"]).reshape(-1, 6)
    assert imp.shape == d["impacts"].shape
    cols = [0, 1, 2, 3, 5]  # step, tau_start, tau_end, impulse, xi_dot_in
    np.testing.assert_allclose(imp[:, cols], d["impacts"][:, cols], rtol=1e-9, atol=1e-12)
    # the peak force is a parabola through the largest sub-step samples of the contact: the samples'
    # phase follows the located onset instant (found to 1e-13 tau), and a last-bit change of the
    # current (lqr's K x: BLAS dot then, a plain sum now) moves the estimate by ~1e-6 relative, the
    # estimator's own resolution at 64 sub-steps per half-period
    np.testing.assert_allclose(imp[:, 4], d["impacts"][:, 4], rtol=1e-5, equal_nan=True)
