"""Bad input to the env faces (issue 18, docs/architecture.md "Bad input"): sizes bounded before they are
allocated, randomize ranges checked at construction, reset options and seeds and step actions checked
before anything is written; a rejected call leaves every table of the core, every RNG (bit for bit),
the base controller's states, the step counters and the last observations as they were, on the
single and the vector face and under the residual wrappers."""

from __future__ import annotations

import copy
import time
import tracemalloc

import numpy as np
import pytest

from sc_gym.env.single import SliderCrankImpactEnv
from sc_gym.env.vector import SliderCrankImpactVectorEnv
from sc_gym.env.wrappers import ResidualVectorWrapper, ResidualWrapper
from sc_gym.physics.params import ConfigError

SMALL = dict(tau_end=1.0, impact="cfm", randomize=True)


# ------------------------------------------------------------------------------------------
# the state of an env, all of it
# ------------------------------------------------------------------------------------------
def _arrays(obj) -> dict:
    return {k: v.copy() for k, v in vars(obj).items() if isinstance(v, np.ndarray)}


def _rng_state(rng):
    return None if rng is None else copy.deepcopy(rng.bit_generator.state)


def snapshot(env) -> dict:
    """Every array of the core, the RNG states, the face's and the wrapper's / base's states."""
    u = env.unwrapped
    core = u._core
    snap = {"core": _arrays(core), "traces": copy.deepcopy(core._traces), "plants": list(core.plant_models),
            "face": _arrays(u), "core_id": id(core)}
    if isinstance(u, SliderCrankImpactVectorEnv):
        snap["rngs"] = [_rng_state(r) for r in u._rngs]
        snap["rng_ids"] = [id(r) for r in u._rngs]
        snap["seeds"] = list(u._seeds)
        snap["impacts"] = list(u.episode_impacts)
    else:
        snap["rngs"] = _rng_state(u._np_random)
        snap["rng_ids"] = id(u._np_random)
        snap["seeds"] = u._np_random_seed
        snap["impacts"] = u.episode_impact
        snap["started"] = u._started
    base = getattr(env, "base", None)
    if base is not None:
        snap["base"] = {k: copy.deepcopy(v) for k, v in vars(base).items()}
    return snap


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if key in ("core", "face"):
            assert a[key].keys() == b[key].keys(), key
            for name, arr in a[key].items():
                other = b[key][name]
                assert arr.dtype == other.dtype and arr.shape == other.shape, (key, name)
                assert arr.tobytes() == other.tobytes(), f"{key}.{name} changed by a rejected call"
        elif key == "base":
            for name, v in a[key].items():
                w = b[key][name]
                if isinstance(v, np.ndarray):
                    assert v.tobytes() == w.tobytes(), f"base.{name} changed"
        else:
            assert a[key] == b[key], f"{key} changed by a rejected call"


def assert_rejected(env, call, exc, *words):
    """``call(env)`` raises ``exc`` with a one-line message holding ``words``; nothing changed."""
    before = snapshot(env)
    with pytest.raises(exc) as info:
        call(env)
    msg = str(info.value)
    assert "\n" not in msg and msg, msg
    for w in words:
        assert w in msg, f"{w!r} not in {msg!r}"
    assert_same(before, snapshot(env))
    return msg


# ------------------------------------------------------------------------------------------
# the envs under test: both faces, raw and residual (compiled law; the single env's slow path)
# ------------------------------------------------------------------------------------------
def _single():
    return SliderCrankImpactEnv(**SMALL)


def _single_residual():
    return ResidualWrapper(SliderCrankImpactEnv(**SMALL), base="default")


def _single_slow():
    return ResidualWrapper(SliderCrankImpactEnv(**SMALL), base="vsc_shaped")


def _vector():
    return SliderCrankImpactVectorEnv(4, **SMALL)


def _vector_residual():
    return ResidualVectorWrapper(SliderCrankImpactVectorEnv(4, **SMALL), base="default")


SINGLES = [_single, _single_residual, _single_slow]
VECTORS = [_vector, _vector_residual]


def _started(make, steps=3):
    """An env part-way through an episode (so the tables hold a real state)."""
    env = make()
    env.reset(seed=7)
    n = getattr(env.unwrapped, "num_envs", None)
    a = np.full((n, 1) if n else (1,), 0.3, dtype=np.float32)
    for _ in range(steps):
        env.step(a)
    return env


# ------------------------------------------------------------------------------------------
# class 6: rejected reset and step calls change nothing
# ------------------------------------------------------------------------------------------
BAD_SINGLE_SEEDS = [-1, 1.5, "0", True, [0], np.float64(1.0), -(2 ** 70)]
BAD_VECTOR_SEEDS = [[0, 1, -1, 2], [0, 1], [0, 1, 2, 3, 4], -1, 1.5, "abcd", [0, 1, 2.0, 3], [0, None, "x", 3],
                    np.array([[0, 1], [2, 3]]), True, {"a": 1}]
BAD_ACTIONS = [np.array([np.nan], np.float32), np.array([np.inf]), [-np.inf], np.zeros(2), np.zeros(0), "a", None,
               1j, [1 + 2j], np.array(["0.1"]), [[0.1, 0.2]], [object()], np.array([True])]


@pytest.mark.parametrize("make", SINGLES)
def test_single_rejected_reset_changes_nothing(make):
    env = _started(make)
    for seed in BAD_SINGLE_SEEDS:
        assert_rejected(env, lambda e: e.reset(seed=seed), ValueError, "seed", repr(seed), "integer >= 0")
    for opts, word in (({"bogus": 1}, "'bogus'"), ({"reset_mask": np.ones(1, bool)}, "'reset_mask'"), ("abc", "dict")):
        assert_rejected(env, lambda e: e.reset(options=opts), ValueError, "options", word)
    # a bad option with a good seed: the seed is not taken either
    assert_rejected(env, lambda e: e.reset(seed=3, options={"bogus": 1}), ValueError, "'bogus'")
    # and the env goes on as if nothing had been asked
    ref = _started(make)
    a = np.array([0.3], np.float32)
    assert np.array_equal(env.step(a)[0], ref.step(a)[0])
    assert np.array_equal(env.reset()[0], ref.reset()[0])  # the RNG continues identically


@pytest.mark.parametrize("make", SINGLES)
def test_single_rejected_step_changes_nothing(make):
    env = _started(make)
    for a in BAD_ACTIONS:
        assert_rejected(env, lambda e: e.step(a), ValueError, "action")
    ref = _started(make)
    good = np.array([0.3], np.float32)
    assert np.array_equal(env.step(good)[0], ref.step(good)[0])


@pytest.mark.parametrize("make", VECTORS)
def test_vector_rejected_reset_changes_nothing(make):
    env = _started(make)
    for seed in BAD_VECTOR_SEEDS:
        assert_rejected(env, lambda e: e.reset(seed=seed), ValueError, "seed")
    msg = assert_rejected(env, lambda e: e.reset(seed=[0, 1, -1, 2]), ValueError, "seed[2] = -1", "integer >= 0")
    assert msg.startswith("seed[2] = -1: must be None or an integer >= 0")
    assert_rejected(env, lambda e: e.reset(seed=[0, 1]), ValueError, "2 entries", "num_envs = 4")
    assert_rejected(env, lambda e: e.reset(options={"bogus": 1}), ValueError, "'bogus'", "reset_mask")
    for mask in (np.array([1, 0, 1, 0]), np.ones(3, bool), "all"):
        assert_rejected(env, lambda e: e.reset(options={"reset_mask": mask}), ValueError, "reset_mask", "bool array")
    # a good mask with a bad seed: nothing reset
    m = np.array([True, False, True, False])
    assert_rejected(env, lambda e: e.reset(seed=[0, 1, 2, -5], options={"reset_mask": m}), ValueError, "seed[3]")
    ref = _started(make)
    a = np.full((4, 1), 0.3, np.float32)
    assert np.array_equal(env.step(a)[0], ref.step(a)[0])
    assert np.array_equal(env.reset()[0], ref.reset()[0])


@pytest.mark.parametrize("make", VECTORS)
def test_vector_rejected_step_changes_nothing(make):
    env = _started(make)
    bad = [np.array([[0.1], [np.nan], [0.2], [0.3]]), np.full((4, 1), np.inf), np.zeros((3, 1)), np.zeros((4, 2)),
           np.zeros(5), "abcd", None, np.zeros((4, 1), complex), [[0.1], [0.2], [None], [0.3]], np.ones((4, 1), bool)]
    for a in bad:
        assert_rejected(env, lambda e: e.step(a), ValueError, "action")
    msg = assert_rejected(env, lambda e: e.step(bad[0]), ValueError, "env(s) [1]", "not finite")
    assert "no env's state was changed" in msg


def _fail_after(spec, n_ok: int):
    """Make ``spec.episode_start`` draw as usual for ``n_ok`` envs, then draw and fail (as a fault
    inside an autoreset would)."""
    real = spec.episode_start
    calls = [0]

    def episode_start(rng):
        out = real(rng)  # the RNG has moved on
        calls[0] += 1
        if calls[0] > n_ok:
            raise ConfigError("injected fault in an episode start")
        return out

    spec.episode_start = episode_start
    return lambda: spec.__dict__.pop("episode_start")


def test_failing_reset_and_autoreset_change_nothing():
    """16 envs: a fault at the 10th env's start of a reset, or of an autoreset, changes no env (the
    9 drawn before it included: their RNGs are put back)."""
    env = SliderCrankImpactVectorEnv(16, impact="cfm", tau_end=0.3, randomize=True)
    env.reset(seed=0)
    restore = _fail_after(env.unwrapped.spec_, 9)
    assert_rejected(env, lambda e: e.reset(), ConfigError, "injected")
    assert_rejected(env, lambda e: e.reset(seed=5), ConfigError, "injected")
    restore()
    a = np.zeros((16, 1), np.float32)
    for _ in range(3):  # tau_end 0.3: every env ends at the third step
        *_, trunc, _ = env.step(a)
    assert trunc.all()
    restore = _fail_after(env.unwrapped.spec_, 9)
    assert_rejected(env, lambda e: e.step(a), ConfigError, "injected")
    restore()
    ref = SliderCrankImpactVectorEnv(16, impact="cfm", tau_end=0.3, randomize=True)
    ref.reset(seed=0)
    for _ in range(3):
        ref.step(a)
    out, want = env.step(a), ref.step(a)
    assert np.array_equal(out[0], want[0]) and np.array_equal(env.unwrapped._core.plant, ref.unwrapped._core.plant)


def test_single_failing_reset_puts_the_rng_back():
    env = SliderCrankImpactEnv(**SMALL)
    env.reset(seed=1)
    restore = _fail_after(env.spec_, 0)
    assert_rejected(env, lambda e: e.reset(), ConfigError, "injected")
    restore()
    ref = SliderCrankImpactEnv(**SMALL)
    ref.reset(seed=1)
    assert np.array_equal(env.reset()[0], ref.reset()[0])


def test_good_seeds_and_options_still_work():
    env = SliderCrankImpactEnv(**SMALL)
    o1, _ = env.reset(seed=np.int64(3), options={})
    o2, _ = SliderCrankImpactEnv(**SMALL).reset(seed=3, options=None)
    assert np.array_equal(o1, o2)
    big = 2 ** 200  # numpy's SeedSequence takes seeds of any size
    assert np.array_equal(env.reset(seed=big)[0], SliderCrankImpactEnv(**SMALL).reset(seed=big)[0])
    venv = SliderCrankImpactVectorEnv(3, **SMALL)
    obs, _ = venv.reset(seed=np.array([3, 4, 5]))
    obs2, _ = SliderCrankImpactVectorEnv(3, **SMALL).reset(seed=3)
    assert np.array_equal(obs, obs2) and np.array_equal(obs[0], o1)
    obs3, _ = venv.reset(seed=[None, 4, None], options={"reset_mask": np.array([False, True, False])})
    assert np.array_equal(obs3[1], obs2[1])
    for a in (0.5, [0.5], np.float32(0.5), np.array([1], np.int64), np.array([[0.5]])):  # accepted as before
        env.step(a)


# ------------------------------------------------------------------------------------------
# class 5: randomize checked at construction
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ranges, words", [
    ({"slider_mass": (2, 1)}, ["randomize['slider_mass'] = (2, 1)", "lo <= hi", "lo = 2.0 > hi = 1.0"]),
    ({"slider_mass": "abc"}, ["randomize['slider_mass'] = 'abc'", "relative spread in [0, 1)"]),
    ({"slider_mass": float("nan")}, ["randomize['slider_mass'] = nan"]),
    ({"crank_inertia": 1.0}, ["randomize['crank_inertia'] = 1.0", "can draw a value <= 0"]),
    ({"EI": 1.5}, ["randomize['EI'] = 1.5"]),
    ({"EI": [0, 2]}, ["randomize['EI'] = [0, 2]", "rod_youngs_modulus"]),
    ({"restitution": [0.5, 1.2]}, ["randomize['restitution']", "(0, 1]"]),
    ({"restitution": 0.9}, ["randomize['restitution'] = 0.9", "restitution = 1.14"]),
    ({"slider_mass": [0.01]}, ["randomize['slider_mass'] = [0.01]"]),
    ({"slider_mass": True}, ["randomize['slider_mass'] = True"]),
    ({"theta0": -0.1}, ["randomize['theta0'] = -0.1", "absolute spread >= 0"]),
    ({"theta0": [-1e308, 1e308]}, ["randomize['theta0']"]),
    ({"x_P0": 0.2}, ["randomize['x_P0'] = 0.2", "inside B", "every draw"]),
    ({"theta0": 4.0}, ["randomize['theta0'] = 4.0", "inside B"]),
    ({"bogus": 0.1}, ["unknown field(s) 'bogus'", "allowed"]),
    ({1: 0.1}, ["unknown field(s) 1"]),
    ("abc", ["randomize = 'abc'", "True, False or a dict"]),
    (1, ["randomize = 1"]),
])
def test_randomize_checked_at_construction(ranges, words):
    for make in (lambda: SliderCrankImpactEnv(tau_end=1.0, randomize=ranges),
                 lambda: SliderCrankImpactVectorEnv(2, tau_end=1.0, randomize=ranges)):
        with pytest.raises(ConfigError) as info:
            make()
        msg = str(info.value)
        assert "\n" not in msg
        for w in words:
            assert w in msg, (w, msg)


def test_a_huge_theta0_range_is_checked_at_once():
    """Found by the fuzz: the start check over theta(0) once listed every multiple of pi in the range."""
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="inside B"):  # a whole turn of the crank reaches P
        SliderCrankImpactEnv(tau_end=0.3, impact="cfm", randomize={"theta0": [3.5e299, 8.4e299]})
    env = SliderCrankImpactEnv(tau_end=0.3, impact="none", randomize={"theta0": [3.5e299, 8.4e299]})
    assert time.perf_counter() - t0 < 1.0
    env.reset(seed=0)
    env.step(np.zeros(1))


def test_randomize_good_ranges_run():
    # P never inside B with impact off; a null field is not drawn; the defaults, every scenario's
    for kw in (dict(impact="none", randomize={"x_P0": 0.2}), dict(randomize={"slider_mass": None, "EI": [0.9, 1.1]}),
               dict(randomize=True, scenario="paper"), dict(randomize=True, task="speed")):
        env = SliderCrankImpactVectorEnv(2, tau_end=0.3, **kw)
        env.reset(seed=0)
        for _ in range(4):  # through an autoreset
            env.step(np.zeros((2, 1)))


# ------------------------------------------------------------------------------------------
# class 4: sizes bounded before they are allocated
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("make, words", [
    (lambda: SliderCrankImpactEnv(control_dt=1e-7), ["control_dt = 1e-07", "1e+09 steps", "available", "control_dt >= "]),
    (lambda: SliderCrankImpactEnv(tau_end=1e9), ["tau_end = 1000000000.0", "1e+10 steps", "tau_end <= "]),
    (lambda: SliderCrankImpactEnv(tau_end=1e300, control_dt=1e-300), ["tau_end = 1e+300", "tau_end <= "]),
    (lambda: SliderCrankImpactEnv(substep=1e-9), ["substep = 1e-09", "substep >= "]),
    (lambda: SliderCrankImpactVectorEnv(10 ** 9, tau_end=1.0), ["num_envs = 1000000000", "an env)", "available",
                                                                  "at most num_envs = "]),
    (lambda: SliderCrankImpactVectorEnv(2, tau_end=1e9), ["tau_end = 1000000000.0"]),
])
def test_sizes_refused_before_allocation(make, words):
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        with pytest.raises(ConfigError) as info:
            make()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert time.perf_counter() - t0 < 5.0 and peak < 50e6, (time.perf_counter() - t0, peak)
    msg = str(info.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_the_largest_value_that_fits_is_accepted():
    """The refusal's bound is honest: the value it names builds."""
    import re

    with pytest.raises(ConfigError) as info:
        SliderCrankImpactEnv(tau_end=1e9)
    fit = float(re.search(r"tau_end <= ([0-9.e+]+)", str(info.value)).group(1))
    env = SliderCrankImpactEnv(tau_end=fit)
    assert env.n_steps >= 0.99 * fit / 0.1
    with pytest.raises(ConfigError) as info:
        SliderCrankImpactEnv(control_dt=1e-7)
    dt = float(re.search(r"control_dt >= ([0-9.e+-]+)", str(info.value)).group(1))
    SliderCrankImpactEnv(control_dt=dt)
