"""The native vector face of SliderCrankImpact-v0 (docs/env.md, ``sc_gym.env.vector``).

Ground truth: N single envs (``gymnasium.make``, the core with N = 1) stepped in Python with the
same seeds and actions, with Gymnasium's next-step autoreset mimicked on them (the step after an
episode ended resets the env: reward 0, not terminated, not truncated, the reset observation).

The vector face steps ranges of its envs in threads (the compiled step releases the GIL) once it
has at least ``sc_gym.env.core.MIN_ENVS_PER_THREAD`` envs per thread; the small envs of most tests
step in one thread, ``test_parallel_threads_match_single_envs`` on every thread numba allows.
"""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym
import numba
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

import baselines
import sc_gym
from sc_gym import ConfigError
from sc_gym.env.wrappers import ResidualVectorWrapper, ResidualWrapper

ENV_ID = sc_gym.ENV_ID
OBS_ATOL = 2e-7
RTOL, ATOL = 1e-9, 1e-12


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------
def make_vec(n, base=None, **kw):
    venv = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    if base is not None:
        venv = ResidualVectorWrapper(venv, base=base)
    return venv


def make_single(base=None, **kw):
    env = gym.make(ENV_ID, **kw)
    if base is not None:
        env = ResidualWrapper(env, base=base)
    return env


class Mirror:
    """N single envs stepped in Python with next-step autoreset: the vector face's ground truth."""

    def __init__(self, n, base=None, **kw):
        self.envs = [make_single(base, **kw) for _ in range(n)]
        self.pending = [False] * n
        self.n = n

    def reset(self, seed=None):
        seeds = [None] * self.n if seed is None else (
            [seed + i for i in range(self.n)] if isinstance(seed, int) else list(seed))
        out = [e.reset(seed=s) for e, s in zip(self.envs, seeds)]
        self.pending = [False] * self.n
        return np.stack([o for o, _ in out]), [i for _, i in out]

    def reset_env(self, i):
        self.pending[i] = False
        return self.envs[i].reset()

    def step(self, actions):
        """One step of each env: a list of (obs, reward, terminated, truncated, info, was_reset)."""
        out = []
        for i, env in enumerate(self.envs):
            if self.pending[i]:
                obs, info = self.reset_env(i)
                out.append((obs, 0.0, False, False, info, True))
            else:
                obs, r, term, trunc, info = env.step(actions[i])
                self.pending[i] = term or trunc
                out.append((obs, r, term, trunc, info, False))
        return out


def assert_state_matches(venv, i, env, exact=False):
    """Sub-env i's plant, tracker, base-controller and contact state, step index and done flag
    equal the single env's."""
    vc, sc = venv.unwrapped._core, env.unwrapped._core
    check = np.testing.assert_array_equal if exact else (
        lambda a, b, **k: np.testing.assert_allclose(a, b, rtol=RTOL, atol=ATOL, **k))
    check(vc.y(i), sc.y(0), err_msg=f"plant state y of env {i}")
    check(vc.xr(i), sc.xr(0), err_msg=f"tracker state of env {i}")
    check(vc.base_state(i), env.unwrapped.controller_state, err_msg=f"base controller state of env {i}")
    check(vc.cs(i), sc.cs(0), err_msg=f"contact state of env {i}")
    assert vc.step_index(i) == sc.step_index(0)
    assert vc.done(i) == sc.done(0)


def assert_step_matches(venv, step, ref, k):
    """The vector step's outputs (obs, rew, term, trunc, info) equal the single envs' (ref)."""
    obs, rew, term, trunc, info = step
    for i, (o, r, te, tr, inf, was_reset) in enumerate(ref):
        where = f"step {k}, env {i}"
        np.testing.assert_allclose(obs[i], o, rtol=0, atol=OBS_ATOL, err_msg=where)
        assert term[i] == te and trunc[i] == tr, where
        if was_reset:  # the autoreset step: the reset info of the single env, as the sync vector env gives
            assert rew[i] == 0.0, where
            assert not info["_reward_terms"][i] and not info["_success"][i], where
            for key in ("tau", "current", "current_demand", "G_norm", "tracking_error", "reference"):
                assert info["_" + key][i], where
                np.testing.assert_allclose(info[key][i], inf[key], rtol=RTOL, atol=ATOL, err_msg=f"{where}: {key}")
            assert info["_validity"][i] and info["validity"]["axial_load_ratio"][i] == pytest.approx(
                inf["validity"]["axial_load_ratio"], rel=RTOL, abs=ATOL), where
            continue
        np.testing.assert_allclose(rew[i], r, rtol=RTOL, atol=ATOL, err_msg=where)
        assert info["_tau"][i] and info["tau"][i] == inf["tau"], where
        for key in ("current", "current_demand", "G_norm", "tracking_error", "reference"):
            assert info["_" + key][i], where
            np.testing.assert_allclose(info[key][i], inf[key], rtol=RTOL, atol=ATOL, err_msg=f"{where}: {key}")
        for key in ("base_current", "residual_current"):
            assert (key in info) == (key in inf), f"{where}: {key}"
            if key in inf:
                np.testing.assert_allclose(info[key][i], inf[key], rtol=RTOL, atol=ATOL, err_msg=f"{where}: {key}")
        assert bool(info["contact"][i]) == inf["contact"], where
        for name, v in inf["reward_terms"].items():
            assert info["reward_terms"]["_" + name][i], f"{where}: reward term {name}"
            np.testing.assert_allclose(info["reward_terms"][name][i], v, rtol=RTOL, atol=ATOL, err_msg=where)
        assert info["reward_terms"]["_divergence"][i] == te, where
        np.testing.assert_allclose(info["validity"]["axial_load_ratio"][i], inf["validity"]["axial_load_ratio"],
                                   rtol=RTOL, atol=ATOL, err_msg=where)
        assert info["n_impacts"][i] == len(inf["impacts"]), where
        assert info["_impacts"][i] == (len(inf["impacts"]) > 0), where
        if inf["impacts"]:
            for ev, ev_ref in zip(info["impacts"][i], inf["impacts"]):
                np.testing.assert_allclose([ev.tau_start, ev.tau_end, ev.impulse],
                                           [ev_ref.tau_start, ev_ref.tau_end, ev_ref.impulse],
                                           rtol=RTOL, atol=ATOL, err_msg=where)
        assert info["_success"][i] == (te or tr), where
        if te or tr:
            assert bool(info["success"][i]) == inf["success"], where


def run_against_mirror(venv, mirror, actions_of, n_steps, seed, exact_state=False):
    """Reset both with ``seed``, step both ``n_steps`` times with ``actions_of(k)`` and compare every
    step; returns per-step (term, trunc, n_impacts) of the vector face."""
    obs, info = venv.reset(seed=seed)
    ref_obs, _ = mirror.reset(seed=seed)
    np.testing.assert_allclose(obs, ref_obs, rtol=0, atol=OBS_ATOL)
    for i, env in enumerate(mirror.envs):
        assert_state_matches(venv, i, env, exact_state)
    log = []
    for k in range(n_steps):
        a = actions_of(k)
        step = venv.step(a)
        assert_step_matches(venv, step, mirror.step(a), k)
        for i, env in enumerate(mirror.envs):
            assert_state_matches(venv, i, env, exact_state)
        log.append((step[2].copy(), step[3].copy(), step[4]["n_impacts"].copy()))
    return log


def random_actions(n, amplitudes, seed=1234):
    rng = np.random.default_rng(seed)
    amp = np.asarray(amplitudes, float).reshape(n, 1)
    cache = {}

    def actions_of(k):
        if k not in cache:
            cache[k] = (amp * rng.uniform(-1.0, 1.0, (n, 1))).astype(np.float32)
        return cache[k]

    return actions_of


# ------------------------------------------------------------------------------------------
# every sub-env is the single env
# ------------------------------------------------------------------------------------------
# (task, base) pairs: raw and residual over each task's compiled bases
CONTROL = [("position", None), ("position", "vsc_stabilizer"), ("position", "lqr"), ("speed", None),
           ("speed", "vsc_speed")]
IMPACTS = ["none", "gmb", "cfm", "cfm_emc"]


@pytest.mark.parametrize("randomize", [False, True], ids=["nominal", "randomized"])
@pytest.mark.parametrize("impact", IMPACTS)
@pytest.mark.parametrize("task, base", CONTROL, ids=[f"{t}-{b or 'raw'}" for t, b in CONTROL])
def test_sub_envs_equal_single_envs(task, base, impact, randomize):
    """Every sub-env equals the single env of its seed over full episodes with next-step resets:
    obs, rewards, terminated/truncated, info, and the exact plant/tracker/base/contact state.
    Raw: one env driven hard, one moderately, one gently; residual: full residual actions.  Each
    run lasts past the impacts and into the second episode of every env."""
    n = 3
    # impacts: raw random actions reach P at tau ~3-6, residual position at ~12-13, speed at ~15-17
    if impact == "none":
        tau_end, n_steps = 5.0, 60
    elif base is None:
        tau_end, n_steps = 8.0, 95
    else:
        tau_end, n_steps = (13.5, 145) if task == "position" else (18.0, 190)
    kw = dict(task=task, impact=impact, randomize=randomize, tau_end=tau_end)
    amps = [1.0, 0.3, 0.1] if base is None else [1.0, 1.0, 1.0]
    venv = make_vec(n, base, **kw)
    mirror = Mirror(n, base, **kw)
    log = run_against_mirror(venv, mirror, random_actions(n, amps), n_steps, seed=101)
    ended = np.array([t | tr for t, tr, _ in log])
    assert ended.any(axis=0).all(), "every env must finish an episode (and so be reset) in the run"
    if impact != "none":
        assert sum(int(ni.sum()) for _, _, ni in log) >= 1, "the run must contain impacts"
    if base is not None:
        assert venv.unwrapped._core.n_shared > 0  # the base runs inside the core


def test_parallel_threads_match_single_envs():
    """The same with the envs stepped in threads (two ranges at least, whatever the machine)."""
    from sc_gym.env import core as cm

    before = numba.get_num_threads()
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    n = 2 * cm.MIN_ENVS_PER_THREAD
    kw = dict(task="position", impact="cfm", randomize=True, tau_end=13.5)
    venv = make_vec(n, "vsc_stabilizer", **kw)
    mirror = Mirror(n, "vsc_stabilizer", **kw)
    try:
        log = run_against_mirror(venv, mirror, random_actions(n, [1.0] * n, seed=9), 140, seed=3)
    finally:
        numba.set_num_threads(before)
    assert sum(int(ni.sum()) for _, _, ni in log) >= n
    assert numba.config.NUMBA_NUM_THREADS < 2 or venv.unwrapped._core._pool_size >= 2


def test_thread_shares_do_not_change_results_and_stay_bounded():
    """The calling thread's share of the envs (balanced from the threads' finish times) moves the
    range bounds only: with shares forced to 0.1 and 0.9 every step gives the same numbers as
    with equal shares, and the balancing keeps the share inside [0.1, 0.9]."""
    from sc_gym.env import core as cm

    before = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    n = 2 * cm.MIN_ENVS_PER_THREAD
    acts = random_actions(n, [1.0] * n, seed=4)
    try:
        runs = []
        for share in (None, 0.1, 0.9):
            venv = make_vec(n, "vsc_stabilizer", task="position", impact="cfm", randomize=True)
            venv.reset(seed=5)
            core = venv.unwrapped._core
            out = []
            for k in range(30):
                if share is not None:
                    core._main_share = share
                obs, rew, term, trunc, _ = venv.step(acts(k))
                out.append((obs.copy(), rew.copy()))
                assert 0.1 <= core._main_share <= 0.9
            runs.append(out)
    finally:
        numba.set_num_threads(before)
    for other in runs[1:]:
        for (o0, r0), (o1, r1) in zip(runs[0], other):
            np.testing.assert_array_equal(o0, o1)
            np.testing.assert_array_equal(r0, r1)


def test_thread_hand_offs_give_the_same_numbers(monkeypatch):
    """The parallel step's three ways to run the worker's range -- the spinning hand-off
    (``sc_gym.env.handoff``), the same with workers that block after every range (``SPIN_S = 0``: each
    step wakes them through the OS) and the blocking thread pool used off x86-64 -- give the
    numbers of one thread, step for step, over episodes with impacts and autoresets."""
    from sc_gym.env import handoff
    from sc_gym.env import core as cm

    before = numba.get_num_threads()
    n = 2 * cm.MIN_ENVS_PER_THREAD
    acts = random_actions(n, [1.0] * n, seed=12)
    runs = {}
    try:
        for mode in ("one", "spin", "block", "pool"):
            numba.set_num_threads(1 if mode == "one" else min(2, numba.config.NUMBA_NUM_THREADS))
            monkeypatch.setattr(handoff, "SUPPORTED", handoff.SUPPORTED and mode != "pool")
            monkeypatch.setattr(handoff, "SPIN_S", 0.0 if mode == "block" else 1e-3)
            venv = make_vec(n, "vsc_stabilizer", task="position", impact="cfm", randomize=True, tau_end=13.5)
            venv.reset(seed=21)
            out = []
            for k in range(145):  # 135-step episodes (impacts from tau ~ 11): one autoreset of every env
                obs, rew, term, trunc, info = venv.step(acts(k))
                out.append((obs.copy(), rew.copy(), term | trunc, info["n_impacts"].copy()))
            if mode != "one" and numba.config.NUMBA_NUM_THREADS >= 2:
                assert venv.unwrapped._core._pool_size == 2
            venv.close()
            runs[mode] = out
    finally:
        numba.set_num_threads(before)
    assert sum(int(ni.sum()) for *_, ni in runs["one"]) >= n, "the run must contain impacts"
    assert runs["one"][134][2].all(), "every env must end an episode at step 135"
    for mode in ("spin", "block", "pool"):
        for (o0, r0, e0, n0), (o1, r1, e1, n1) in zip(runs["one"], runs[mode]):
            np.testing.assert_array_equal(o0, o1)
            np.testing.assert_array_equal(r0, r1)
            np.testing.assert_array_equal(e0, e1)
            np.testing.assert_array_equal(n0, n1)


# ------------------------------------------------------------------------------------------
# seeding and reset
# ------------------------------------------------------------------------------------------
def _plants(venv):
    return [m.rig for m in venv.unwrapped._core.plant_models]


def test_seeding_per_env_and_rng_continues_across_episodes():
    n = 3
    kw = dict(randomize=True, tau_end=2.0)
    venv = make_vec(n, **kw)
    mirror = Mirror(n, **kw)

    def check(obs, ref_obs):
        np.testing.assert_allclose(obs, ref_obs, rtol=0, atol=OBS_ATOL)
        for i, env in enumerate(mirror.envs):
            assert _plants(venv)[i] == env.unwrapped.plant_rig
            assert_state_matches(venv, i, env)

    # reset(seed=s): env i gets s + i
    obs, _ = venv.reset(seed=7)
    check(obs, mirror.reset(seed=7)[0])
    assert venv.unwrapped.np_random_seeds == (7, 8, 9)
    first = _plants(venv)
    assert len({r.slider_mass for r in first}) == n  # different seeds, different plants
    # the same seed again: the same plants
    venv.reset(seed=7)
    assert _plants(venv) == first
    # reset(seed=[...]): each its own
    seeds = [3, 100, 5]
    obs, _ = venv.reset(seed=seeds)
    check(obs, mirror.reset(seed=seeds)[0])
    assert venv.unwrapped.np_random_seeds == tuple(seeds)
    seeded = _plants(venv)
    # a later reset() without seed continues each env's RNG: new plants, the single envs' second episode
    obs, _ = venv.reset()
    check(obs, mirror.reset()[0])
    second = _plants(venv)
    assert all(a != b for a, b in zip(seeded, second))
    # an autoreset continues it too (tau_end = 2: 20 steps, the 21st resets)
    for k in range(21):
        a = np.zeros((n, 1), np.float32)
        assert_step_matches(venv, venv.step(a), mirror.step(a), k)
    third = _plants(venv)
    assert all(a != b for a, b in zip(second, third))
    for i, env in enumerate(mirror.envs):
        assert third[i] == env.unwrapped.plant_rig
    with pytest.raises(ValueError, match="num_envs"):
        venv.reset(seed=[1, 2])


def test_reset_mask_resets_only_masked_envs():
    n = 3
    kw = dict(randomize=True, impact="cfm", tau_end=3.0)
    venv = make_vec(n, **kw)
    mirror = Mirror(n, **kw)
    actions_of = random_actions(n, [0.5] * n, seed=5)
    run_against_mirror(venv, mirror, actions_of, 10, seed=11)
    core = venv.unwrapped._core
    state0, plant0 = core.state.copy(), core.plant.copy()
    prev_obs = core.obs.copy()
    mask = np.array([True, False, True])
    obs, info = venv.reset(options={"reset_mask": mask})
    # env 1: bit for bit untouched (state, plant, observation)
    assert np.array_equal(core.state[1], state0[1]) and np.array_equal(core.plant[1], plant0[1])
    assert np.array_equal(obs[1], prev_obs[1])
    # envs 0 and 2: their single env's next episode (RNG continued)
    for i in (0, 2):
        ref_obs, _ = mirror.reset_env(i)
        np.testing.assert_allclose(obs[i], ref_obs, rtol=0, atol=OBS_ATOL)
        assert core.step_index(i) == 0 and not np.array_equal(core.plant[i], plant0[i])
    for i, env in enumerate(mirror.envs):
        assert_state_matches(venv, i, env)
    assert np.array_equal(info["_tau"], mask) and np.array_equal(info["_G_norm"], mask)
    # and the run goes on: env 1 ends at step 30, envs 0 and 2 at 40, each reset the step after
    for k in range(10, 45):
        a = actions_of(k)
        assert_step_matches(venv, venv.step(a), mirror.step(a), k)
        for i, env in enumerate(mirror.envs):
            assert_state_matches(venv, i, env)
    for bad in (np.array([1, 0, 1]), np.array([True, False]), np.ones((n, 1), bool)):
        with pytest.raises(ValueError, match="reset_mask"):
            venv.reset(options={"reset_mask": bad})


# ------------------------------------------------------------------------------------------
# divergence of one sub-env
# ------------------------------------------------------------------------------------------
def test_divergent_sub_env_terminates_alone_and_resets_next_step():
    n = 3
    kw = dict(task="position", impact="none", tau_end=5.0)
    c_max = make_single(**kw).unwrapped.c_max()
    n_ep = 50

    def drive(k):  # env 1 at full current, the others at zero
        a = np.zeros((n, 1), np.float32)
        a[1] = 1.0
        return a

    venv = make_vec(n, **kw)
    mirror = Mirror(n, **kw)
    venv.reset(seed=0)
    mirror.reset(seed=0)
    still = make_vec(n, **kw)  # every env at zero: envs 0 and 2 must be bit for bit the same
    still.reset(seed=0)
    terminated_at = []
    for k in range(60):
        a = drive(k)
        step = venv.step(a)
        ref = mirror.step(a)
        assert_step_matches(venv, step, ref, k)
        still.step(np.zeros((n, 1), np.float32))
        obs, rew, term, trunc, info = step
        for i, env in enumerate(mirror.envs):
            assert_state_matches(venv, i, env)
        for i in (0, 2):
            assert np.array_equal(venv.unwrapped._core.state[i], still.unwrapped._core.state[i])
            assert np.array_equal(obs[i], still.unwrapped._core.obs[i])
            assert not term[i]
        if term[1]:
            steps_done = mirror.envs[1].unwrapped._core.step_index(0)
            assert rew[1] < 0 and np.isfinite(rew[1])
            assert info["reward_terms"]["_divergence"].tolist() == [False, True, False]
            assert info["reward_terms"]["divergence"][1] == pytest.approx(-(n_ep - steps_done) * c_max, rel=1e-12)
            assert info["_success"].tolist() == [False, True, False] and not info["success"][1]
            terminated_at.append(k)
        if terminated_at and k == terminated_at[-1] + 1:  # the step after: env 1 reset
            assert rew[1] == 0.0 and not term[1] and not trunc[1]
            assert venv.unwrapped._core.step_index(1) == 0
    assert len(terminated_at) >= 2 and terminated_at[0] < n_ep - 1  # diverged early, and again after the reset


# ------------------------------------------------------------------------------------------
# bad actions
# ------------------------------------------------------------------------------------------
def test_bad_actions_raise_and_change_no_state():
    n = 3
    venv = make_vec(n, impact="cfm", tau_end=0.3)  # 3 steps: all envs end at step 3
    venv.reset(seed=0)
    core = venv.unwrapped._core
    ok = np.full((n, 1), 0.2, np.float32)
    for k in range(3):
        venv.step(ok)
    # every env now waits for its autoreset: a bad action must not trigger it either
    for bad, words in [
        (np.array([[0.1], [np.nan], [0.1]]), r"env\(s\) \[1\].*not finite"),
        (np.array([[np.inf], [0.0], [-np.inf]]), r"env\(s\) \[0, 2\].*not finite"),
        (np.zeros((n, 2)), "shape"),
        (np.zeros((n + 1, 1)), "shape"),
        (np.zeros(1), "shape"),
        (np.zeros((1, n)), "shape"),
    ]:
        state, plant, obs = core.state.copy(), core.plant.copy(), core.obs.copy()
        with pytest.raises(ValueError, match=words):
            venv.step(bad)
        assert np.array_equal(core.state, state, equal_nan=True) and np.array_equal(core.plant, plant)
        assert np.array_equal(core.obs, obs)
    # still usable: the next good step is the autoreset
    obs, rew, term, trunc, info = venv.step(ok)
    assert np.all(rew == 0.0) and not term.any() and not trunc.any()
    assert all(core.step_index(i) == 0 for i in range(n))
    # mid-episode too, and a (N,) action is the same as (N, 1)
    venv.step(ok)
    state = core.state.copy()
    with pytest.raises(ValueError, match="not finite"):
        venv.step(np.array([0.0, 0.0, np.nan]))
    assert np.array_equal(core.state, state)
    flat = make_vec(n, impact="cfm", tau_end=0.3)
    flat.reset(seed=0)
    for _ in range(5):
        flat.step(ok.reshape(n))
    assert np.array_equal(flat.unwrapped._core.state, state)
    fresh = make_vec(n, tau_end=1.0)
    with pytest.raises(RuntimeError, match="reset"):
        fresh.step(ok)


# ------------------------------------------------------------------------------------------
# the VectorEnv contract
# ------------------------------------------------------------------------------------------
def check_info_structure(info, n, where="info"):
    """A Gymnasium vector info: a dict of arrays (first axis n), a bool (n,) mask "_key" per key."""
    assert isinstance(info, dict), where
    for key, value in info.items():
        if key.startswith("_"):
            assert key[1:] in info, f"{where}: mask {key} without its key"
            assert isinstance(value, np.ndarray) and value.dtype == np.bool_ and value.shape == (n,), \
                f"{where}: mask {key}"
        else:
            assert "_" + key in info, f"{where}: {key} has no mask"
            if isinstance(value, dict):
                check_info_structure(value, n, f"{where}[{key!r}]")
            else:
                assert isinstance(value, np.ndarray) and value.shape[:1] == (n,), f"{where}: {key}"


def test_vector_env_contract():
    n = 3
    kw = dict(task="position", impact="cfm", tau_end=3.0)
    venv = make_vec(n, **kw)
    single = make_single(**kw)
    assert isinstance(venv, gym.vector.VectorEnv) and venv.unwrapped is venv
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.num_envs == n
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    n_obs = len(single.unwrapped.observation_names)
    assert venv.observation_space == batch_space(single.observation_space, n)
    assert venv.observation_space.shape == (n, n_obs) and venv.observation_space.dtype == np.float32
    assert venv.action_space.shape == (n, 1) and venv.action_space.dtype == np.float32
    assert venv.action_space == batch_space(single.action_space, n)
    assert venv.observation_names == single.unwrapped.observation_names

    obs, info = venv.reset(seed=42)
    assert obs.dtype == np.float32 and obs.shape == (n, n_obs) and venv.observation_space.contains(obs)
    check_info_structure(info, n, "reset info")
    mirror = Mirror(n, **kw)
    mirror.reset(seed=42)
    venv.action_space.seed(0)
    # env 0 diverges (full current), envs 1 and 2 truncate at step 30: ends at different steps
    actions = lambda k: np.vstack([[1.0], venv.action_space.sample()[1:] * 0.2]).astype(np.float32)  # noqa: E731
    ended_before = np.zeros(n, bool)
    seen_end = np.zeros(n, bool)
    seen_reset = np.zeros(n, bool)
    for k in range(40):
        a = actions(k)
        step = venv.step(a)
        ref = mirror.step(a)
        obs, rew, term, trunc, info = step
        assert obs.dtype == np.float32 and obs.shape == (n, n_obs) and venv.observation_space.contains(obs)
        assert isinstance(rew, np.ndarray) and rew.dtype.kind == "f" and rew.shape == (n,)
        for flag in (term, trunc):
            assert isinstance(flag, np.ndarray) and flag.dtype == np.bool_ and flag.shape == (n,)
        check_info_structure(info, n, f"step {k} info")
        ended = term | trunc
        assert np.array_equal(info["_success"], ended)
        assert not (term & trunc).any()
        # the step after an end: reward 0, not ended, the single env's reset observation
        for i in np.flatnonzero(ended_before):
            assert rew[i] == 0.0 and not term[i] and not trunc[i]
            assert ref[i][5]
            np.testing.assert_allclose(obs[i], ref[i][0], rtol=0, atol=OBS_ATOL)
            seen_reset[i] = True
        assert_step_matches(venv, step, ref, k)
        seen_end |= ended
        ended_before = ended
    assert seen_end.all() and seen_reset.all()


def _nested_masks_within_outer(info, where="info"):
    """Every nested "_key" mask is False where its dict's own mask is False (an env without the
    dict has none of its entries), as Gymnasium's Sync/AsyncVectorEnv build infos."""
    bad = []
    for key, value in info.items():
        if isinstance(value, dict) and not key.startswith("_"):
            outer = info["_" + key]
            for sub, m in value.items():
                if sub.startswith("_") and np.any(m & ~outer):
                    bad.append(f"{where}[{key!r}][{sub!r}]")
    return bad


def test_nested_info_masks_follow_the_outer_mask():
    """On the autoreset step the reset envs carry their reset info (as the sync vector env does):
    reward terms masked out, validity the single env's at reset; no nested mask is True where its
    outer mask is False."""
    venv = make_vec(2, tau_end=0.3)
    venv.reset(seed=0)
    for _ in range(3):
        venv.step(np.zeros((2, 1), np.float32))
    _, _, _, _, info = venv.step(np.zeros((2, 1), np.float32))  # the autoreset step of both envs
    assert not info["_reward_terms"].any()
    assert _nested_masks_within_outer(info) == []
    single = gym.make(ENV_ID, tau_end=0.3)
    single.reset(seed=0)
    for _ in range(3):
        single.step(np.zeros(1, np.float32))
    _, reset_info = single.reset()
    assert info["tau"][0] == 0.0 and info["_validity"][0]
    assert info["validity"]["axial_load_ratio"][0] == reset_info["validity"]["axial_load_ratio"]
    assert info["G_norm"][0] == reset_info["G_norm"] and info["reference"][0] == reset_info["reference"]


def test_residual_vector_wrapper_contract():
    n = 2
    venv = ResidualVectorWrapper(make_vec(n, task="position", tau_end=2.0))
    assert venv.base.name == baselines.default_for("position")
    assert venv.scale == pytest.approx(0.1 * venv.unwrapped.current_limit)
    obs, _ = venv.reset(seed=0)
    obs, rew, term, trunc, info = venv.step(np.zeros((n, 1), np.float32))
    check_info_structure(info, n)
    assert info["_base_current"].all() and np.array_equal(info["residual_current"], np.zeros(n))
    _, _, _, _, info = venv.step(np.ones((n, 1), np.float32))
    np.testing.assert_allclose(info["residual_current"], venv.scale)
    np.testing.assert_allclose(info["current"], np.clip(info["base_current"] + venv.scale, -20.0, 20.0), rtol=1e-12)
    assert ResidualVectorWrapper(make_vec(n, task="speed", tau_end=2.0)).base.name == "vsc_speed"


@pytest.mark.parametrize("task, base, words", [
    ("position", "vsc_shaped", "compiled"),
    ("position", "vsc_speed", "task"),
    ("speed", "vsc_stabilizer", "task"),
    ("speed", "lqr", "task"),
])
def test_residual_vector_wrapper_rejects_bad_bases(task, base, words):
    with pytest.raises(ConfigError, match=words):
        ResidualVectorWrapper(make_vec(2, task=task, tau_end=2.0), base=base)


def test_residual_vector_wrapper_needs_the_native_face():
    sync = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="sync", tau_end=1.0)
    with pytest.raises(ConfigError, match="native"):
        ResidualVectorWrapper(sync)
    sync.close()


def test_render_rgb_array_draws_env_0():
    kw = dict(render_mode="rgb_array", randomize=True, tau_end=2.0)
    venv = make_vec(3, **kw)
    single = make_single(**kw)
    venv.reset(seed=4)
    single.reset(seed=4)
    for _ in range(8):  # envs 1 and 2 elsewhere: other plants, other currents
        venv.step(np.array([[1.0], [-1.0], [0.0]], np.float32))
        single.step(np.full(1, 1.0, np.float32))
    frame = venv.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 0 and frame.shape[1] > 0
    assert frame.std() > 0
    assert np.array_equal(frame, single.render())  # env 0 is drawn: the single env's picture
    venv.close()
    single.close()
    with pytest.raises(ConfigError, match="render_mode"):
        make_vec(2, render_mode="human")


def test_sync_mode_equals_native_face():
    n = 3
    kw = dict(task="speed", impact="gmb", randomize=True, tau_end=3.0)
    sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync", **kw)
    native = make_vec(n, **kw)
    assert sync.metadata["autoreset_mode"] == native.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert sync.single_observation_space == native.single_observation_space
    assert sync.observation_space == native.observation_space and sync.action_space == native.action_space
    o_s, _ = sync.reset(seed=8)
    o_n, _ = native.reset(seed=8)
    np.testing.assert_allclose(o_s, o_n, rtol=0, atol=OBS_ATOL)
    actions_of = random_actions(n, [1.0, 0.5, 0.2], seed=2)
    for k in range(45):  # 30 steps, the reset, and into the second episode
        a = actions_of(k)
        o_s, r_s, te_s, tr_s, i_s = sync.step(a)
        o_n, r_n, te_n, tr_n, i_n = native.step(a)
        np.testing.assert_allclose(o_s, o_n, rtol=0, atol=OBS_ATOL, err_msg=f"step {k}")
        np.testing.assert_allclose(r_s, r_n, rtol=RTOL, atol=ATOL, err_msg=f"step {k}")
        assert np.array_equal(te_s, te_n) and np.array_equal(tr_s, tr_n)
        stepped = i_n["_current"]
        assert np.all(i_s["_current"][stepped])
        np.testing.assert_allclose(i_s["current"][stepped], i_n["current"][stepped], rtol=RTOL, atol=ATOL)
        np.testing.assert_allclose(i_s["tau"][stepped], i_n["tau"][stepped], rtol=0, atol=0)
    sync.close()


def test_a_base_with_another_reference_runs_on_the_single_envs_slow_path_only():
    """A compiled base made with other reference gains than the env's: the single env integrates its
    own reference on the slow path (the episode equals simulate with that controller); the vector
    face refuses it with a clear error."""
    env = gym.make(ENV_ID, tau_end=3.0, substep=0.005)
    core = env.unwrapped
    base = baselines.make("vsc_stabilizer", core.model, scenario=core.scenario, omega_nr=3.5)
    env = ResidualWrapper(env, base=base)
    assert core._base is base  # the slow path
    env.reset(seed=0)
    qs = [core.plant_state.q.copy()]
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(1, np.float32))
        qs.append(core.plant_state.q.copy())
        if term or trunc:
            break
    ctrl = baselines.make("vsc_stabilizer", core.model, scenario=core.scenario, omega_nr=3.5)
    traj = sc_gym.simulation.simulate(core.model, scenario=core.scenario, controller=ctrl, tau_end=3.0)
    np.testing.assert_allclose(np.array(qs), traj.q, rtol=0, atol=1e-12)
    venv = make_vec(2, tau_end=3.0)
    with pytest.raises(ConfigError, match="another reference"):
        ResidualVectorWrapper(venv, base=baselines.make("vsc_stabilizer", venv.unwrapped.model,
                                                        scenario=venv.unwrapped.scenario, omega_nr=3.5))


# ------------------------------------------------------------------------------------------
# impact drawn per episode
# ------------------------------------------------------------------------------------------
def _episode(env, seed, n_steps, amp=0.6):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n_steps):
        obs, r, term, trunc, info = env.step(amp * rng.uniform(-1, 1, 1))
        out.append(np.concatenate([obs, [r, info["n_impacts"] if "n_impacts" in info else len(info["impacts"])]]))
        if term or trunc:
            break
    return out, env.unwrapped.episode_impact


def test_random_impact_draws_every_model_and_matches_the_fixed_env():
    """impact="random" draws every model over seeds (after the plant draw, from the env's RNG), and
    an episode equals the fixed-model env of the drawn model with the same seed; the vector face
    draws the same per sub-env."""
    kw = dict(randomize=True, tau_end=6.0)
    env = make_single(impact="random", **kw)
    fixed = {m: make_single(impact=m, **kw) for m in sc_gym.physics.params.IMPACT_MODELS}
    drawn = []
    for seed in range(12):
        got, model = _episode(env, seed, 60)
        want, _ = _episode(fixed[model], seed, 60)
        drawn.append(model)
        assert len(got) == len(want)
        for a, b in zip(got[1:], want[1:]):
            np.testing.assert_allclose(a, b, rtol=RTOL, atol=OBS_ATOL)
    assert set(drawn) == set(sc_gym.physics.params.IMPACT_MODELS), drawn
    venv = make_vec(12, impact="random", **kw)
    venv.reset(seed=0)
    assert list(venv.unwrapped.episode_impacts) == drawn


def test_impact_list_draws_from_the_list_only():
    env = make_single(impact=["none", "cfm"], tau_end=2.0)
    models = set()
    for seed in range(10):
        env.reset(seed=seed)
        models.add(env.unwrapped.episode_impact)
    assert models == {"none", "cfm"}


@pytest.mark.parametrize("bad", ["bogus", [], ["cfm", "cfm"], ["cfm", "hertz"], 3])
def test_bad_impact_is_a_clear_error(bad):
    with pytest.raises(ConfigError, match="impact"):
        make_single(impact=bad)
