"""Compiled control laws (baselines.compiled): law_current / law_derivative return what the
Python controller objects return, for every controller that can be a residual base."""

import math

import numpy as np
import pytest
from numba import njit, prange

import baselines
import sc_gym
from sc_gym.physics.terms import KernelModel
from baselines.compiled import (LAW_LQR, LAW_NONE, LAW_PI_SPEED, LAW_PID, LAW_VSC, PID_LIMIT, CompiledLaw,
                                compiled_law, law_current, law_derivative, lqr_cell, lqr_gain_entry)

TOL = dict(rtol=1e-12, atol=1e-12)
CODES = {
    "vsc": LAW_VSC,
    "vsc_stabilizer": LAW_VSC,
    "stabilizer_from_start": LAW_VSC,
    "vsc_rigid": LAW_VSC,
    "lqr": LAW_LQR,
    "pid": LAW_PID,
    "vsc_speed": LAW_VSC,
    "vsc_speed_rigid": LAW_VSC,
    "pid_speed": LAW_PI_SPEED,
    "lqr_speed": LAW_LQR,
}
N_SHARED = {"pid_speed": 2}


@pytest.fixture(scope="module")
def model():
    return sc_gym.SliderCrankModel(sc_gym.load_rig())


def _random_states(rng, ctrl, n_q, count=200):
    """(tau, xc, q, dq, u_applied) samples: theta in [0, 4 pi] and negative, g ~ 1e-3 m,
    dq ~ 0.2, tau across the stabilizer switch, u_applied across and exactly at the 20 A limit."""
    limit = ctrl.current_limit
    out = []
    for i in range(count):
        theta = rng.uniform(0.0, 4.0 * math.pi) if i % 4 else -rng.uniform(0.0, 4.0 * math.pi)
        q = np.concatenate([[theta], rng.normal(0.0, 1e-3, n_q - 1)])
        dq = rng.normal(0.0, 0.2, n_q)
        xc = rng.normal(0.0, 0.5, ctrl.n_states)
        if ctrl.task == "position":
            xc[0] += theta  # theta_rm near theta: realistic, and e of both signs
        tau = rng.uniform(0.0, 100.0)
        u = (limit, -limit, rng.uniform(-25.0, 25.0))[i % 3]
        out.append((tau, xc, q, dq, u))
    return out


def _check_law(ctrl, n_q, seed, windup=True):
    law = compiled_law(ctrl)
    assert isinstance(law, CompiledLaw)
    assert law.code == CODES[ctrl.name]
    assert law.n_states == ctrl.n_states
    assert law.n_shared == N_SHARED.get(ctrl.name, 3)
    assert law.target == ctrl.target
    np.testing.assert_array_equal(law.reference_a, ctrl.reference.a)
    assert law.vec.ndim == 1 and law.vec.shape[0] >= 1 and law.vec.dtype == np.float64
    assert law.table.ndim == 2 and law.table.flags["C_CONTIGUOUS"] and law.table.dtype == np.float64
    assert math.isfinite(law.cp[0]) and law.cp.dtype == np.float64
    rng = np.random.default_rng(seed)
    frozen = integrating = 0
    for i, (tau, xc, q, dq, u) in enumerate(_random_states(rng, ctrl, n_q)):
        u_prev = rng.uniform(-20.0, 20.0)  # the previous step's applied current (read by lqr_reward, lqr_speed)
        # P just ahead of B half the time (lqr_speed's impact feed-forward fires when B reaches it within a step)
        x_B = sc_gym.physics.terms.kinematics(q[0], 0.0, ctrl.model.kernel_args.prm)[3]
        x_P = x_B + rng.uniform(0.0, 0.02) if i % 2 else rng.uniform(0.1, 0.4)
        v_P = rng.normal(0.0, 0.01)
        plant = sc_gym.PlantState(tau, q, dq, x_P, v_P, u_prev)
        want_u = ctrl.current(tau, xc, plant)
        got_u = law_current(law.code, tau, xc, q, dq, u_prev, x_P, v_P, law.cp, law.vec, law.table, law.model_args,
                            law.aux_args)
        np.testing.assert_allclose(got_u, want_u, **TOL)
        want_d = ctrl.derivative(tau, xc, plant, u)
        got_d = np.full(law.n_states, np.nan)
        law_derivative(law.code, tau, xc, q, dq, u, law.cp, law.vec, law.table, got_d)
        np.testing.assert_allclose(got_d, want_d, **TOL)
        if abs(u) == ctrl.current_limit:  # the integrator is the last state of every law
            frozen += want_d[-1] == 0.0
            integrating += want_d[-1] != 0.0
    if windup:  # the last state is an integral with anti-windup
        assert frozen > 0 and integrating > 0  # both anti-windup branches were taken


@pytest.mark.parametrize("name", list(CODES))
def test_compiled_law_matches_python(model, name):
    ctrl = baselines.make(name, model)
    assert ctrl.current_limit == 20.0
    _check_law(ctrl, model.n_q, seed=sorted(CODES).index(name), windup=name != "lqr_speed")  # lqr_speed: no integrator


@pytest.mark.parametrize("name, weights", [("lqr", "reward"), ("lqr_speed", "bryson"), ("lqr_speed", "reward")])
@pytest.mark.parametrize("schedule", [True, False])
def test_compiled_lqr_variants_match_python(model, name, weights, schedule):
    """Both weightings of both LQRs, scheduled or not: the compiled law is the Python law (the
    reward weighting reads the previous step's current, ``u_prev``)."""
    ctrl = baselines.make(name, model, weights=weights, schedule=schedule)
    assert ctrl.rate == (weights == "reward")
    _check_law(ctrl, model.n_q, seed=7, windup=name == "lqr")
    if ctrl.rate:  # the current depends on u_prev, with the gain of the design's last column
        xc = ctrl.initial_state(sc_gym.PlantState(0.0, np.array([3.0, 1e-3, 0.0]), np.array([0.1, 0, 0]), 0, 0))
        q, dq = np.array([3.0, 1e-3, 0.0]), np.array([0.1, 0.0, 0.0])
        u = [ctrl.current(0.0, xc, sc_gym.PlantState(0.0, q, dq, 0.0, 0.0, up)) for up in (0.0, 1.0)]
        assert u[1] - u[0] == pytest.approx(-ctrl.gain(3.0)[-1], rel=1e-9)


@pytest.mark.parametrize("name", ["vsc_stabilizer", "lqr"])
def test_compiled_law_four_modes(name):
    m4 = sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"n_modes": 4}))
    ctrl = baselines.make(name, m4)
    law = compiled_law(ctrl)
    assert law.vec.shape[0] == (3 * 4 + 3 if name == "vsc_stabilizer" else 4)
    _check_law(ctrl, m4.n_q, seed=99)


def test_stabilizer_switch_crossed(model):
    """The stabilizer term is on exactly for tau >= tau_t, in both forms."""
    ctrl = baselines.make("vsc_stabilizer", model)
    law = compiled_law(ctrl)
    q = np.array([6.0, 1e-3, -5e-4])
    dq = np.array([0.1, 0.01, -0.02])
    xc = np.array([6.1, 0.05, 0.0, 0.2])
    t = ctrl.tau_switch
    before = [ctrl.current(tau, xc, sc_gym.PlantState(tau, q, dq, 0.0, 0.0)) for tau in (np.nextafter(t, 0), t)]
    got = [law.current(tau, xc, q, dq) for tau in (np.nextafter(t, 0), t)]
    assert got == before and got[0] != got[1]


def test_lqr_gain_interpolation_exact(model):
    """The compiled K(theta) is bitwise LQR.gain, for negative angles, multiples of the grid
    spacing and just below 0 (Python's mod gives 2 pi there)."""
    ctrl = baselines.make("lqr", model)
    law = compiled_law(ctrl)
    dth = 2.0 * math.pi / len(ctrl._grid)
    angles = [0.0, -0.0, -1e-20, 2.0 * math.pi, -2.0 * math.pi, 3 * dth, -3 * dth, 7.5, -7.5, 1e3, -1e3,
              np.nextafter(2.0 * math.pi, 0.0), 4.0 * math.pi + 1e-9]
    for th in angles:
        i, f = lqr_cell(th, law.cp)
        got = [lqr_gain_entry(law.table, i, f, j, True) for j in range(law.table.shape[1])]
        assert np.array_equal(got, ctrl.gain(th)), th


def test_lqr_unscheduled(model):
    ctrl = baselines.make("lqr", model, schedule=False)
    law = compiled_law(ctrl)
    assert law.table.shape == (1, 2 * model.n_q + 1)
    _check_law(ctrl, model.n_q, seed=5)


def test_no_limit_is_inf(model):
    """A controller made without a limit stores +inf and never freezes its integrator."""
    gains = baselines.default_gains("pid")
    reference = dict(kappa=1.0, form="printed", **{k: gains.pop(k) for k in ("zeta_r", "omega_nr", "lambda_r")})
    ctrl = baselines.PID("pid", model, 2.0 * math.pi, reference=reference, current_limit=None, **gains)
    assert ctrl.current_limit is None
    law = compiled_law(ctrl)
    assert math.isinf(law.cp[PID_LIMIT])
    q, dq, xc = np.array([1.0, 0.0, 0.0]), np.zeros(3), np.array([2.0, 0.0, 0.0, 0.0])
    d = law.derivative(0.0, xc, q, dq, 1e6)
    assert d[3] == ctrl.derivative(0.0, xc, sc_gym.PlantState(0.0, q, dq, 0.0, 0.0), 1e6)[3] == 1.0


def test_no_compiled_form(model):
    assert compiled_law(baselines.make("vsc_shaped", model)) is None
    assert compiled_law(lambda tau, plant: 0.0) is None

    class User:
        n_states = 0

        def current(self, tau, xc, plant):
            return 0.0

    assert compiled_law(User()) is None


def test_law_none():
    z = np.zeros(1)
    out = np.full(1, 7.0)
    km = KernelModel(z, z, z, z, z)
    assert law_current(LAW_NONE, 0.0, z, z, z, 0.0, 0.0, 0.0, z, z, np.zeros((1, 1)), km, km) == 0.0
    law_derivative(LAW_NONE, 0.0, z, z, z, 0.0, z, z, np.zeros((1, 1)), out)
    assert out[0] == 7.0


@njit(parallel=True, cache=True)
def _batch(codes, xcs, qs, dqs, us, cp, vec, table, mkm, akm):
    n = codes.shape[0]
    cur = np.empty(n)
    der = np.zeros((n, xcs.shape[1]))
    for i in prange(n):
        cur[i] = law_current(codes[i], 50.0, xcs[i], qs[i], dqs[i], 1.5, 0.3, 0.0, cp, vec, table, mkm, akm)
        law_derivative(codes[i], 50.0, xcs[i], qs[i], dqs[i], us[i], cp, vec, table, der[i])
    return cur, der


@pytest.mark.parametrize("name", ["vsc_stabilizer", "lqr"])
def test_callable_in_prange(model, name):
    """The laws run inside a numba prange loop (how the env core calls them)."""
    ctrl = baselines.make(name, model)
    law = compiled_law(ctrl)
    rng = np.random.default_rng(3)
    n = 16
    qs = np.column_stack([rng.uniform(0, 7, n), rng.normal(0, 1e-3, (n, 2))])
    dqs = rng.normal(0, 0.2, (n, 3))
    xcs = rng.normal(0, 0.5, (n, 4)) + np.column_stack([qs[:, 0], np.zeros((n, 3))])
    us = rng.uniform(-25, 25, n)
    cur, der = _batch(np.full(n, law.code), xcs, qs, dqs, us, law.cp, law.vec, law.table, law.model_args,
                      law.aux_args)
    for i in range(n):
        p = sc_gym.PlantState(50.0, qs[i], dqs[i], 0.3, 0.0, 1.5)
        np.testing.assert_allclose(cur[i], ctrl.current(50.0, xcs[i], p), **TOL)
        np.testing.assert_allclose(der[i], ctrl.derivative(50.0, xcs[i], p, us[i]), **TOL)


def test_impact_pulse_is_the_rigid_gmb_exchange(model):
    """lqr_speed's impact feed-forward: zero unless B reaches P within the step; then the current
    that gives back the crank speed a GMB exchange of the rigid mechanism takes, from Mhat and Qhat
    (independently of the compiled input gain)."""
    from baselines.vsc_kernels import impact_pulse
    from sc_gym.physics.terms import kinematics

    ctrl = baselines.make("lqr_speed", model)
    side, r, m_P, dt = ctrl.impact
    w = model.omega_ref
    km = model.kernel_args
    q, dq = np.array([1.2, 2e-4, -1e-4]), np.array([0.1, 0.003, 0.0])
    _, _, _, x_B, dx_B = kinematics(q[0], w * dq[0], km.prm)
    v_B = dx_B * dq[0]  # m/tau
    closing = side * v_B
    assert closing > 0  # B moves towards P's side here
    far = impact_pulse(q, dq, x_B + side * 2 * closing * dt, 0.0, side, r, m_P, dt, w, km)
    behind = impact_pulse(q, dq, x_B - side * 1e-3, 0.0, side, r, m_P, dt, w, km)
    assert far == 0.0 and behind == 0.0
    x_P = x_B + side * 0.5 * closing * dt  # reached in half a step
    got = impact_pulse(q, dq, x_P, 0.0, side, r, m_P, dt, w, km)
    Mi = np.linalg.inv(model.M_hat(q))
    m_e = 1.0 / (Mi[0, 0] * dx_B**2)
    dth = -(1 + r) * m_P / (m_e + m_P) * v_B / dx_B  # rad/tau
    b = (Mi @ model.Q_hat())[0] / w**2
    assert got == pytest.approx(-dth / (b * dt), rel=1e-9) and got * dq[0] > 0  # it pushes the crank on
    plant = sc_gym.PlantState(10.0, q, dq, x_P, 0.0, 0.0)
    xc = np.array([0.1, 0.0, 0.0])
    off = baselines.make("lqr_speed", model, impact_feedforward=False)
    assert ctrl.current(10.0, xc, plant) - off.current(10.0, xc, plant) == pytest.approx(got, rel=1e-12)
