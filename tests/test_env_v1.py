"""SliderCrankImpact-v1's reward and observation (docs/env.md) against an independent computation:
``sc_gym.simulation.simulate`` (rk4 at its own 0.005 sub-step) replays the env's applied currents on a grid of
the env's sub-steps, SciPy integrates the reference model, and the running costs are integrated
by the trapezoid over that grid; the current and current-rate terms follow from the currents.
v0 is untouched (its regression data, tests/test_env_regression.py)."""

import math

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sc_gym
from sc_gym.env import reward as rwm
from sc_gym.env.single import env_config
from sc_gym.physics.reference import reference_coefficients
from sc_gym.env.wrappers import ResidualWrapper

CFG = env_config()
SUB = 6  # the env's sub-steps per 0.1 tau step at its default 1/60 (the trapezoid's nodes)


def _episode(task, impact, n_steps, seed=4):
    """A residual episode over the task's default base with a random residual (so it tracks and
    meets P) and its (obs, reward, info) per step."""
    env = ResidualWrapper(gym.make(sc_gym.ENV_ID_V1, task=task, impact=impact, tau_end=n_steps * 0.1), base="default")
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n_steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 1))
        rows.append((obs, r, info))
        assert not term
    return env.unwrapped, rows


def _reference(task, sc, tau, start):
    """theta_rm (position) or [omega_rm, int omega_rm] (speed) on ``tau`` by DOP853 (rtol 1e-12)."""
    c = reference_coefficients(task, sc.reference_time_scale, sc.reference_form)
    a = c.a
    if task == "position":
        f = lambda t, x: [x[1], x[2], -a[2] * x[2] - a[1] * x[1] - a[0] * (x[0] - sc.theta_star)]  # noqa: E731
        x0 = [start, 0.0, 0.0]
    else:
        f = lambda t, x: [x[1], -a[1] * x[1] - a[0] * (x[0] - sc.dtheta_star), x[0]]  # noqa: E731
        x0 = [start, 0.0, 0.0]
    return solve_ivp(f, (0, tau[-1]), x0, t_eval=tau, method="DOP853", rtol=1e-12, atol=1e-14).y


@pytest.mark.parametrize("task, impact", [("position", "none"), ("speed", "none"), ("position", "cfm")])
def test_v1_terms_equal_an_independent_integration(task, impact):
    n = 60 if impact == "none" else 140  # the residual position run meets P at tau ~12-13
    env, rows = _episode(task, impact, n)
    sc, lim, dtau = env.scenario, env.current_limit, env.control_dt
    u = np.array([info["current"] for _, _, info in rows])
    model = env.model
    q0 = np.zeros(model.n_q)
    q0[0] = sc.theta0
    dq0 = np.zeros(model.n_q)
    dq0[0] = sc.dtheta0

    def held(tau, plant):  # the env's applied current of the interval holding tau
        return float(u[min(int(tau / dtau + 1e-9), n - 1)])

    # on a grid 10x finer than the env's sub-steps: every 10th sample is a node of the env's
    # trapezoid, except in a CFM contact, where the env refines its sub-steps; those steps are
    # compared with the fine grid's (near-exact) integral to 1e-2 (the trapezoid's own error), the rest to the integration accuracy
    fine = 10
    sub = SUB * fine
    traj = sc_gym.simulation.simulate(model, tau_end=n * dtau, q0=q0, dq0=dq0, impact=impact, controller=held,
                           dt=dtau / sub, x_P0=sc.x_P0, side=sc.side, integrator="rk4")
    if impact != "none":
        assert traj.impacts, "the replay must contain the impact"
    tau = traj.tau
    ref = _reference(task, sc, tau, traj.q[0, 0] if task == "position" else traj.dq[0, 0])
    if task == "position":
        e = traj.q[:, 0] - ref[0]
        verr = np.zeros_like(e)
    else:
        e = (traj.q[:, 0] - traj.q[0, 0]) - ref[2]  # int (theta' - omega_rm) dtau
        verr = np.minimum(np.abs(traj.dq[:, 0] - ref[0]), CFG["reward_v1"]["v_max_rel"] * abs(sc.dtheta_star))
    G = traj.G_norm
    rw, v1 = CFG["reward"], CFG["reward_v1"]
    v_scale = v1["v_scale_rel"] * abs(sc.dtheta_star) if task == "speed" else None
    last = 0.0
    touched = [bool(info["contact"] or info["impacts"]) for _, _, info in rows]
    if impact != "none":
        assert 0 < sum(touched) <= 8, touched  # the contact lasts a few steps
    for k, (obs, r, info) in enumerate(rows):
        contact = touched[k]  # a CFM contact ran in this step (it started, went on or ended in it)
        s = slice(k * sub, (k + 1) * sub + 1, 1 if contact else fine)
        want = {"tracking": -rw["w_e"] * np.trapezoid((e[s] / rw["e_scale"]) ** 2, tau[s]),
                "vibration": -rw["w_G"] * np.trapezoid((G[s] / rw["G_scale"]) ** 2, tau[s]),
                "current": -dtau * rw["w_u"] * (u[k] / lim) ** 2,
                "current_rate": -v1["w_du"] * ((u[k] - last) / lim) ** 2}
        if task == "speed":
            want["speed"] = -v1["w_v"] * np.trapezoid((verr[s] / v_scale) ** 2, tau[s])
        got = info["reward_terms"]
        assert set(got) == set(want), (got.keys(), want.keys())
        for name, w in want.items():
            # the env's states agree with simulate's to ~1e-6 rad (its 1/60 sub-step, README): a term
            # then agrees to 2e-5 relative or 1e-7 absolute (per-step terms are 1e-5 .. 10)
            assert got[name] == pytest.approx(w, rel=1e-2 if contact else 2e-5, abs=1e-7), (k, name)
        assert r == pytest.approx(sum(got.values()), rel=1e-12)
        assert obs[-1] == pytest.approx(u[k] / lim, abs=1e-7)  # u_prev of the next step: this step's current / limit
        last = u[k]


def test_v1_observation_and_spaces():
    env = gym.make(sc_gym.ENV_ID_V1)
    obs, _ = env.reset(seed=0)
    names = env.unwrapped.observation_names
    assert names[-1] == "u_prev" and len(names) == obs.shape[0] == env.observation_space.shape[0]
    assert obs[-1] == 0.0  # U_{-1} = 0 at reset
    v0 = gym.make(sc_gym.ENV_ID)
    assert v0.observation_space.shape[0] == obs.shape[0] - 1 and "u_prev" not in v0.unwrapped.observation_names
    from gymnasium.utils.env_checker import check_env
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("task", ["position", "speed"])
def test_v1_c_max_bounds_every_step(task):
    """c_max of v1 (full current swing, capped speed error) bounds any non-diverged step's cost."""
    L = sc_gym.load_rig().rod_length
    target = 0.1 if task == "speed" else 0.0
    rp = rwm.reward_params(CFG["reward"], 2 * math.pi, 0.5 * L, 20.0, 1, CFG["reward_v1"], target)
    c_max = rwm.c_max(0.1, rp)
    rng = np.random.default_rng(1)
    out, run = np.zeros(rwm.N_TERMS), np.zeros(3)
    for _ in range(300):
        acc = np.zeros(3)
        for _ in range(6):  # a step's trapezoid of running costs at random states
            rwm.running_cost(rng.uniform(-9, 9), rng.uniform(0, 0.5 * L), rng.uniform(-1, 1), rp, run)
            acc += run * 0.1 / 6
        u, up = rng.uniform(-20, 20, 2)
        assert -rwm.step_terms_v1(acc, u, up, 0.1, rp, out) <= c_max * (1 + 1e-12)
    rwm.running_cost(1e3, 10.0, 1e3, rp, run)
    assert -rwm.step_terms_v1(run * 0.1, 20.0, -20.0, 0.1, rp, out) == pytest.approx(c_max, rel=1e-12)


def test_bad_version_is_a_clear_error():
    with pytest.raises(sc_gym.ConfigError, match="version"):
        gym.make(sc_gym.ENV_ID, version=2)


def test_v1_vector_face_equals_single_envs():
    """The vector face of v1 (residual on the base, random impact) equals the single envs per seed."""
    from sc_gym.env.wrappers import ResidualVectorWrapper

    kw = dict(task="speed", impact="random", randomize=True, tau_end=4.0)
    venv = ResidualVectorWrapper(gym.make_vec(sc_gym.ENV_ID_V1, num_envs=3, vectorization_mode="vector_entry_point",
                                              **kw), base="default")
    singles = [ResidualWrapper(gym.make(sc_gym.ENV_ID_V1, **kw), base="default") for _ in range(3)]
    obs, _ = venv.reset(seed=7)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=7 + i)
        np.testing.assert_allclose(obs[i], o, atol=2e-7)
    rng = np.random.default_rng(0)
    for _ in range(40):
        a = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        obs, rew, term, trunc, info = venv.step(a)
        for i, env in enumerate(singles):
            o, r, te, tr, inf = env.step(a[i])
            np.testing.assert_allclose(obs[i], o, atol=2e-7)
            assert rew[i] == pytest.approx(r, rel=1e-9, abs=1e-12)
            for name, v in inf["reward_terms"].items():
                assert info["reward_terms"][name][i] == pytest.approx(v, rel=1e-9, abs=1e-12)
