"""The nonlinear RTI-MPC (baselines/mpc.py, docs/controllers.md#mpc) against independent solutions:
the Gauss-Newton iteration run to convergence against IPOPT on the same short-horizon problem (built
here from the oracle model's own RK4 interval functions), the terminal cost against the summed
closed-loop cost of the linearized plant, the hard current bound, the clear error without CasADi, and a
short closed-loop episode in the env."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from scipy.linalg import expm

ca = pytest.importorskip("casadi")

import baselines  # noqa: E402
import sc_gym  # noqa: E402
from baselines.lqr import plant_linearization  # noqa: E402
from sc_gym.env.wrappers import ResidualWrapper  # noqa: E402
from sc_gym.physics.params import ConfigError  # noqa: E402
from sc_gym.simulation.controller import PlantState  # noqa: E402

SHORT = dict(n_fine=3, fine_dt=0.1, n_coarse=2, coarse_dt=0.5, fine_substep=0.05, substep=0.25)


@pytest.fixture(scope="module")
def model():
    return sc_gym.SliderCrankModel(sc_gym.load_rig())


def _reward():
    from sc_gym.physics.params import config_dir, read_yaml

    data = read_yaml(config_dir() / "env.yaml", "env settings")
    return {**data["reward"], **data["reward_v1"]}


def _ipopt_first_current(ctrl, xc, plant, u_prev):
    """The short-horizon OCP of the MPC's docstring, built independently (the oracle model's own
    one-sub-step RK4 Function, the reference by the matrix exponential from xc, trapezoid weights on
    the sub-step ends) and solved by IPOPT; the terminal cost's (C, x_ref) are the controller's."""
    om = ctrl.oracle_model
    rw = _reward()
    k, L = om.n_q, ctrl.limit
    dts = [SHORT["fine_dt"]] * SHORT["n_fine"] + [SHORT["coarse_dt"]] * SHORT["n_coarse"]
    hmax = [SHORT["fine_substep"]] * SHORT["n_fine"] + [SHORT["substep"]] * SHORT["n_coarse"]
    nsub = [int(math.ceil(d / h - 1e-9)) for d, h in zip(dts, hmax)]
    a = ctrl.reference.a
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [-a[0], -a[1], -a[2], a[0] * ctrl.target], [0, 0, 0, 0]])
    xa = np.r_[xc, 1.0]
    step = om.interval(1)
    p = ca.DM([0.0, 0.0, 1e-4, 2e-6, 1.0, 0.0])  # no contact force (m* = 0)
    y = ca.DM(np.r_[plant.q, plant.dq, plant.x_P, plant.v_P, 0.0])
    N = len(dts)
    U = ca.MX.sym("U", N)
    y = ca.MX(y)
    hs, ends = [], []
    t = 0.0
    f = 0
    for j in range(N):
        h = dts[j] / nsub[j]
        for _ in range(nsub[j]):
            y = step(y, U[j], p, h)
            t += h
            hs.append(h)
            ends.append((y, t))
    w = 0.5 * np.array(hs) + 0.5 * np.r_[hs[1:], 0.0]
    for (yi, ti), wi in zip(ends, w):
        r = (expm(A * ti) @ xa)[0]
        f = f + wi * (rw["w_e"] * ((yi[0] - r) / rw["e_scale"]) ** 2 + rw["w_G"] * ca.sumsqr(yi[1:k]) / rw["G_scale"] ** 2)
    prev = ca.vertcat(u_prev, U[:-1])
    f = f + rw["w_u"] * ca.dot(ca.DM(dts), (U / L) ** 2) + rw["w_du"] * ca.sumsqr((U - prev) / L)
    x_end = expm(A * t) @ xa
    C, g_star = ctrl.terminal_factor(x_end[0])
    x_ref = np.r_[x_end[0], g_star, x_end[1], np.zeros(k - 1), 0.0]
    xN = ca.vertcat(y[:2 * k], U[-1])
    f = f + ca.sumsqr(ca.mtimes(ca.DM(C), xN - x_ref))
    solver = ca.nlpsol("ref", "ipopt", {"x": U, "f": f},
                       {"ipopt.tol": 1e-12, "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False})
    sol = solver(x0=np.zeros(N), lbx=-L, ubx=L)
    assert solver.stats()["return_status"] == "Solve_Succeeded"
    return np.asarray(sol["x"]).ravel()


@pytest.mark.parametrize("theta, expect_bound", [(4.02, False), (3.3, True)])
def test_converged_iteration_equals_ipopt(model, theta, expect_bound):
    """Gauss-Newton steps to convergence solve the same OCP as IPOPT: every current of the plan
    agrees to 1e-6 A (IPOPT, an interior-point method, stays ~2e-7 A inside an active bound); in the second case the state lags the reference by 0.7 rad and the 20 A
    bound is active (the bounded least-squares branch)."""
    ctrl = baselines.make("mpc", model, predict_contact=False, **SHORT)
    plant = PlantState(0.0, np.array([theta, 2e-4, -3e-5]), np.array([0.3, 1e-3, 2e-4]), 0.3, 0.0)
    xc = np.array([4.0, 0.25, 0.01])
    ctrl.initial_state(plant)
    ctrl.derivative(0.0, xc, plant, 0.5)  # the current applied at the previous step: 0.5 A
    U = ctrl.plan(xc, plant, iterations=150, U=np.zeros(len(ctrl.dts)))
    U_ref = _ipopt_first_current(ctrl, xc, plant, 0.5)
    np.testing.assert_allclose(U, U_ref, rtol=0, atol=1e-6)
    assert np.all(np.abs(U) <= ctrl.limit)
    assert bool(np.max(np.abs(U)) == ctrl.limit) is expect_bound
    # one more step from the converged plan changes nothing: a fixed point of the iteration
    np.testing.assert_allclose(ctrl.plan(xc, plant, iterations=1, U=U), U, rtol=0, atol=1e-9)


def test_terminal_cost_is_the_closed_loop_cost_to_go(model):
    """x' P x of the terminal cost equals the summed v1 stage cost of the linearized plant (design
    damping included) under the gain that P implies, and a perturbed gain costs more."""
    ctrl = baselines.make("mpc", model, predict_contact=False, **SHORT)
    rw, L, dt, k = _reward(), ctrl.limit, ctrl.fine_dt, ctrl._k
    theta = 2 * math.pi  # a node of the table: no interpolation
    C, _ = ctrl.terminal_factor(theta)
    P = C.T @ C
    A, B, _ = plant_linearization(model, theta)
    A, B = A[:2 * k, :2 * k].copy(), B[:2 * k]
    wi = model.rig.modal_frequencies / model.omega_ref
    A[k + 1:, k + 1:] += -2.0 * 0.01 * np.diag(wi)
    M = np.zeros((2 * k + 1, 2 * k + 1))
    M[:2 * k, :2 * k], M[:2 * k, 2 * k] = A, B
    E = expm(M * dt)
    Ad, Bd = E[:2 * k, :2 * k], E[:2 * k, 2 * k]
    q = np.r_[rw["w_e"] / rw["e_scale"] ** 2, np.full(k - 1, rw["w_G"] / rw["G_scale"] ** 2), np.zeros(k)]

    def stage(x, u):
        return dt * float(q @ x[:2 * k] ** 2) + rw["w_u"] * dt * (u / L) ** 2 + rw["w_du"] * ((u - x[-1]) / L) ** 2

    def nxt(x, u):
        return np.r_[Ad @ x[:2 * k] + Bd * u, u]

    As = np.zeros((2 * k + 1, 2 * k + 1))
    As[:2 * k, :2 * k] = Ad
    Bs = np.r_[Bd, 1.0]
    Rs = (rw["w_u"] * dt + rw["w_du"]) / L**2
    Ns = np.zeros(2 * k + 1)
    Ns[-1] = -rw["w_du"] / L**2
    K = (Bs @ P @ As + Ns) / (Rs + Bs @ P @ Bs)

    def cost(K, x):
        total = 0.0
        for _ in range(20000):
            u = -float(K @ x)
            total += stage(x, u)
            x = nxt(x, u)
        return total

    x0 = np.r_[0.02, 1e-4, -2e-5, 0.05, 1e-3, 0.0, 0.3]
    assert cost(K, x0) == pytest.approx(float(x0 @ P @ x0), rel=1e-6)
    rng = np.random.default_rng(0)
    for _ in range(3):
        assert cost(K * (1 + 0.05 * rng.standard_normal(K.shape)), x0) > float(x0 @ P @ x0)


def _episode(base, steps, task="position", impact="cfm", limit=None):
    env = ResidualWrapper(gym.make("SliderCrankImpact-v1", task=task, impact=impact, scenario="lab",
                                   disable_env_checker=True), base=base)
    env.reset(seed=0)
    cost, us = 0.0, []
    for _ in range(steps):
        _, r, term, trunc, info = env.step(np.zeros(1))
        cost -= r
        us.append(info["base_current"])
        assert not term
    return cost, np.array(us)


def test_closed_loop_beats_vsc_stabilizer_and_keeps_the_bound(model):
    """100 steps (10 tau, through the first acceleration) on the nominal lab plant with the CFM
    impact: the MPC's cost is below vsc_stabilizer's over the same steps, and the bound holds."""
    ctrl = baselines.make("mpc", model)
    c_mpc, u_mpc = _episode(ctrl, 100)
    c_vsc, _ = _episode("vsc_stabilizer", 100)
    assert c_mpc < c_vsc
    assert np.max(np.abs(u_mpc)) <= 20.0
    assert ctrl.failed_steps == 0 and len(ctrl.solve_times) == 100


def test_speed_mpc_runs_and_beats_vsc_speed(model):
    """mpc_speed over 200 steps (speed task, no impact, contact prediction off) costs less than
    vsc_speed and pid_speed over the same steps (over the first 100 it pays more: it spends early on
    damping the rod); its reference states integrate (46) and the angle."""
    ctrl = baselines.make("mpc_speed", model, predict_contact=False)
    xc = np.array([0.1, 0.05, 0.01])
    d = ctrl.derivative(0.0, xc, None, 0.0)
    a = ctrl.reference.a
    np.testing.assert_allclose(d, [0.05, 0.01, -a[1] * 0.01 - a[0] * (0.05 - ctrl.target)])
    c_mpc, _ = _episode(ctrl, 200, task="speed", impact="none")
    assert c_mpc < _episode("vsc_speed", 200, task="speed", impact="none")[0]
    assert c_mpc < _episode("pid_speed", 200, task="speed", impact="none")[0]


def test_never_reads_the_oracle_cache(model, monkeypatch, tmp_path):
    """The same currents with results/oracle swapped for an empty folder, and no file under
    results/oracle is opened."""
    import builtins

    import agents.oracle.cache as cache

    ref_cost, ref_u = _episode(baselines.make("mpc", model), 30)
    monkeypatch.setattr(cache, "CACHE_DIR", tmp_path)
    real_open = builtins.open

    def guarded(file, *args, **kwargs):
        assert "results/oracle" not in str(file)
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", guarded)
    cost, u = _episode(baselines.make("mpc", model), 30)
    assert cost == ref_cost
    np.testing.assert_array_equal(u, ref_u)


def test_without_casadi_a_clear_error(model, monkeypatch):
    """With casadi not importable, making the MPC is a ConfigError naming the extra."""
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(ConfigError, match=r"pip install 'sc-gym\[oracle\]'"):
        baselines.make("mpc", model)
    with pytest.raises(ConfigError, match=r"pip install 'sc-gym\[oracle\]'"):
        baselines.make("mpc_speed", model)


def test_import_baselines_is_casadi_free():
    out = subprocess.run([sys.executable, "-c", "import sys, baselines; print('casadi' in sys.modules)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("gain, value, allowed", [
    ("n_fine", 0, "whole number >= 1"), ("n_coarse", 2.5, "whole number >= 0"), ("fine_dt", -0.1, "> 0"),
    ("contact_resolution", float("nan"), "finite"), ("design_damping", 1.0, r"\[0, 1\)"),
    ("predict_contact", "yes", "True, False or 'auto'"), ("sqp_iterations", True, "finite real number"),
    ("sqp_iterations", 0, "whole number >= 1"), ("substep", 0.0, "> 0")])
def test_bad_gains(model, gain, value, allowed):
    with pytest.raises(ConfigError, match=rf"{gain} = .*{allowed}"):
        baselines.make("mpc", model, **{gain: value})


def test_no_compiled_law(model):
    """The MPC runs on the env's Python path: it has no compiled law."""
    assert baselines.compiled_law(baselines.make("mpc", model, **SHORT)) is None


@pytest.mark.parametrize("impact, absent", [("cfm", False), ("none", True)])
def test_P_dropped_only_where_the_plant_ignores_it(model, impact, absent):
    """Through the first contact (tau 11.8 on the position task): with the CFM impact the real contact
    never gets deep enough to drop P from the prediction; with impact "none" B runs through P's
    position and the MPC drops P for the rest of the episode."""
    ctrl = baselines.make("mpc", model)
    _episode(ctrl, 150, impact=impact)
    assert ctrl._p_absent is absent


@pytest.mark.parametrize("impact, predicted", [("none", False), ("cfm", True), ("gmb", True)])
def test_predict_contact_auto_follows_the_env_impact(impact, predicted):
    """``predict_contact: auto`` (the default): the residual base of an env predicts the contact
    unless the env has no impact, whatever its scenario file says (the lab scenario's is cfm)."""
    env = ResidualWrapper(gym.make("SliderCrankImpact-v1", task="speed", impact=impact, disable_env_checker=True),
                          base="mpc_speed")
    assert env.unwrapped.scenario.impact == "cfm"
    assert env.base.predict_contact is predicted
