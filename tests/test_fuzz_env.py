"""Property-based fuzz of the env faces (issue 18, docs/architecture.md "Bad input"): over env kwargs
(task, impact, scenario, control_dt, tau_end, randomize, rig overrides, substep, version, num_envs),
reset arguments (seeds, options) and actions (any floats incl. nan / inf, any shapes and dtypes), on
the single and the vector face, raw and under the residual wrappers.  On any input a call either
succeeds or raises ConfigError / ValueError with a one-line message; a rejected call leaves the
env's state (every core table, every RNG, the base's states) bit for bit as it was.
Derandomized, small envs (tau_end <= 2 but where a size bound itself is drawn)."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from sc_gym.env.single import SliderCrankImpactEnv
from sc_gym.env.vector import SliderCrankImpactVectorEnv
from sc_gym.env.wrappers import ResidualVectorWrapper, ResidualWrapper
from sc_gym.physics.params import ConfigError
from test_env_bad_input import assert_same, snapshot

SETTINGS = dict(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
junk = st.sampled_from(["abc", "0.1", None, True, [], {}, b"x", 1j, object()])
small_tau = st.floats(min_value=0.05, max_value=2.0)
dt = st.one_of(st.none(), st.floats(min_value=0.01, max_value=0.5), any_float, st.sampled_from([0, -1, 1e-7, 1e-300]),
               junk)
tau_end = st.one_of(small_tau, small_tau, any_float, st.sampled_from([1e9, 1e300, 0, -1]), junk)
positive = st.floats(min_value=1e-9, max_value=1e300)
rng_value = st.one_of(st.none(), st.floats(min_value=0, max_value=0.5), any_float, st.tuples(any_float, any_float),
                      st.tuples(positive, positive).map(sorted), st.lists(st.floats(-1, 2), max_size=3), junk)
randomize = st.one_of(st.booleans(), st.none(), junk,
                      st.dictionaries(st.sampled_from(["slider_mass", "free_slider_mass", "crank_inertia", "EI",
                                                       "restitution", "theta0", "x_P0", "bogus"]),
                                      rng_value, max_size=3))
rig_value = st.one_of(any_float, positive, st.integers(-2, 4), junk)
rig = st.one_of(st.none(), junk, st.dictionaries(st.sampled_from(["n_modes", "slider_mass", "restitution",
                                                                   "crank_length", "bogus"]),
                                                  rig_value, max_size=2))
ANY = {  # every field's values, good and bad
    "task": st.sampled_from(["position", "speed", "torque", None, 1]),
    "impact": st.sampled_from(["none", "gmb", "cfm", "cfm_emc", "random", ["gmb", "cfm"], ["gmb", "gmb"], "soft", [], 3]),
    "scenario": st.sampled_from(["lab", "paper", "nosuch", 5, "lab_speed"]),
    "control_dt": dt,
    "tau_end": tau_end,
    "randomize": randomize,
    "rig": rig,
    "substep": st.one_of(st.none(), st.floats(min_value=1e-3, max_value=0.1), any_float,
                         st.sampled_from([0, 1e-9, 1.0]), junk),
    "version": st.sampled_from([0, 1, 2, "0", None, 1.0]),
}
good_ranges = st.dictionaries(
    st.sampled_from(["slider_mass", "free_slider_mass", "crank_inertia", "EI", "theta0"]),
    st.one_of(st.floats(0, 0.3), st.none()), max_size=3) | st.just({"restitution": [0.5, 0.7], "x_P0": 0.005})


@st.composite
def env_kwargs(draw):
    """Good arguments with up to two fields drawn from every value (good or bad)."""
    task = draw(st.sampled_from(["position", "speed"]))
    kw = {"task": task, "impact": draw(st.sampled_from(["none", "gmb", "cfm", "cfm_emc", "random"])),
          "scenario": draw(st.sampled_from(["lab", "paper"])),
          "tau_end": draw(st.floats(0.05, 1.0)),
          "randomize": draw(st.booleans() | good_ranges | randomize),
          "rig": draw(st.none() | st.fixed_dictionaries({"n_modes": st.integers(0, 3)})),
          "substep": draw(st.none() | st.floats(5e-3, 0.05)), "version": draw(st.sampled_from([0, 1]))}
    kw["control_dt"] = draw(st.none() | st.floats(0.02, kw["tau_end"]))
    for name in draw(st.lists(st.sampled_from(sorted(ANY)), max_size=2, unique=True)):
        kw[name] = draw(ANY[name])
    return kw


seed_entry = st.one_of(st.integers(0, 9), st.none(), st.integers(-2, -1), st.integers(0, 2 ** 70), any_float, junk)


def seeds(n: int):
    """Seeds of an env of ``n`` envs (n = 1: the single env): none, ints (negative too), junk, and
    lists of n entries (often) or of another length."""
    return st.one_of(st.none(), st.integers(0, 50), st.integers(-3, 2 ** 70), any_float, junk,
                     st.lists(seed_entry, min_size=n, max_size=n), st.lists(seed_entry, min_size=n, max_size=n),
                     st.lists(seed_entry, max_size=5))


options = st.one_of(st.none(), junk, st.dictionaries(st.sampled_from(["reset_mask", "bogus"]),
                                                     st.one_of(st.lists(st.booleans(), max_size=5), junk), max_size=2))
action = st.one_of(st.floats(-1, 1), st.floats(-1, 1), any_float, st.lists(any_float, max_size=5), st.lists(st.lists(any_float, max_size=2), max_size=5),
                   st.integers(-10, 10), junk)
def ops(n: int = 1, max_size: int = 6):
    """Lists of calls: ("reset", seed, options) and ("step", action) (twice as often)."""
    op = st.one_of(st.tuples(st.just("reset"), seeds(n), options), st.tuples(st.just("step"), action),
                   st.tuples(st.just("step"), action))
    return st.lists(op, min_size=1, max_size=max_size)


def _one_line(err: BaseException) -> None:
    msg = str(err)
    assert msg and "\n" not in msg, f"{type(err).__name__}: {msg!r}"


def _build(make):
    """The env, or None when its arguments are refused (ConfigError / ValueError in one line)."""
    try:
        env = make()
    except (ConfigError, ValueError) as err:
        _one_line(err)
        event("env refused")
        return None
    event("env built")
    return env


def _call(env, call) -> bool:
    """Run a call; a rejected one must be ConfigError / ValueError in one line and change nothing."""
    before = snapshot(env)
    try:
        call()
    except (ConfigError, ValueError) as err:
        _one_line(err)
        assert_same(before, snapshot(env))
        event("a call rejected")
        return False
    event("a call ran")
    return True


def _vector_action(a, n):
    """A drawn action, or as often the right shape for the vector face from the drawn number."""
    if isinstance(a, float):
        return np.full((n, 1), a)
    return a


def _run(env, ops, n=None):
    """The calls of ``ops``, after the first property of an env that was built: its arguments were
    checked at construction, so resets (here three seeds) and a step never fail on them."""
    for s in (0, 1, 2):
        env.reset(seed=s)
    env.step(np.zeros((n, 1)) if n else np.zeros(1))
    for o in ops:
        if o[0] == "reset":
            _call(env, lambda: env.reset(seed=o[1], options=o[2]))
            continue
        u = env.unwrapped
        if n is None and u._core.done(0):  # the single env's episode ended: it needs a reset
            _call(env, lambda: env.reset())
            continue
        a = o[1] if n is None else _vector_action(o[1], n)
        _call(env, lambda: env.step(a))


@settings(max_examples=300, **SETTINGS)
@given(kw=env_kwargs(), residual=st.booleans(), ops=ops())
def test_fuzz_single_env(kw, residual, ops):
    env = _build(lambda: SliderCrankImpactEnv(**kw))
    if env is None:
        return
    if residual:
        env = _build(lambda: ResidualWrapper(env, base="default"))
        if env is None:
            return
    _run(env, ops)


@settings(max_examples=300, **SETTINGS)
@given(kw=env_kwargs(), n=st.sampled_from([1, 2, 3, 4, 4, 0, -1, 2.5, True, "2", 10 ** 9]), residual=st.booleans(),
       ops=ops(4))
def test_fuzz_vector_env(kw, n, residual, ops):
    env = _build(lambda: SliderCrankImpactVectorEnv(n, **kw))
    if env is None:
        return
    if residual:
        env = _build(lambda: ResidualVectorWrapper(env, base="default"))
        if env is None:
            return
    _run(env, ops, env.unwrapped.num_envs)
    env.close()


@settings(max_examples=120, **SETTINGS)
@given(ops=ops(3, 12))
def test_fuzz_calls_on_a_running_vector_env(ops):
    """Reset and step arguments alone, on a running randomized vector env (tau_end 0.3: autoresets)."""
    env = SliderCrankImpactVectorEnv(3, impact="random", tau_end=0.3, randomize=True)
    env.reset(seed=1)
    _run(env, ops, 3)
    env.close()
