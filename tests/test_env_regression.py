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
from sc_gym.env.wrappers import ResidualWrapper

HERE = Path(__file__).parent / "data"
FILES = {"pre_core": (HERE / "env_regression_v0.npz", 0.005), "default": (HERE / "env_regression_v0_default.npz", None)}
_DATA = {k: np.load(p) for k, (p, _) in FILES.items()}
CASES = [(k, c) for k in FILES for c in json.loads(str(_DATA[k]["meta"]))["cases"]]
TERMS = ("tracking", "vibration", "current", "divergence")


def replay(case, acts, substep, nudge=0.0):
    """Replay a recorded case's actions; ``nudge`` (rad) is added to theta(0) after the reset."""
    kw = {} if substep is None else {"substep": substep}
    env = gym.make(sc_gym.ENV_ID, task=case["task"], impact=case["impact"], randomize=case["randomize"], **kw)
    if case["base"]:
        env = ResidualWrapper(env, base=case["base"])
    core = env.unwrapped
    obs, info = env.reset(seed=case["seed"])
    if nudge:
        core._core.y(0)[0] += nudge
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


#: one ulp of theta at pi (rad): the nudge that measures a raw episode's own sensitivity
ULP_THETA = float(np.spacing(np.pi))


def _sensitivity(case, acts, substep, out, fields):
    """Per field: |replay with theta(0) nudged by one ulp - replay|, elementwise (zeros for the
    residual episodes, which are well-conditioned: the base controller damps a perturbation)."""
    if case["base"]:
        return {f: 0.0 for f in fields}
    nudged = replay(case, acts, substep, nudge=ULP_THETA)
    sens = {}
    for f in fields:
        a, b = np.array(out[f], float), np.array(nudged[f], float)
        m = min(len(a), len(b))
        d = np.abs(a[:m] - b[:m])
        sens[f] = np.concatenate([d, np.full((len(a) - m,) + d.shape[1:], np.inf)]) if len(a) > m else d
    return sens


@pytest.mark.parametrize("which, case", CASES, ids=[f"{k}-{c['name']}" for k, c in CASES])
def test_core_reproduces_the_recorded_v0_episode(which, case):
    """The replay equals the recording to 1e-9 (states, rewards, terms, currents, impacts) and
    2e-7 (observations).  Raw episodes (random currents) buckle the rod before they diverge and
    are chaotic there: a change of the last bit grows by ~10x every 0.3 tau.  For them the
    tolerance adds 10x the episode's own sensitivity, measured by replaying it with theta(0)
    moved by one ulp (speed-cfm-rand-raw: 6e-11 rad at step 495, under the code that recorded
    it as under today's); everywhere else that sensitivity is below 1e-13."""
    name = case["name"]
    data = _DATA[which]
    d = {f: data[f"{name}/{f}"] for f in ("obs", "y", "xc", "rewards", "terms", "current", "axial_load_ratio",
                                             "impacts", "terminated", "truncated", "tau", "success")}
    acts = data[f"{name}/actions"]
    out = replay(case, acts, FILES[which][1])
    sens = _sensitivity(case, acts, FILES[which][1], out, ("y", "xr", "obs", "rewards", "terms", "current", "ratio"))

    def close(field, actual, desired, rtol=1e-9, atol=1e-12):
        actual, desired = np.asarray(actual, float), np.asarray(desired, float)
        assert actual.shape == desired.shape, field
        err = np.abs(actual - desired)
        bad = ~(err <= atol + 10.0 * sens[field] + rtol * np.abs(desired))
        assert not bad.any(), (f"{field}: {bad.sum()} of {bad.size} differ, worst |diff| {err[bad].max():.3g} "
                               f"at {np.argwhere(bad)[0].tolist()} (own sensitivity there "
                               f"{np.broadcast_to(sens[field], err.shape)[bad].max():.3g})")

    close("y", np.array(out["y"]), d["y"])
    close("xr", np.array(out["xr"]), d["xc"][:, :4])
    if case["base"]:
        np.testing.assert_allclose(np.array(out["xb"]), d["xc"][:, 4:], rtol=1e-9, atol=1e-12)
    close("obs", np.array(out["obs"]), d["obs"], rtol=0, atol=2e-7)
    close("rewards", out["rewards"], d["rewards"])
    close("terms", np.array(out["terms"]), d["terms"])
    close("current", out["current"], d["current"])
    close("ratio", out["ratio"], d["axial_load_ratio"])
    np.testing.assert_array_equal(out["term"], d["terminated"])
    np.testing.assert_array_equal(out["trunc"], d["truncated"])
    assert out["tau"] == list(d["tau"])
    assert out["success"] == bool(d["success"])
    imp = np.array(out["impacts"]).reshape(-1, 6)
    assert imp.shape == d["impacts"].shape
    cols = [0, 1, 2, 3, 5]  # step, tau_start, tau_end, impulse, xi_dot_in
    np.testing.assert_allclose(imp[:, cols], d["impacts"][:, cols], rtol=1e-9, atol=1e-12)
    # The peak force is a parabola through the largest contact sample and its neighbours.  The
    # pre-core recording fitted it in absolute times, where its coefficients cancel: at tau ~ 7 and
    # samples 9e-5 tau apart that left up to 1.9e-4 relative of rounding in the recorded peaks
    # (position-cfm-rand-raw: 5034.75 N recorded, 5035.72 N from the same samples, equal to 1e-14,
    # fitted about the largest one).  The fit is now centred (test_impact.py); the default file,
    # recorded with it, guards the peaks to 1e-9.
    peak_rtol = 5e-4 if which == "pre_core" else 1e-9
    np.testing.assert_allclose(imp[:, 4], d["impacts"][:, 4], rtol=peak_rtol, equal_nan=True)
