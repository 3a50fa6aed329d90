"""Classical controllers (issue 3): the paper's VSC and stabilizer and the further baselines,
checked against independent ground truth (closed forms, SciPy, the rig's own frequencies)."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy import signal
from scipy.integrate import solve_ivp

import baselines
import sc_gym
from baselines.shaping import convolve, reference_step_state, shaped_reference_start, shaped_step, zv, zvd
from sc_gym import ConfigError
from sc_gym.env.tracking import TrackingReference

TWO_PI = 2.0 * math.pi
PAPER = dict(zeta=0.707, omega_n=3.0, k=3.0, eps=0.5)


@pytest.fixture(scope="module")
def model():
    return sc_gym.SliderCrankModel(sc_gym.load_rig())


def _match(got, want):
    """Largest distance between two multisets of complex numbers (greedy nearest matching)."""
    got = list(np.asarray(got, complex))
    worst = 0.0
    for w in np.asarray(want, complex):
        j = int(np.argmin([abs(g - w) for g in got]))
        worst = max(worst, abs(got[j] - w))
        got.pop(j)
    return worst


def _vsc_pair(zeta, wn):
    return [complex(-zeta * wn, wn * math.sqrt(1 - zeta**2)), complex(-zeta * wn, -wn * math.sqrt(1 - zeta**2))]


# ----------------------------------------------------------------------------------------
# linearized model (38) and the stabilizer gain
# ----------------------------------------------------------------------------------------
def test_eig_Mbar_paper(model):
    Mb, Qb = baselines.linearized_model(model, TWO_PI, **PAPER)
    assert Mb.shape == (7, 7) and Qb.shape == (7,)
    # independent: -k/eps, the VSC's error dynamics and the rod's pinned-pinned modes from EI, rhoA, l
    rig = model.rig
    w_i = [(i * math.pi / rig.rod_length) ** 2 * math.sqrt(rig.EI / rig.rho_A) / model.omega_ref for i in (1, 2)]
    want = [-6.0] + _vsc_pair(0.707, 3.0) + [1j * w_i[0], -1j * w_i[0], 1j * w_i[1], -1j * w_i[1]]
    assert _match(np.linalg.eigvals(Mb), want) <= 1e-6
    # the paper's printed values, as printed (rounded to 3 decimals)
    printed = [-6, -2.121 + 2.121j, -2.121 - 2.121j, 1j, -1j, 4j, -4j]
    assert _match(np.linalg.eigvals(Mb), printed) <= 1e-3


def test_zero_dynamics_other_rig():
    """n_modes = 3 and a stiffer, heavier rod: the flexible block's eigenvalues are the rig's
    pinned-pinned frequencies in tau units (omega_ref = the rig's omega_1)."""
    rig = sc_gym.load_rig(overrides={"n_modes": 3, "rod_thickness": 0.0008, "slider_mass": 0.05})
    m = sc_gym.SliderCrankModel(rig)
    Mb, Qb = baselines.linearized_model(m, 0.3, zeta=0.8, omega_n=2.0, k=2.0, eps=0.4)
    w = rig.modal_frequencies / m.omega_ref
    want = [-5.0] + _vsc_pair(0.8, 2.0) + [s * 1j * x for x in w for s in (1, -1)]
    assert Mb.shape == (9, 9)
    assert _match(np.linalg.eigvals(Mb), want) <= 1e-6


def test_stabilizer_gain_paper_and_random_poles(model):
    Mb, Qb = baselines.linearized_model(model, TWO_PI, **PAPER)
    paper = [-6, -2.121 + 2.121j, -2.121 - 2.121j, -1 + 1j, -1 - 1j, -1 + 4j, -1 - 4j]
    L = baselines.stabilizer_gain(Mb, Qb, paper)
    assert L.shape == (7,)
    assert _match(np.linalg.eigvals(Mb - np.outer(Qb, L)), paper) <= 1e-6
    rng = np.random.default_rng(3)
    done = 0
    while done < 20:
        n_pairs = int(rng.integers(0, 4))
        poles = []
        for _ in range(n_pairs):
            re, im = -rng.uniform(0.3, 4.0), rng.uniform(0.3, 4.5)
            poles += [complex(re, im), complex(re, -im)]
        poles += list(-rng.uniform(0.3, 6.0, 7 - 2 * n_pairs))
        gaps = [abs(a - b) for i, a in enumerate(poles) for b in poles[i + 1 :]]
        if min(gaps) < 0.5:  # distinct: well separated (near-coincident poles are ill-conditioned)
            continue
        L = baselines.stabilizer_gain(Mb, Qb, poles)
        assert _match(np.linalg.eigvals(Mb - np.outer(Qb, L)), poles) <= 1e-6
        done += 1


def test_stabilizer_gain_bad_poles(model):
    Mb, Qb = baselines.linearized_model(model, TWO_PI, **PAPER)
    with pytest.raises(ConfigError, match="repeated"):
        baselines.stabilizer_gain(Mb, Qb, [-1, -1, -2, -3, -4, -5, -6])
    with pytest.raises(ConfigError, match="left half plane"):
        baselines.stabilizer_gain(Mb, Qb, [0.5, -1, -2, -3, -4, -5, -6])
    with pytest.raises(ConfigError, match="7 poles"):
        baselines.stabilizer_gain(Mb, Qb, [-1, -2, -3])
    with pytest.raises(ConfigError, match="conjugate"):
        baselines.stabilizer_gain(Mb, Qb, [-1 + 1j, -1 + 2j, -2, -3, -4, -5, -6])
    with pytest.raises(ConfigError, match="left half plane"):
        baselines.make("vsc_stabilizer", model, poles=["-6", "-2+2j", "-2-2j", "1j", "-1j", "-1+4j", "-1-4j"])


def test_uncontrollable_theta_star_is_a_clear_error(model):
    # at theta = pi/2 the second mode does not couple to the crank (Mhat_{theta, g2} = 0)
    sc = sc_gym.load_scenario("lab").replace(theta_star=math.pi / 2)
    with pytest.raises(ConfigError, match="not controllable"):
        baselines.make("vsc_stabilizer", model, scenario=sc)
    with pytest.raises(ConfigError, match="not stabilizable"):
        baselines.make("lqr", model, scenario=sc, schedule=False, design_damping=0.0)


def test_linearized_model_predicts_the_closed_loop(model):
    """Small rod deflection at theta = theta*: the nonlinear plant under VSC(+stabilizer) follows
    expm((M_bar - Q_bar L) tau) X(0) of the linearized model."""
    sc = sc_gym.load_scenario("fig8").replace(theta0=TWO_PI, impact="none")
    g0 = np.array([2e-6, -1e-6])
    for name in ("vsc", "stabilizer_from_start"):
        ctrl = baselines.make(name, model, scenario=sc)
        tr = sc_gym.simulation.simulate(model, scenario=sc, controller=ctrl, q0=[TWO_PI, *g0], tau_end=6.0, dt=0.05,
                             integrator="reference")
        Mb, Qb = baselines.linearized_model(model, TWO_PI, **PAPER)
        A = Mb - np.outer(Qb, ctrl.L) if name != "vsc" else Mb
        X0 = np.array([0.0, 0.0, *g0, 0.0, 0.0, 0.0])
        s = ctrl.sliding_history(tr)["s"]
        X = np.column_stack([tr.q[:, 0] - TWO_PI, s, tr.q[:, 1:], tr.dq[:, 1:], tr.xc[:, 3]])
        pred = np.array([sla.expm(A * t) @ X0 for t in tr.tau])
        scale = np.abs(pred).max(axis=0) + 1e-30
        assert np.max(np.abs(X[:, 2:4] - pred[:, 2:4]) / scale[2:4]) < 1e-3, name
        # the crank states are driven only through the rod coupling: compare on the g scale
        assert np.max(np.abs(X[:, [0, 1, 6]] - pred[:, [0, 1, 6]])) < 1e-3 * max(scale[[0, 1, 6]].max(), 1e-12), name


# ----------------------------------------------------------------------------------------
# reference models (46), (47)
# ----------------------------------------------------------------------------------------
def test_reference_model_coefficients_and_forms():
    zr, wr, lr = 0.707, 2.828, 2.0
    for kappa in (1.0, 0.1):
        c = baselines.reference_coefficients("position", kappa, "factored")
        want = [-lr * kappa] + [kappa * p for p in _vsc_pair(zr, wr)]
        assert _match(c.poles(), want) <= 1e-9
        p = baselines.reference_coefficients("position", kappa, "printed")
        # printed: s^3 + (2 zr wr + lr) s^2 + 2 (zr wr lr + wr^2) s + wr^2 lr, all times kappa^i
        want_poly = [1, kappa * (2 * zr * wr + lr), kappa**2 * 2 * (zr * wr * lr + wr**2), kappa**3 * wr**2 * lr]
        assert np.allclose(p.denominator(), want_poly, rtol=1e-12)
        slow = p.poles()[np.argmin(np.abs(p.poles()))]
        assert abs(slow.imag) < 1e-12 and slow.real == pytest.approx(-0.81 * kappa, abs=0.01 * kappa)
        # its step is within 2 % at ~5.1 tau/kappa and 0.1 % at ~8.8 tau/kappa (docs/controllers.md)
        t = np.linspace(0, 20 / kappa, 200001)
        _, y = signal.step(signal.lti([p.a[0]], p.denominator()), T=t)
        for tol, when in ((0.02, 5.1), (0.001, 8.8)):
            settle = t[np.nonzero(np.abs(y - 1) > tol)[0][-1] + 1]
            assert settle == pytest.approx(when / kappa, rel=0.02)
        s = baselines.reference_coefficients("speed", kappa, "printed")
        assert np.allclose(s.denominator(), [1, kappa * (2 * zr * wr + lr), kappa**2 * 2 * (zr * wr * lr + wr**2)])
    with pytest.raises(ConfigError, match="reference_form"):
        baselines.reference_coefficients("position", 1.0, "expanded")


def test_position_reference_states_match_scipy(model):
    """theta_rm integrated as controller states equals the step response of (47) (SciPy lsim)."""
    sc = sc_gym.load_scenario("fig8").replace(impact="none", reference_form="factored", reference_time_scale=0.5)
    ctrl = baselines.make("vsc", model, scenario=sc)
    tr = sc_gym.simulation.simulate(model, scenario=sc, controller=ctrl, tau_end=12.0, integrator="rk4", dt=0.05)
    c = ctrl.reference
    _, y, _ = signal.lsim(signal.lti([c.a[0]], c.denominator()), np.ones_like(tr.tau), tr.tau)
    assert np.max(np.abs(tr.xc[:, 0] - (math.pi + math.pi * y))) < 1e-7


# ----------------------------------------------------------------------------------------
# VSC
# ----------------------------------------------------------------------------------------
def test_vsc_position_fig8_reference(model):
    sc = sc_gym.load_scenario("fig8")
    ctrl = baselines.make("vsc", model, scenario=sc)
    assert ctrl.current_limit is None
    # start off the sliding surface (theta'(0) = 2: s(0) = 2 > eps) to see the reaching phase
    s0 = 2.0
    tr = sc_gym.simulation.simulate(model, scenario=sc, controller=ctrl, impact="none", tau_end=20.0, dq0=[s0])
    assert tr.integrator == "reference" and tr.hold == "continuous"
    h = ctrl.sliding_history(tr)
    assert abs(tr.q[-1, 0] - TWO_PI) < 1e-3
    assert abs(h["e"][-1]) < 1e-6 and np.all(np.abs(h["e"][tr.tau >= 10]) < 1e-3)
    # closed form on the nominal plant: s' = -k sat(s/eps): s0 - k tau to the boundary layer, then
    # eps exp(-(k/eps)(tau - tau_r))
    k, eps = 3.0, 0.5
    tau_r = (s0 - eps) / k
    want = np.where(tr.tau < tau_r, s0 - k * tr.tau, eps * np.exp(-(k / eps) * (tr.tau - tau_r)))
    assert np.max(np.abs(h["s"] - want)) < 1e-6
    assert np.all(np.abs(h["s"][tr.tau > tau_r + 1e-6]) < eps)


def test_vsc_speed_fig4_reference(model):
    sc = sc_gym.load_scenario("fig4")
    ctrl = baselines.make("vsc_speed", model, scenario=sc)
    tr = sc_gym.simulation.simulate(model, scenario=sc)  # the scenario names vsc_speed: simulate builds it
    assert tr.xc.shape[1] == ctrl.n_states == 4
    assert abs(tr.dq[-1, 0] - 1.0) <= 1e-3
    # omega_rm (46) from rest: step response of c1 / (s^2 + c2 s + c1)
    c = ctrl.reference
    _, y = signal.step(signal.lti([c.a[0]], c.denominator()), T=tr.tau)
    assert np.max(np.abs(tr.xc[:, 0] - y)) < 1e-7
    assert np.max(np.abs(tr.dq[:, 0] - tr.xc[:, 0])) < 1e-6  # s(0) = 0: tracks exactly


# ----------------------------------------------------------------------------------------
# the stabilizer on the figure and lab scenarios
# ----------------------------------------------------------------------------------------
def test_fig5_stabilizer_suppresses_vibration(model):
    sc = sc_gym.load_scenario("fig5")
    assert sc.tau_switch == 10.0 and sc.tau_end == 40.0 and sc.current_limit is None
    G = {}
    for name in ("vsc", "vsc_stabilizer", "stabilizer_from_start"):
        tr = sc_gym.simulation.simulate(model, scenario=sc, controller=baselines.make(name, model, scenario=sc),
                             integrator="rk4", hold="zoh")
        G[name] = (tr.tau, tr.G_norm)
    tau, g_vsc = G["vsc"]
    late = tau >= 30.0
    mid = (tau >= 15.0) & (tau <= 20.0)
    assert G["vsc_stabilizer"][1][late].max() <= 1e-3 * g_vsc[late].max()
    assert G["stabilizer_from_start"][1][mid].max() <= 1e-3 * g_vsc[mid].max()
    # before the switch the stabilizer changes nothing
    early = tau < 10.0
    assert np.array_equal(G["vsc_stabilizer"][1][early], g_vsc[early])


@pytest.fixture(scope="module")
def lab_runs(model):
    out = {}
    for task in ("position", "speed"):
        sc = sc_gym.load_scenario("lab", task=task)
        for name in baselines.names(task):
            ctrl = baselines.make(name, model, scenario=sc)
            out[name] = (sc, ctrl, sc_gym.simulation.simulate(model, scenario=sc, controller=ctrl))
    return out


def test_lab_vsc_stabilizer(lab_runs):
    sc, ctrl, tr = lab_runs["vsc_stabilizer"]
    assert ctrl.current_limit == 20.0 and tr.current_limit == 20.0 and tr.impacts
    assert abs(tr.q[-1, 0] - tr.xc[-1, 0]) <= 1e-3
    last = tr.tau >= 80.0
    res = tr.G_norm[last].max()
    res_vsc = lab_runs["vsc"][2].G_norm[last].max()
    assert res * 100 <= res_vsc
    assert np.max(np.abs(tr.u_cmd)) <= 20.0  # the demand itself never exceeds the limit


@pytest.mark.parametrize("name", ["pid", "lqr", "vsc_shaped", "vsc_rigid"])
def test_lab_further_position_baselines(lab_runs, name):
    sc, ctrl, tr = lab_runs[name]
    assert abs(tr.q[-1, 0] - tr.xc[-1, 0]) <= 1e-2
    assert abs(tr.q[-1, 0] - sc.theta_star) <= 1e-2
    assert np.max(np.abs(tr.u_cmd)) <= 20.0


@pytest.mark.parametrize("name", ["vsc_speed", "pid_speed", "vsc_speed_rigid"])
def test_lab_speed_baselines(lab_runs, name):
    sc, ctrl, tr = lab_runs[name]
    last = tr.tau >= 90.0
    assert np.max(np.abs(tr.dq[last, 0] - sc.dtheta_star)) <= 0.01 * sc.dtheta_star
    assert np.max(np.abs(tr.u_cmd)) <= 20.0


# ----------------------------------------------------------------------------------------
# input shaping
# ----------------------------------------------------------------------------------------
def _residual(omega, zeta, A, t):
    """Residual vibration of x'' + 2 zeta omega x' + omega^2 x = omega^2 u(tau) after the last
    impulse, u the shaped unit step, by SciPy (rtol 1e-12) piece by piece."""

    def f(_, y, u):
        return [y[1], omega**2 * (u - y[0]) - 2 * zeta * omega * y[1]]

    y = np.zeros(2)
    edges = list(t) + [t[-1] + 2 * math.pi / omega]
    for i in range(len(t)):
        u = float(np.sum(A[: i + 1]))
        sol = solve_ivp(f, (edges[i], edges[i + 1]), y, args=(u,), method="DOP853", rtol=1e-12, atol=1e-14)
        y = sol.y[:, -1]
    return math.hypot(y[0] - 1.0, y[1] / omega)


@pytest.mark.parametrize("zeta", [0.0, 0.05])
def test_shapers_cancel_residual_vibration(zeta):
    w = 1.7
    for fn in (zv, zvd):
        A, t = fn(w, zeta)
        assert abs(A.sum() - 1.0) < 1e-15 and np.all(A > 0) and t[0] == 0.0
        assert _residual(w, zeta, A, t) <= 1e-9
    assert _residual(w, zeta, np.array([1.0]), np.array([0.0])) > 0.1  # unshaped: it rings
    # ZVD is robust to a frequency error, ZV less so
    e_zv = _residual(1.1 * w, zeta, *zv(w, zeta))
    e_zvd = _residual(1.1 * w, zeta, *zvd(w, zeta))
    assert e_zvd < 0.2 * e_zv


def test_two_mode_shaper_and_shaped_controller(model):
    A, t = convolve(zvd(1.0), zvd(4.0))
    assert abs(A.sum() - 1.0) < 1e-14
    for w in (1.0, 4.0):
        assert _residual(w, 0.0, A, t) <= 1e-9
    # the rig's pinned-pinned frequencies i^2 omega_1 (tau units) from EI, rho A and l
    rig = model.rig
    w1 = (math.pi / rig.rod_length) ** 2 * math.sqrt(rig.EI / rig.rho_A) / model.omega_ref
    ctrl = baselines.make("vsc_shaped", model, shaper="zvd", shaper_modes=2)
    assert ctrl.n_states == 5
    A, t = convolve(zvd(w1), zvd(4.0 * w1))
    assert _match(ctrl.shaper[1], t) < 1e-12 and np.allclose(ctrl.shaper[0], A)
    assert shaped_step(100.0, 1.0, 3.0, A, t) == pytest.approx(3.0)
    # the default: ZV on mode 1, centred: led by its mean delay pi / (2 omega_1)
    d = baselines.default_gains("vsc_shaped")
    assert (d["shaper"], d["shaper_modes"], d["shaper_lead"]) == ("zv", 1, "mean")
    ctrl = baselines.make("vsc_shaped", model)
    assert np.allclose(ctrl.shaper[0], [0.5, 0.5]) and np.allclose(ctrl.shaper[1], [0.0, math.pi / w1], rtol=1e-12)
    assert ctrl.shaper_lead == pytest.approx(math.pi / (2.0 * w1), rel=1e-12)
    assert baselines.make("vsc_shaped", model, shaper_lead=0.0).shaper_lead == 0.0


class _Plant:
    """The plant as the VSC's reference states see it (they do not depend on it; z_s does)."""

    def __init__(self, theta0, n_q):
        self.q = np.zeros(n_q)
        self.q[0] = theta0
        self.dq = np.zeros(n_q)


def _task_reference(sc):
    """The lab task's reference theta_rm (the env's reward's, :class:`sc_gym.env.tracking.TrackingReference`)
    from tau = 0 at rest at theta(0): SciPy's DOP853 of (47), dense, and theta(0) before tau = 0."""
    a = TrackingReference("position", sc.theta_star, sc.reference_time_scale, sc.reference_form).coef.a
    a0, a1, a2 = a

    def f(_, y):
        return [y[1], y[2], -a2 * y[2] - a1 * y[1] - a0 * (y[0] - sc.theta_star)]

    sol = solve_ivp(f, (0.0, 400.0), [sc.theta0, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)

    def theta_rm(s):
        s = np.atleast_1d(np.asarray(s, float))
        out = np.zeros((3, s.size))
        out[0] = sc.theta0
        on = s > 0.0
        if on.any():
            out[:, on] = sol.sol(s[on])
        return out

    return a, theta_rm


def _command(ctrl, tau0, tau1, n_q, x0, mode=None):
    """The controller's command states [c, c', c''] integrated by SciPy from tau0 and its state x0
    with its own derivative, piecewise between the impulse times; with ``mode = omega`` also an
    undamped mode x'' = omega^2 (c - x) started at rest at c(tau0)."""
    plant = _Plant(x0[0], n_q)
    x = np.asarray(x0, float).copy()
    y = list(x[:3]) + ([x[0], 0.0] if mode else [])
    edges = [tau0] + [t for t in ctrl._sht if tau0 < t < tau1] + [tau1]

    def f(tau, y):
        xc = np.array([y[0], y[1], y[2], 0.0, x[4]])
        d = ctrl.derivative(tau, xc, plant, 0.0)
        out = [d[0], d[1], d[2]]
        if mode:
            out += [y[4], mode**2 * (y[0] - y[3])]
        return out

    pieces = []
    for a, b in zip(edges, edges[1:]):
        # just past an impulse time: the derivative's shaped step switches at tau >= t_i
        sol = solve_ivp(f, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True,
                        first_step=1e-6)
        pieces.append((a, b, sol.sol))
        y = sol.y[:, -1]
    return pieces, y


@pytest.mark.parametrize("kind, modes, lead", [("zv", 1, "mean"), ("zv", 2, "mean"), ("zvd", 2, 0.0), ("zvd", 1, 1.3)])
def test_shaped_command_is_the_task_reference_convolved(model, kind, modes, lead):
    """vsc_shaped's command (its reference states, integrated from its initial state with its own
    derivative) is sum_i A_i theta_rm(tau + d - t_i) of the task's reference theta_rm (SciPy), rate
    and acceleration too."""
    sc = sc_gym.load_scenario("lab", task="position")
    ctrl = baselines.make("vsc_shaped", model, scenario=sc, shaper=kind, shaper_modes=modes, shaper_lead=lead)
    a, theta_rm = _task_reference(sc)
    np.testing.assert_array_equal(ctrl.reference.a, a)  # the task's reference model, not another
    A, t = ctrl.shaper
    d = ctrl.shaper_lead
    if lead == "mean":
        assert d == pytest.approx(float(A @ t), rel=1e-14) and d > 0
    x0 = ctrl.initial_state(_Plant(sc.theta0, model.n_q))
    assert x0[4] == sc.theta0 and x0[3] == 0.0
    pieces, _ = _command(ctrl, 0.0, 100.0, model.n_q, x0=x0)
    for a_, b_, sol in pieces:
        tau = np.linspace(a_, b_, 40)
        want = sum(Ai * theta_rm(tau + d - ti) for Ai, ti in zip(A, t))
        np.testing.assert_allclose(sol(tau), want, rtol=0, atol=1e-9)
    # the causal shaper's command starts at rest at theta(0); a led one has moved already
    assert (np.all(x0[:3] == [sc.theta0, 0.0, 0.0])) == (d == 0.0)


@pytest.mark.parametrize("lead", [0.0, "mean"])
def test_zv_shaped_reference_leaves_mode_1_no_residual_vibration(model, lead):
    """An undamped mode x'' = omega_1^2 (c - x) driven by the ZV-shaped task reference, at rest at
    its start, has no residual vibration once the reference has settled; driven by the unshaped
    reference it keeps the analytic amplitude |theta* - theta(0)| |H(j omega_1)|, H the reference
    model's transfer function a0 / (s^3 + a2 s^2 + a1 s + a0)."""
    sc = sc_gym.load_scenario("lab", task="position")
    rig = model.rig
    w1 = (math.pi / rig.rod_length) ** 2 * math.sqrt(rig.EI / rig.rho_A) / model.omega_ref
    a0, a1, a2 = _task_reference(sc)[0]
    H = a0 / abs((1j * w1) ** 3 + a2 * (1j * w1) ** 2 + a1 * (1j * w1) + a0)
    unshaped = abs(sc.theta_star - sc.theta0) * H
    for shaped in (True, False):
        ctrl = baselines.make("vsc_shaped", model, scenario=sc, shaper="zv", shaper_modes=1, shaper_lead=lead)
        if not shaped:
            ctrl._shA, ctrl._sht = np.ones(1), np.zeros(1)  # the same command generator, one impulse
        tau0 = -ctrl.shaper_lead if shaped else 0.0  # the whole command, from rest (theta(0) before it moves)
        _, y = _command(ctrl, tau0, 300.0, model.n_q, x0=np.array([sc.theta0, 0, 0, 0, sc.theta0]), mode=w1)
        assert abs(y[0] - sc.theta_star) < 1e-9  # the reference has settled
        residual = math.hypot(y[3] - y[0], y[4] / w1)
        if shaped:
            assert residual <= 1e-8 * unshaped
        else:
            assert residual == pytest.approx(unshaped, rel=1e-6)


def test_shaped_step_kernel_equals_python():
    """The numba command kernel (vsc_kernels.shaped_target) and baselines.shaping.shaped_step agree,
    impulse times ahead of tau = 0 (a led shaper) included."""
    from baselines.vsc_kernels import shaped_target

    rng = np.random.default_rng(5)
    for _ in range(50):
        A, t = convolve(zv(rng.uniform(0.5, 5.0)), zvd(rng.uniform(0.5, 5.0), rng.uniform(0.0, 0.3)))
        t = t - rng.uniform(0.0, t[-1])
        start, target = rng.normal(size=2)
        for tau in np.concatenate([rng.uniform(-1.0, t[-1] + 1.0, 20), t]):
            assert shaped_target(float(tau), start, target, A, t) == shaped_step(tau, start, target, A, t)


def test_reference_step_state_closed_form():
    """The closed-form reference (47) of the shaper's start state against SciPy."""
    a = np.array([0.016, 0.24, 0.6])
    sol = solve_ivp(lambda _, y: [y[1], y[2], -a[2] * y[2] - a[1] * y[1] - a[0] * (y[0] - 2.0)], (0.0, 7.0),
                    [0.5, 0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
    for s in (0.3, 1.7, 7.0):
        np.testing.assert_allclose(reference_step_state(s, a, 0.5, 2.0), sol.sol(s), rtol=0, atol=1e-10)
    assert np.all(reference_step_state(-1.0, a, 0.5, 2.0) == [0.5, 0.0, 0.0])
    A, t = np.array([0.25, 0.75]), np.array([-1.7, 0.4])
    want = 0.25 * sol.sol(1.7) + 0.75 * np.array([0.5, 0.0, 0.0])
    np.testing.assert_allclose(shaped_reference_start(A, t, a, 0.5, 2.0), want, rtol=0, atol=1e-10)


# ----------------------------------------------------------------------------------------
# designs, anti-windup, registry, bad input
# ----------------------------------------------------------------------------------------
def test_pid_design_places_the_rigid_poles(model):
    p = baselines.make("pid", model)
    d = baselines.default_gains("pid")
    w, z, b = d["bandwidth"], d["zeta"], p.b
    want = [-w] + _vsc_pair(z, w)
    assert _match(np.roots([1, b * p.kd, b * p.kp, b * p.ki]), want) <= 1e-9
    # b is the geometric mean over a revolution of A1 Qhat / omega_ref^2 = Kt [Mhat^-1]_00 / omega^2
    bs = [model.rig.torque_constant * np.linalg.inv(model.M_hat([th, 0, 0]))[0, 0] / model.omega_ref**2
          for th in np.linspace(0, TWO_PI, 72, endpoint=False)]
    assert b == pytest.approx(math.exp(np.mean(np.log(bs))), rel=1e-10)
    pi = baselines.make("pid_speed", model)
    d = baselines.default_gains("pid_speed")
    assert _match(np.roots([1, pi.b * pi.kp, pi.b * pi.ki]), _vsc_pair(d["zeta"], d["bandwidth"])) <= 1e-9


def test_lqr_gain_solves_the_riccati_equation(model):
    c = baselines.make("lqr", model)
    A, B = c.A.copy(), c.B[:, None]
    k = model.n_q
    w = model.rig.modal_frequencies / model.omega_ref
    d = baselines.default_gains("lqr")
    A[k + 1 : 2 * k, k + 1 : 2 * k] -= 2 * d["design_damping"] * np.diag(w)  # the design model's damping
    xmax = np.array([d["theta_max"], d["g_max"], d["g_max"], d["dtheta_max"], d["dg_max"], d["dg_max"], d["z_max"]])
    Q, R = np.diag(1 / xmax**2), np.array([[1.0 / d["u_max"] ** 2]])
    P = sla.solve_continuous_are(A, B, Q, R)
    assert np.allclose(c.K, (B.T @ P).ravel(), rtol=1e-6)
    assert np.allclose(c.gain(TWO_PI), c.K, rtol=1e-9)
    assert np.all(np.linalg.eigvals(A - B @ c.K[None, :]).real < 0)


def test_anti_windup_freezes_the_integrators(model):
    limit = 5.0
    q = np.array([4.0, 0.0, 0.0])
    dq = np.zeros(3)
    for task in ("position", "speed"):
        sc = sc_gym.load_scenario("lab", task=task)
        for name in baselines.names(task):
            ctrl = baselines.make(name, model, scenario=sc, current_limit=limit)
            plant = sc_gym.PlantState(1.0, q, dq, 0.3, 0.0)
            xc = ctrl.initial_state(plant)
            # the integral with anti-windup: VSC's z_s, PID's / PI's / lqr's z; lqr_speed has none (its e is
            # the env tracker's angle lag, a plant quantity, and its rate term reads the applied current); nor
            # have mpc / mpc_speed (the limit is a bound of their QP)
            if not {"z_s", "z"} & set(ctrl.state_names):
                assert name.startswith("lqr_speed") or name.startswith("mpc"), name
                continue
            iz = ctrl.state_names.index("z_s" if "z_s" in ctrl.state_names else "z")
            # an error of each sign; the integrator runs off saturation, freezes when saturated
            # in the direction it would push further, and runs when saturated the other way
            for de in (-0.1, 0.1):
                x = xc.copy()
                if task == "position":
                    x[0] = q[0] - de  # e = theta - theta_rm = de
                else:
                    x[0] = dq[0]
                    if name.startswith("vsc"):
                        x[2] = de  # e of eq. (44)
                    else:
                        x[0] = dq[0] + de  # speed error omega_rm - theta'
                rate_free = ctrl.derivative(1.0, x, plant, 0.0)[iz]
                assert rate_free != 0.0
                push = np.sign(ctrl.current(1.0, x + np.eye(len(x))[iz] * 1e-3, plant) - ctrl.current(1.0, x, plant))
                push *= np.sign(rate_free)  # sign of the integral's effect on U
                assert ctrl.derivative(1.0, x, plant, push * limit)[iz] == 0.0, name
                assert ctrl.derivative(1.0, x, plant, -push * limit)[iz] == rate_free, name


def test_registry_and_simulate_resolution(model):
    assert baselines.default_for("position") == "vsc_stabilizer"
    assert baselines.default_for("speed") == "vsc_speed"
    assert set(baselines.names("position")) == {"vsc", "vsc_stabilizer", "stabilizer_from_start", "pid", "lqr",
                                                "lqr_reward", "vsc_shaped", "vsc_rigid", "mpc"}
    assert set(baselines.names("speed")) == {"vsc_speed", "pid_speed", "vsc_speed_rigid", "lqr_speed", "lqr_speed_bryson",
                                             "mpc_speed"}
    for name in baselines.names():
        c = baselines.make(name, model)
        assert c.name == name and c.task in ("position", "speed") and len(c.state_names) == c.n_states
        assert c.current_limit == 20.0  # the lab scenario's (the rig's rating)
    # a scenario naming its controller: simulate builds it through baselines.make
    tr = sc_gym.simulation.simulate(model, scenario=sc_gym.load_scenario("lab"), tau_end=2.0)
    assert tr.xc.shape == (len(tr.tau), 4)
    # the speed task's controller sees its own task
    assert baselines.make("vsc_speed", model, scenario="lab").target == 0.1
    # overridable gains; tau_switch from the scenario or the call
    c = baselines.make("vsc_stabilizer", model, scenario="fig5", tau_switch=5.0, k=4.0)
    assert c.tau_switch == 5.0 and c.gains["k"] == 4.0
    assert baselines.make("vsc_stabilizer", model, scenario="fig5").tau_switch == 10.0
    assert baselines.make("stabilizer_from_start", model, scenario="fig5").tau_switch == 0.0


def test_bad_input(model):
    with pytest.raises(ConfigError, match="unknown"):
        baselines.make("vsc_turbo", model)
    with pytest.raises(ConfigError, match=r"unknown gain\(s\) \['gamma'\]"):
        baselines.make("vsc", model, gamma=1.0)
    with pytest.raises(ConfigError, match="is for the position task; scenario 'lab_speed' has task 'speed'"):
        baselines.make("vsc", model, scenario=sc_gym.load_scenario("lab_speed"))
    with pytest.raises(ConfigError, match="is for the speed task"):
        baselines.make("pid_speed", model, scenario=sc_gym.load_scenario("lab_position"))
    with pytest.raises(ConfigError, match="gain k"):
        baselines.make("vsc", model, k=-1.0)
    with pytest.raises(ConfigError, match="tau_switch = 0 by definition"):
        baselines.make("stabilizer_from_start", model, tau_switch=3.0)
    with pytest.raises(ConfigError, match="current_limit"):
        baselines.make("pid", model, current_limit=-2.0)
    with pytest.raises(ConfigError, match="'position' or 'speed'"):
        baselines.default_for("free")
    with pytest.raises(ConfigError, match="SliderCrankModel"):
        baselines.make("vsc", "not a model")
    # a controller designed on more modes than the plant has
    rigid = sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"n_modes": 0}))
    ctrl = baselines.make("vsc_stabilizer", model)
    with pytest.raises(ConfigError, match="modes"):
        sc_gym.simulation.simulate(rigid, scenario=sc_gym.load_scenario("lab"), controller=ctrl, tau_end=1.0)


@pytest.mark.parametrize("stiffened", [False, True])
def test_vsc_designs_on_the_model_it_is_handed(stiffened):
    """On the model it was designed on, the VSC's current makes the sliding variable obey
    s' = -k sat(s / eps) exactly (eq. 25-27), axial stiffening included: theta'' is taken from the
    model's own accelerations (``model.accel``), not from the law's terms.  A VSC designed on the
    unstiffened model misses it on the stiffened plant, so the check can fail."""
    rig = sc_gym.load_rig(overrides=dict(axial_stiffening=stiffened))
    model = sc_gym.SliderCrankModel(rig)
    plain = sc_gym.SliderCrankModel(rig.replace(axial_stiffening=False))
    w = model.omega_ref
    rng = np.random.default_rng(3)
    for trial in range(5):
        q = np.array([rng.uniform(0, 2 * np.pi), *rng.uniform(-3e-3, 3e-3, model.n_modes)])
        dq = np.array([rng.uniform(-1, 1), *rng.uniform(-0.05, 0.05, model.n_modes)])  # rad/tau, m/tau
        plant = sc_gym.PlantState(0.0, q, dq, 0.0, 0.0)
        errors = {}
        for name, design in (("own", model), ("unstiffened", plain)):
            ctrl = baselines.make("vsc", design)
            xc = np.array([q[0] - 0.02, 0.1, -0.05, 0.01])
            g = ctrl.gains
            U = ctrl.current(0.0, xc, plant)
            thdd = model.accel(q, dq * w, U)[0] / w**2  # rad/tau^2
            e, de = q[0] - xc[0], dq[0] - xc[1]
            s = de + 2 * g["zeta"] * g["omega_n"] * e + g["omega_n"] ** 2 * xc[3]
            ds = thdd - xc[2] + 2 * g["zeta"] * g["omega_n"] * de + g["omega_n"] ** 2 * e
            errors[name] = abs(ds + g["k"] * np.clip(s / g["eps"], -1, 1))
        assert errors["own"] <= 1e-9 * g["k"]
        if stiffened:
            assert errors["unstiffened"] > 1e-6 * g["k"]
