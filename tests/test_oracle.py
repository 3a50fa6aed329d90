"""The optimal-control oracle (docs/oracle.md): its CasADi model against ``sc_gym.simulation.simulate``, a small
solve, bad input, and its layer (physics: no controller, no env)."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

casadi = pytest.importorskip("casadi")

import sc_gym  # noqa: E402
from sc_gym.oracle.problem import (SOLVED, ContactLaw, OracleProblem, OracleTask, objective_terms,  # noqa: E402
                           reference_offsets, simulate_open_loop, solve)
from sc_gym.oracle.model import OracleModel  # noqa: E402

# the lab scenario's printed reference model (47) at kappa = 0.1: a2 = 2 zeta w + l, a1 = 2 (zeta w l + w^2),
# a0 = w^2 l with w = 0.2828, l = 0.2 (docs/controllers.md)
_W, _L, _Z = 0.2828, 0.2, 0.707
POSITION_A = (_W**2 * _L, 2 * (_Z * _W * _L + _W**2), 2 * _Z * _W + _L)


def _task(theta0=math.pi):
    return OracleTask("position", theta0, 0.0, 2 * math.pi, POSITION_A, 0.30, 1)


def _drawn_rig():
    """A plant unlike the nominal one: three modes and changed masses, inertia and stiffness."""
    rig = sc_gym.load_rig()
    return rig.replace(n_modes=3, slider_mass=1.15 * rig.slider_mass, crank_inertia=0.85 * rig.crank_inertia,
                       rod_youngs_modulus=1.07 * rig.rod_youngs_modulus, structural_damping=0.01,
                       viscous_friction=3e-5)


def test_model_terms_match_dynamics():
    """Mhat, Nhat, J_B, x_B of the energy-derived CasADi model equal the compiled model's."""
    rig = _drawn_rig()
    ref = sc_gym.SliderCrankModel(rig)
    om = OracleModel(ref)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.normal(size=4) * [2.0, 2e-3, 1e-3, 5e-4]
        qd = rng.normal(size=4) * [8.0, 0.2, 0.1, 0.05]
        M, N, J, xB = (np.asarray(v) for v in om.terms(q, qd))
        np.testing.assert_allclose(M, ref.M_hat(q), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(N.ravel(), ref.N_hat(q, qd), rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(J.ravel(), ref.J_B(q), rtol=1e-12, atol=1e-15)
        assert float(xB.ravel()[0]) == pytest.approx(ref.x_B(q), rel=1e-14)


def test_model_matches_simulate_reference():
    """Open-loop random currents (zero-order hold), impact none: the oracle's RK4 on the problem's
    grid agrees with simulate's reference integrator (DOP853, rtol 1e-10) to 1e-8 relative."""
    rig = _drawn_rig()
    plant = sc_gym.SliderCrankModel(rig, omega_ref=sc_gym.load_rig().omega_1)
    dt, n = 0.1, 20
    u = np.random.default_rng(7).uniform(-8.0, 8.0, n)

    def current(tau, state):
        return float(u[min(int(round(tau / dt)), n - 1)])

    traj = sc_gym.simulation.simulate(plant, tau_end=n * dt, q0=[1.0], dq0=[0.3], impact="none", controller=current,
                           integrator="reference", hold="zoh", dt=dt)
    task = OracleTask("position", 1.0, 0.3, 2 * math.pi, POSITION_A, 0.30, 1)
    prob = OracleProblem(OracleModel(plant), task, "none", n * dt, dt, 20.0, substep=1e-3)
    y = simulate_open_loop(prob, u)
    k = plant.n_q
    np.testing.assert_allclose(traj.tau, prob.grid, rtol=0, atol=1e-12)
    th_err = np.max(np.abs(y[:, 0] - traj.q[:, 0])) / np.max(np.abs(traj.q[:, 0]))
    g_err = np.max(np.abs(y[:, 1:k] - traj.q[:, 1:])) / np.max(np.abs(traj.q[:, 1:]))
    dth_err = np.max(np.abs(y[:, k] - traj.dq[:, 0])) / np.max(np.abs(traj.dq[:, 0]))
    assert np.max(np.abs(traj.q[:, 1:])) > 1e-4  # the modes are excited: the check is not vacuous
    assert th_err < 1e-8 and g_err < 1e-8 and dth_err < 1e-8, (th_err, g_err, dth_err)


def test_reference_offsets_match_ode():
    """The NumPy reference (exact discretisation) solves the reference ODE (47)."""
    from scipy.integrate import solve_ivp

    a = POSITION_A
    grid = np.linspace(0.0, 20.0, 41)
    sol = solve_ivp(lambda t, x: [x[1], x[2], -a[2] * x[2] - a[1] * x[1] - a[0] * (x[0] - 2 * math.pi)],
                    (0, 20), [math.pi, 0, 0], t_eval=grid, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(reference_offsets(_task(), grid), sol.y[0], rtol=0, atol=1e-9)


def test_small_solve_lowers_cost_within_limit():
    """A 2-tau problem (20 intervals) from a crude warm start: IPOPT solves it, the cost falls below
    the warm start's (its cost is evaluated by the same problem) and the bound holds."""
    prob = OracleProblem(OracleModel(sc_gym.load_rig()), _task(), "none", 2.0, 0.1, 20.0)
    u_warm = np.full(prob.n_intervals, 3.0)
    sol = solve(prob, u_warm, max_iter=100)
    y_w = simulate_open_loop(prob, u_warm)
    e = y_w[1:, 0] - prob.reference[1:]
    G2 = np.sum(y_w[1:, 1:3] ** 2, axis=1)
    warm_cost = float(np.sum(prob.dtau * (e / 0.05) ** 2 + prob.dtau * G2 / 0.003**2
                             + 0.01 * prob.dtau * (u_warm / 20.0) ** 2))
    assert sol.status in SOLVED
    assert sol.cost_model < 0.5 * warm_cost
    assert sol.cost_model == pytest.approx(sum(sol.terms.values()), rel=1e-12)
    assert np.all(np.abs(sol.u) <= 20.0)
    # the solution's own states satisfy the dynamics: re-simulating its currents gives them
    np.testing.assert_allclose(simulate_open_loop(prob, sol.u)[:, 0], sol.y[:, 0], rtol=0, atol=1e-7)


def test_smoothed_contact_matches_env_law():
    """The smoothed CFM law with the held onset speed: B driven into P at zero current rebounds P as
    simulate's exact CFM contact does (P's velocity and the crank speed after contact to 2 %)."""
    from scipy.optimize import brentq

    from sc_gym.physics.impact import cfm_damping_ratio

    rig = sc_gym.load_rig()
    plant = sc_gym.SliderCrankModel(rig)
    model = OracleModel(plant)
    x_P0 = 0.30
    th = brentq(lambda t: model.x_B(t) - (x_P0 - 2e-3), 1.2 * math.pi, 1.95 * math.pi)
    traj = sc_gym.simulation.simulate(plant, tau_end=1.0, q0=[th], dq0=[0.08], impact="cfm", x_P0=x_P0, side=1,
                           integrator="reference", dt=0.1)
    assert len(traj.impacts) >= 1
    m_star = rig.slider_mass * rig.free_slider_mass / (rig.slider_mass + rig.free_slider_mass)
    law = ContactLaw(m_star, cfm_damping_ratio(rig.restitution, rig.cfm_damping), rig.max_penetration)
    task = OracleTask("position", th, 0.08, 2 * math.pi, POSITION_A, x_P0, 1)
    prob = OracleProblem(model, task, "cfm", 1.0, 0.1, 20.0, contact=law, contact_windows=[(0, 9, law)],
                         fine_substep=1.0 / 2000.0)
    y = simulate_open_loop(prob, np.zeros(10))
    k = model.n_q
    assert y[-1, 2 * k + 1] == pytest.approx(traj.v_P[-1], rel=0.02)
    assert y[-1, k] == pytest.approx(traj.dq[-1, 0], rel=0.02)


# ----------------------------------------------------------------------------------------
# bad input
# ----------------------------------------------------------------------------------------
def test_bad_input_errors():
    model = OracleModel(sc_gym.load_rig())
    prob = OracleProblem(model, _task(), "none", 1.0, 0.1, 20.0)
    with pytest.raises(ValueError, match=r"u_warm has 9 entries; the problem has 10"):
        solve(prob, np.zeros(9))
    bad = np.zeros(10)
    bad[4] = np.nan
    with pytest.raises(ValueError, match=r"u_warm\[4\] = nan: every current must be finite"):
        solve(prob, bad)
    with pytest.raises(ValueError, match=r"u_warm\[0\] = 25.0 A: must lie within \+-current_limit = 20.0"):
        solve(prob, np.r_[25.0, np.zeros(9)])
    with pytest.raises(ValueError, match="max_iter = 0"):
        solve(prob, np.zeros(10), max_iter=0)
    with pytest.raises(ValueError, match=r"impact = 'hard'"):
        OracleProblem(model, _task(), "hard", 1.0, 0.1, 20.0)
    with pytest.raises(ValueError, match=r"contact.effective_mass_kg = 0.0: impact 'cfm' needs"):
        OracleProblem(model, _task(), "cfm", 1.0, 0.1, 20.0)
    with pytest.raises(ValueError, match=r"control_dt = -0.1"):
        OracleProblem(model, _task(), "none", 1.0, -0.1, 20.0)
    with pytest.raises(ValueError, match=r"contact window \(8, 12\)"):
        OracleProblem(model, _task(), "cfm", 1.0, 0.1, 20.0, contact=ContactLaw(0.02, 0.4),
                      contact_windows=[(8, 12, ContactLaw(0.02, 0.4))])
    with pytest.raises(ValueError, match=r"version = 2: must be 0 or 1"):
        OracleProblem(model, _task(), "none", 1.0, 0.1, 20.0, version=2)
    with pytest.raises(ValueError, match=r"u_prev = 21.0: must be a current \(A\) within \+-current_limit = 20.0"):
        OracleProblem(model, _task(), "none", 1.0, 0.1, 20.0, version=1, u_prev=21.0)
    with pytest.raises(NotImplementedError, match="axial_stiffening"):
        OracleModel(sc_gym.load_rig().replace(axial_stiffening=True))
    with pytest.raises(TypeError, match="Rig or a SliderCrankModel"):
        OracleModel("rig")


def test_oracle_is_physics_layer():
    """sc_gym.oracle.problem and sc_gym.oracle.model import no controller, no env module, no private name
    of another module; CasADi only inside functions (an optional extra)."""
    root = Path(sc_gym.__file__).parent
    allowed = {"__future__", "math", "os", "time", "dataclasses", "typing", "numpy", "scipy.linalg", "casadi",
               "sc_gym.physics.dynamics", "sc_gym.physics.params", "sc_gym.physics.impact", "sc_gym.physics.fused_rhs",
               "sc_gym.oracle.model"}
    for name in ("oracle/problem.py", "oracle/model.py"):
        tree = ast.parse((root / name).read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module or ""]
                assert not any(a.name.startswith("_") for a in node.names), (name, ast.dump(node))
            else:
                continue
            for m in mods:
                assert m in allowed, (name, m)
        top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
        top_mods = [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
        top_mods += [n.module for n in top if isinstance(n, ast.ImportFrom)]
        assert "casadi" not in top_mods, name
        assert len((root / name).read_text().splitlines()) <= 600


def test_ipopt_failure_is_a_clear_error():
    """An unsolved problem raises OracleError carrying IPOPT's return status."""
    from sc_gym.oracle.problem import OracleError

    prob = OracleProblem(OracleModel(sc_gym.load_rig()), _task(), "none", 1.0, 0.1, 20.0)
    with pytest.raises(OracleError, match="Maximum_Iterations_Exceeded") as info:
        solve(prob, np.full(10, 5.0), max_iter=1)
    assert info.value.status == "Maximum_Iterations_Exceeded"


def test_oracle_cost_reads_cache(tmp_path):
    """agents.oracle.oracle_cost: the cached cost of a cell of one reward version (default v1),
    None where nothing is cached; v0 and v1 are separate keys."""
    import json

    from agents.oracle import cache_path, oracle_cost

    assert oracle_cost("position", "cfm", seed=1_000_123, cache_dir=tmp_path) is None
    path = cache_path("position", "cfm", seed=1_000_123, cache_dir=tmp_path)
    assert path.name.startswith("position_cfm_seed1000123_lab_v1_")
    path.write_text(json.dumps({"cost": 2.5}))
    assert oracle_cost("position", "cfm", seed=1_000_123, cache_dir=tmp_path) == 2.5
    assert oracle_cost("position", "cfm", 1_000_123, version="v1", cache_dir=tmp_path) == 2.5
    assert oracle_cost("position", "cfm", 1_000_123, version="v0", cache_dir=tmp_path) is None
    v0 = cache_path("position", "cfm", seed=1_000_123, cache_dir=tmp_path, version="v0")
    assert v0.name == path.name.replace("_lab_v1_", "_lab_v0_")
    v0.write_text(json.dumps({"cost": 3.5}))
    assert oracle_cost("position", "cfm", 1_000_123, version="v0", cache_dir=tmp_path) == 3.5
    assert oracle_cost("position", "cfm", cache_dir=tmp_path) is None  # the nominal cell is another key
    with pytest.raises(ValueError, match=r"version = 'v2': must be one of \['v0', 'v1'\]"):
        oracle_cost("position", "cfm", version="v2", cache_dir=tmp_path)


@pytest.mark.parametrize("task", ["position", "speed"])
@pytest.mark.parametrize("version", [0, 1])
def test_objective_matches_env_return(task, version):
    """The NLP's cost terms of a current sequence equal the env's reward terms of the same currents
    (the env is the ground truth: its compiled step, here with 1/3000 tau sub-steps so that its
    trapezoid is converged; the problem with 1/600).  A later stage of the episode (from interval
    90 of 120, the env's state there, the previous current held before it) checks the reference's
    absolute time and v1's current rate across the cut."""
    import gymnasium as gym

    env = gym.make(sc_gym.ENV_ID_V1 if version else sc_gym.ENV_ID, task=task, impact="none", tau_end=12.0,
                   substep=1.0 / 3000.0, disable_env_checker=True)
    env.reset(seed=0)
    raw = env.unwrapped
    sp, start, k = raw.spec_, raw.plant_state, raw.plant_model.n_q
    u = np.clip(np.random.default_rng(5).normal(0.0, 1.0, sp.n_steps), -20, 20)  # A
    j0, env_terms = 90, {}
    for j, x in enumerate(u):
        if j == j0:
            y_cut = raw.state_vector[:2 * k + 2].copy()
        _, _, term, _, info = env.step(np.array([x / sp.current_limit]))
        assert not term
        for name, v in info["reward_terms"].items():
            env_terms[name] = env_terms.get(name, 0.0) - (v if j >= j0 else 0.0)
    otask = OracleTask(task, float(start.q[0]), float(start.dq[0]), sp.target, tuple(sp.tracker.coef.a), 0.3, sp.side)
    reward = dict(sp.config["reward"], **sp.config["reward_v1"])
    prob = OracleProblem(OracleModel(raw.plant_model), otask, "none", sp.tau_end, sp.control_dt, sp.current_limit,
                         substep=1.0 / 600.0, reward=reward, version=version, start_interval=j0,
                         y_start=np.r_[y_cut, 0.0], u_prev=float(u[j0 - 1]))
    terms = objective_terms(prob, u[j0:])
    assert list(terms) == [n for n in env_terms if n != "divergence"]  # the env's terms, in its order
    assert abs(prob.reference[-1] - prob.reference[0]) > 0.3  # the reference moves: its timing is checked
    for name, v in terms.items():
        assert env_terms[name] > 0
        assert v == pytest.approx(env_terms[name], rel=1e-12 if name.startswith("current") else 1e-7), name


def test_build_problem_v1_terms():
    """agents.oracle.build_problem: v1's problem carries the env's v1 terms and reward settings."""
    from agents.oracle import build_problem
    from sc_gym.env.single import env_config

    cfg = env_config()
    for task, names in (("position", ["tracking", "vibration", "current", "current_rate"]),
                        ("speed", ["tracking", "vibration", "current", "current_rate", "speed"])):
        prob = build_problem(task, "none", None, [], version="v1")
        assert prob.version == 1 and list(prob.terms) == names
        assert {n: prob.reward[n] for n in cfg["reward_v1"]} == cfg["reward_v1"]
        assert list(build_problem(task, "none", None, [], version="v0").terms) == names[:3]


def test_keep_apart_constraint():
    """keep_apart: B stays behind P at every grid point (a contact-free stage), here against a
    warm start that drives B into P."""
    model = OracleModel(sc_gym.load_rig())
    k = model.n_q
    y0 = model.initial_state(1.5 * math.pi, 0.3, 0.305)
    task = OracleTask("position", 1.5 * math.pi, 0.3, 2 * math.pi, POSITION_A, 0.305, 1)
    prob = OracleProblem(model, task, "none", 1.0, 0.1, 20.0, start_interval=0, y_start=y0, keep_apart=True)
    free = simulate_open_loop(prob, np.full(10, 5.0))
    xB = np.array([model.x_B(t) for t in free[:, 0]])
    assert np.max(xB - free[:, 2 * k]) > 0  # unconstrained, B would pass P
    sol = solve(prob, np.full(10, 5.0), max_iter=200)
    xB = np.array([model.x_B(t) for t in sol.y[1:, 0]])
    assert np.all(xB - sol.y[1:, 2 * k] <= 1e-9)
