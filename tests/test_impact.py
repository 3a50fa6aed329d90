"""Impact models against their own ground truth (docs/model.md)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import sc_gym
from sc_gym.physics.impact import cfm_coefficients, cfm_damping_ratio, cfm_force, emc_effective_mass, gmb_jump


def _two_mass_restitution(K, mu, m_star, v0):
    """Independent solve of an isolated two-mass contact m* xi'' = -F(xi, xi'): -v_out / v_in."""

    def f(t, y):
        return [y[1], -float(cfm_force(y[0], y[1], K, mu)) / m_star]

    def leave(t, y):
        return y[0]

    leave.terminal, leave.direction = True, -1
    T = 20 * math.pi * math.sqrt(m_star / K)
    sol = solve_ivp(f, (0, T), [0.0, v0], method="DOP853", rtol=1e-12, atol=1e-16, events=leave,
                    first_step=1e-3 * math.sqrt(m_star / K))
    assert sol.status == 1
    return -sol.y_events[0][0][1] / v0


@pytest.mark.parametrize("alpha", [0.3, 0.6, 0.9])
def test_exact_cfm_rebounds_with_alpha(alpha):
    m_i, m_j, v0, xi_m = 0.03, 0.05, 3.7, 1e-4
    K, mu = cfm_coefficients(m_i, m_j, v0, xi_m, alpha, "exact")
    m_star = m_i * m_j / (m_i + m_j)
    assert K == pytest.approx(m_star * (v0 / xi_m) ** 2, rel=1e-14)
    assert abs(_two_mass_restitution(K, mu, m_star, v0) - alpha) <= 1e-6


def _restitution_of_c(c):
    """Closed form from the first integral of m* v dv = -xi (K + mu v) dxi: the e solving
    (1 + e) c + ln((1 - e c) / (1 + c)) = 0 (the non-trivial root, e in (0, 1))."""
    return brentq(lambda e: (1 + e) * c + math.log((1 - e * c) / (1 + c)), 1e-9, min(1.0, 1 / c) - 1e-12)


@pytest.mark.parametrize("law", ["lankarani_nikravesh", "hunt_crossley"])
@pytest.mark.parametrize("alpha", [0.3, 0.6, 0.9])
def test_other_damping_laws_match_independent_solve(law, alpha):
    m_i, m_j, v0, xi_m = 0.03, 0.05, 2.0, 1e-4
    K, mu = cfm_coefficients(m_i, m_j, v0, xi_m, alpha, law)
    c = mu * v0 / K
    expected_c = 0.75 * (1 - alpha**2) if law == "lankarani_nikravesh" else 1.5 * (1 - alpha)
    assert c == pytest.approx(expected_c, rel=1e-14)
    e_ode = _two_mass_restitution(K, mu, m_i * m_j / (m_i + m_j), v0)
    assert e_ode == pytest.approx(_restitution_of_c(c), abs=1e-7)


def test_lankarani_nikravesh_restitution_is_about_076_for_06():
    """docs/model.md: restitution only approximately alpha, e.g. 0.76 for alpha = 0.6."""
    c = cfm_damping_ratio(0.6, "lankarani_nikravesh")
    assert _restitution_of_c(c) == pytest.approx(0.76, abs=0.005)


def test_elastic_limit_has_no_damping():
    assert cfm_damping_ratio(1.0, "exact") == 0.0


@pytest.fixture(scope="module")
def model():
    return sc_gym.SliderCrankModel(sc_gym.load_rig())


def test_gmb_jump_restitution_and_energy_loss(model):
    """xi_dot+ = -r_e xi_dot- to 1e-12; kinetic-energy loss = 1/2 (1 - r_e^2) m* xi_dot-^2."""
    rig = model.rig
    rng = np.random.default_rng(3)
    m_P = rig.free_slider_mass
    for _ in range(50):
        q = np.r_[rng.uniform(0.2, 2.9), rng.normal(0, 3e-3, 2)]
        qd = np.r_[rng.uniform(-200, 200), rng.normal(0, 2.0, 2)]
        side = int(rng.choice([-1, 1]))
        JB = model.J_B(q)
        vP = float(JB @ qd) - side * rng.uniform(0.1, 5.0)  # closing: side (xdot_B - v_P) > 0
        dqd, dvP, H = gmb_jump(model, q, qd, vP, side)
        xi_in = side * (float(JB @ qd) - vP)
        xi_out = side * (float(JB @ (qd + dqd)) - (vP + dvP))
        assert xi_out == pytest.approx(-rig.restitution * xi_in, rel=1e-12)
        E0 = model.kinetic_energy(q, qd) + 0.5 * m_P * vP**2
        E1 = model.kinetic_energy(q, qd + dqd) + 0.5 * m_P * (vP + dvP) ** 2
        m_eff = model.effective_mass_B(q)
        m_star = m_eff * m_P / (m_eff + m_P)
        assert E0 - E1 == pytest.approx(0.5 * (1 - rig.restitution**2) * m_star * xi_in**2, rel=1e-9)
        # momentum of P and the impulse agree
        assert m_P * dvP == pytest.approx(side * H, rel=1e-12)


@pytest.mark.parametrize("integrator", ["reference", "rk4"])
def test_gmb_event_in_simulation(model, integrator):
    traj = sc_gym.simulation.simulate(model, tau_end=3.0, q0=[0, 0, 0], dq0=[2, 0, 0], impact="gmb", integrator=integrator,
                           x_P0=0.30, side=-1, hold="zoh")
    assert len(traj.impacts) == 1
    ev = traj.impacts[0]
    assert ev.model == "gmb" and ev.delta_tau == 0.0 and math.isnan(ev.peak_force)
    assert ev.xi_dot_out == pytest.approx(-model.rig.restitution * ev.xi_dot_in, rel=1e-12)
    assert ev.xi_dot_in > 0


@pytest.mark.parametrize("impact", ["cfm", "cfm_emc"])
def test_cfm_in_mechanism_restitution_and_trace(model, impact):
    """In the mechanism the contact is short, so the restitution is alpha to high accuracy, and the
    impulse equals the integral of the contact's own force trace."""
    traj = sc_gym.simulation.simulate(model, scenario=sc_gym.load_scenario("fig6"), impact=impact, integrator="rk4",
                           tau_end=3.0)
    assert len(traj.impacts) == 1
    ev = traj.impacts[0]
    assert ev.restitution == pytest.approx(model.rig.restitution, abs=1e-4)
    # >= 50 samples per contact half-period pi sqrt(m*/K) (docs/simulation.md); the contact lasts about one
    assert ev.trace_tau.size >= 50 and ev.trace_F.max() > 0
    impulse_trace = np.trapezoid(ev.trace_F, ev.trace_tau) / model.omega_ref
    assert impulse_trace == pytest.approx(ev.impulse, rel=1e-3)
    assert ev.peak_force >= ev.trace_F.max()
    assert ev.tau_start < ev.trace_tau[np.argmax(ev.trace_F)] < ev.tau_end


def test_cfm_impulse_tends_to_gmb(model):
    """As xi_m -> 0 the CFM contact becomes instantaneous and its impulse tends to GMB's H."""
    sc = sc_gym.load_scenario("fig6")
    H = sc_gym.simulation.simulate(model, scenario=sc, impact="gmb", integrator="rk4", tau_end=2.0).impacts[0].impulse
    errs = []
    for xi_m in (1e-4, 1e-5, 1e-6):
        m = sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"max_penetration": xi_m}))
        I = sc_gym.simulation.simulate(m, scenario=sc, impact="cfm", integrator="rk4", tau_end=2.0).impacts[0].impulse
        errs.append(abs(I - H) / H)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-5


def test_emc_uses_effective_mass_of_eq19(model):
    """CFM+EMC's m_i is q_dot^T M_hat q_dot / x_dot_B^2 at contact onset, and K follows eq. (13)."""
    sc = sc_gym.load_scenario("fig6")
    ev = sc_gym.simulation.simulate(model, scenario=sc, impact="cfm_emc", integrator="reference", tau_end=2.0).impacts[0]
    # the motion before contact is impact-free: the state at onset from an impact-free run
    pre = sc_gym.simulation.simulate(model, scenario=sc, impact="none", integrator="reference", tau_end=ev.tau_start,
                          dt=ev.tau_start)
    q, qd = pre.q[-1], pre.dq[-1] * model.omega_ref
    m_f = emc_effective_mass(model, q, qd)
    assert ev.mass_i == pytest.approx(m_f, rel=1e-8)
    assert ev.mass_i == pytest.approx(float(qd @ model.M_hat(q) @ qd) / float(model.J_B(q) @ qd) ** 2, rel=1e-8)
    m_P = model.rig.free_slider_mass
    m_star = m_f * m_P / (m_f + m_P)
    assert ev.stiffness == pytest.approx(m_star * (ev.xi_dot_in / model.rig.max_penetration) ** 2, rel=1e-8)
    # EMC's larger stiffness: larger peak, shorter contact, nearly the same impulse as CFM
    cfm = sc_gym.simulation.simulate(model, scenario=sc, impact="cfm", integrator="reference", tau_end=2.0).impacts[0]
    assert ev.mass_i > model.rig.slider_mass
    assert ev.peak_force > cfm.peak_force and ev.delta_tau < cfm.delta_tau
    assert ev.impulse == pytest.approx(cfm.impulse, rel=1e-3)


@pytest.mark.parametrize("impact", ["gmb", "cfm", "cfm_emc"])
@pytest.mark.parametrize("integrator", ["reference", "rk4"])
def test_two_impacts_and_no_pass_through(impact, integrator):
    """A heavy P (1 kg): B bounces back off it, the free crank swings round and B catches the
    slowly drifting P again."""
    model = sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"free_slider_mass": 1.0}))
    traj = sc_gym.simulation.simulate(model, tau_end=10.0, q0=[0, 0, 0], dq0=[2, 0, 0], impact=impact, integrator=integrator,
                           x_P0=0.33, side=-1, hold="zoh", dt=0.01)
    assert len(traj.impacts) >= 2
    taus = [e.tau_start for e in traj.impacts]
    assert all(b > a for a, b in zip(taus, taus[1:]))
    for e in traj.impacts:
        assert e.impulse > 0 and e.xi_dot_in > 0 and e.xi_dot_out < 0
    # penetration never exceeds a fraction of the design penetration (none at all for GMB)
    xB = np.array([model.x_B(q) for q in traj.q])
    xi = -1 * (xB - traj.x_P)
    limit = 1e-12 if impact == "gmb" else 2 * model.rig.max_penetration
    assert xi.max() <= limit
    # contact only ever pushes P away from B (-x): its velocity never increases
    assert np.all(np.diff(traj.v_P) <= 1e-15)
    assert traj.v_P[-1] < 0


def test_parabolic_peak_is_exact_for_a_parabola_far_from_tau_zero():
    """Three samples of F = F_max - c (t - t_v)^2 spaced like a CFM contact's sub-steps (9e-5 tau)
    at tau ~ 7: the refined peak is the vertex value to rounding (in absolute times the Lagrange
    coefficients cancel to ~1e-4 relative here)."""
    from sc_gym.simulation.integrate_common import parabolic_peak

    rng = np.random.default_rng(3)
    for _ in range(50):
        t_v = 7.0 + rng.uniform(-1, 1)
        dt = 9e-5 * rng.uniform(0.5, 1.5)
        t = t_v + dt * (np.arange(-3, 4) + rng.uniform(-0.45, 0.45))
        F_max, c = 5000.0 * rng.uniform(0.5, 2), 1e10 * rng.uniform(0.5, 2)
        F = F_max - c * (t - t_v) ** 2
        assert parabolic_peak(t, F) == pytest.approx(F_max, rel=1e-11)
