"""simulate(): integrators, energy balance, controller protocol, API rules and bad input (docs/simulation.md, docs/architecture.md)."""

import math

import numpy as np
import pytest

import sc_gym
from sc_gym import ConfigError


@pytest.fixture(scope="module")
def model():
    return sc_gym.SliderCrankModel(sc_gym.load_rig())


class EnergyMeter:
    """A stateful test controller: a smooth current demand, and states that integrate the input
    and friction work, W' = K_t u theta' - B_m omega theta'^2 (J per tau)."""

    name = "energy_meter"
    task = None
    n_states = 2

    def __init__(self, model, amps=0.5):
        self.m = model
        self.amps = amps

    def initial_state(self, plant):
        return np.zeros(2)

    def current(self, tau, xc, plant):
        return self.amps * math.sin(0.7 * tau) + 0.1 * plant.dq[0]

    def derivative(self, tau, xc, plant, u_applied):
        rig, w = self.m.rig, self.m.omega_ref
        th_p = plant.dq[0]
        return np.array([rig.torque_constant * u_applied * th_p, -rig.viscous_friction * w * th_p**2])


class PDI:
    """A stateful PD + integral position controller (integral of the error is its state)."""

    name = "pdi"
    task = "position"
    n_states = 1

    def initial_state(self, plant):
        return np.zeros(1)

    def current(self, tau, xc, plant):
        e = plant.q[0] - 1.0
        return -(2.0 * e + 1.5 * plant.dq[0] + 0.8 * xc[0])

    def derivative(self, tau, xc, plant, u_applied):
        return np.array([plant.q[0] - 1.0])


def _energy(model, traj):
    return traj.energy(model)


@pytest.mark.parametrize("integrator, tol", [("reference", 1e-9), ("rk4", 1e-6)])
def test_energy_conserved_in_free_motion(integrator, tol):
    """fig3 free motion, no friction: mechanical energy constant over 20 tau."""
    model = sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"viscous_friction": 0.0}))
    traj = sc_gym.simulation.simulate(model, scenario=sc_gym.load_scenario("fig3"), integrator=integrator, hold="zoh")
    E = _energy(model, traj)
    assert np.max(np.abs(E - E[0])) / E[0] <= tol


@pytest.mark.parametrize("integrator, hold, tol", [("reference", "continuous", 1e-9), ("reference", "zoh", 1e-9),
                                                   ("rk4", "zoh", 1e-6)])
def test_energy_change_equals_work_of_input_and_friction(model, integrator, hold, tol):
    ctrl = EnergyMeter(model)
    traj = sc_gym.simulation.simulate(model, tau_end=20.0, dq0=[1.0], controller=ctrl, integrator=integrator, hold=hold)
    E = _energy(model, traj)
    work = traj.xc[:, 0] + traj.xc[:, 1]
    scale = max(E.max(), np.abs(work).max())
    assert np.max(np.abs((E - E[0]) - work)) / scale <= tol
    assert np.abs(traj.xc[:, 1]).max() > 0  # friction did work


def _compare(a, b, l):
    assert np.max(np.abs(a.q[:, 0] - b.q[:, 0])) <= 1e-6
    assert np.max(np.abs(a.dq[:, 0] - b.dq[:, 0])) <= 1e-6
    assert np.max(np.abs(a.q[:, 1:] - b.q[:, 1:])) <= 1e-6 * l
    assert len(a.impacts) == len(b.impacts)
    for ea, eb in zip(a.impacts, b.impacts):
        assert abs(ea.tau_start - eb.tau_start) <= 1e-5
        assert eb.impulse == pytest.approx(ea.impulse, rel=1e-4)
        if ea.model != "gmb":
            assert eb.peak_force == pytest.approx(ea.peak_force, rel=2e-3)
            assert eb.delta_tau == pytest.approx(ea.delta_tau, rel=2e-3)


@pytest.mark.parametrize("name, impact", [("fig3", "none"), ("fig6", "none"), ("fig6", "gmb"), ("fig6", "cfm"),
                                          ("fig6", "cfm_emc"), ("fig3", "gmb"), ("fig3", "cfm_emc")])
def test_rk4_matches_reference_free_motion(model, name, impact):
    sc = sc_gym.load_scenario(name)
    kw = dict(scenario=sc, impact=impact, hold="zoh")
    if sc.x_P0 is None:  # fig3 has no P: put it at half stroke on B's -x side
        kw.update(x_P0=0.30, side=-1)
    ref = sc_gym.simulation.simulate(model, integrator="reference", **kw)
    fast = sc_gym.simulation.simulate(model, integrator="rk4", **kw)
    if impact != "none":
        assert len(ref.impacts) >= 1
    _compare(ref, fast, model.rig.rod_length)


@pytest.mark.parametrize("impact", ["none", "gmb", "cfm"])
def test_rk4_matches_reference_with_stateful_controller(model, impact):
    kw = dict(tau_end=20.0, q0=[0.0], controller=PDI(), hold="zoh", impact=impact, x_P0=0.33, side=-1)
    ref = sc_gym.simulation.simulate(model, integrator="reference", **kw)
    fast = sc_gym.simulation.simulate(model, integrator="rk4", **kw)
    if impact != "none":
        assert len(ref.impacts) >= 1
    _compare(ref, fast, model.rig.rod_length)
    np.testing.assert_allclose(fast.xc, ref.xc, atol=1e-6)


@pytest.mark.parametrize("integrator", ["reference", "rk4"])
def test_controller_state_is_integrated(model, integrator):
    """A state with derivative theta - 1 equals the time integral of theta - 1 (trapezoid check)."""
    traj = sc_gym.simulation.simulate(model, tau_end=10.0, controller=PDI(), integrator=integrator, hold="zoh", dt=0.005)
    integral = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(traj.tau) * ((traj.q[1:, 0] - 1) + (traj.q[:-1, 0] - 1)))])
    assert np.max(np.abs(traj.xc[:, 0] - integral)) < 1e-4


def test_grid_and_padding(model):
    traj = sc_gym.simulation.simulate(model, tau_end=1.0, q0=[0.3], dq0=[0.5], dt=0.1)
    assert traj.tau[0] == 0.0 and traj.tau[-1] == 1.0 and len(traj.tau) == 11
    np.testing.assert_allclose(np.diff(traj.tau), 0.1, rtol=1e-12)
    assert traj.q.shape == (11, 3) and traj.q[0, 1] == 0.0 and traj.q[0, 0] == 0.3
    # a tau_end that is not a multiple of dt ends the grid exactly at tau_end
    t2 = sc_gym.simulation.simulate(model, tau_end=0.25, dt=0.1)
    np.testing.assert_allclose(t2.tau, [0.0, 0.1, 0.2, 0.25], rtol=0, atol=1e-15)


def test_scenario_defaults_and_explicit_override(model):
    sc = sc_gym.load_scenario("fig6")
    traj = sc_gym.simulation.simulate(model, scenario=sc, tau_end=2.0, integrator="rk4")
    assert traj.impact == "cfm" and traj.dt == sc.control_dt and traj.hold == "zoh"
    assert traj.q[0, 0] == sc.theta0 and traj.dq[0, 0] == sc.dtheta0
    assert traj.current_limit is None  # fig6 has current_limit: null
    t2 = sc_gym.simulation.simulate(model, scenario=sc, tau_end=2.0, integrator="rk4", impact="none", dq0=[1.0], dt=0.05)
    assert t2.impact == "none" and not t2.impacts and t2.dq[0, 0] == 1.0 and t2.dt == 0.05
    ref = sc_gym.simulation.simulate(model, scenario=sc, tau_end=0.5)
    assert ref.integrator == "reference" and ref.hold == "continuous"


def test_current_limit_rules(model):
    big = lambda tau, plant: 50.0  # noqa: E731
    bare = sc_gym.simulation.simulate(model, tau_end=0.2, controller=big)
    assert np.all(bare.u == 50.0) and bare.current_limit is None
    lim = sc_gym.simulation.simulate(model, tau_end=0.2, controller=big, current_limit=20.0)
    assert np.all(lim.u == 20.0) and np.all(lim.u_cmd == 50.0)
    # a scenario that leaves current_limit out gets the rig's rating
    sc = sc_gym.load_scenario("lab_position").replace(controller=None)
    t = sc_gym.simulation.simulate(model, scenario=sc, tau_end=0.2, controller=big, impact="none")
    assert t.current_limit == model.rig.current_limit and np.all(t.u == 20.0)
    # the limited current is what drives the plant
    ref = sc_gym.simulation.simulate(model, tau_end=0.2, controller=lambda tau, p: 20.0)
    np.testing.assert_array_equal(ref.q, lim.q)


def test_omega_ref_changes_only_the_time_base():
    rig = sc_gym.load_rig()
    m1 = sc_gym.SliderCrankModel(rig)
    m2 = sc_gym.SliderCrankModel(rig, omega_ref=2 * rig.omega_1)
    a = sc_gym.simulation.simulate(m1, tau_end=2.0, dq0=[1.0], dt=0.01, integrator="reference", hold="zoh")
    b = sc_gym.simulation.simulate(m2, tau_end=4.0, dq0=[0.5], dt=0.02, integrator="reference", hold="zoh")
    np.testing.assert_allclose(b.q, a.q, atol=1e-8)


# ---------------------------------------------------------------------------------------
# bad input (docs/architecture.md)
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("field, value, words", [
    ("slider_mass", -0.03, "slider_mass"),
    ("free_slider_mass", 0.0, "free_slider_mass"),
    ("rod_length", -1.0, "rod_length"),
    ("crank_length", 0.5, "crank_length"),
    ("n_modes", -1, "n_modes"),
    ("n_modes", 1.5, "n_modes"),
    ("restitution", 1.5, "restitution"),
    ("cfm_damping", "magic", "cfm_damping"),
    ("rod_density", float("nan"), "rod_density"),
])
def test_bad_rig_fields(field, value, words):
    with pytest.raises(ConfigError, match=words) as info:
        sc_gym.load_rig(overrides={field: value})
    assert repr(value)[:4] in str(info.value) or str(value) in str(info.value)


def test_unknown_rig_field():
    with pytest.raises(ConfigError, match="unknown field"):
        sc_gym.load_rig(overrides={"crank_lenght": 0.06})


@pytest.mark.parametrize("kw, words", [
    (dict(impact="elastic"), "impact"),
    (dict(integrator="euler"), "integrator"),
    (dict(q0=[0.0, float("nan")]), "q0"),
    (dict(dq0=[float("inf")]), "dq0"),
    (dict(q0=[0, 0, 0, 0]), "q0"),
    (dict(dt=-0.1), "dt"),
    (dict(hold="continuous", integrator="rk4"), "continuous"),
    (dict(hold="foh"), "hold"),
    (dict(impact="gmb"), "x_P0"),
    (dict(impact="cfm", x_P0=0.30, side=2), "side"),
    (dict(impact="cfm", x_P0=0.40, side=-1), "penetration"),
    (dict(current_limit=-5.0), "current_limit"),
])
def test_bad_simulate_arguments(model, kw, words):
    with pytest.raises(ConfigError, match=words):
        sc_gym.simulation.simulate(model, tau_end=1.0, **kw)


def test_non_finite_current_is_rejected_and_model_stays_usable(model):
    good = sc_gym.simulation.simulate(model, tau_end=1.0, dq0=[1.0])
    with pytest.raises(ValueError, match="current"):
        sc_gym.simulation.simulate(model, tau_end=1.0, dq0=[1.0], controller=lambda tau, p: float("nan") if tau > 0.5 else 0.0)
    again = sc_gym.simulation.simulate(model, tau_end=1.0, dq0=[1.0])
    np.testing.assert_array_equal(good.q, again.q)


def test_bad_scenario_fields(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: bad\ntask: position\ntheta_star: 6.28\nside: 3\n")
    with pytest.raises(ConfigError, match="side"):
        sc_gym.load_scenario(p)
    p.write_text("name: bad\ntask: position\n")
    with pytest.raises(ConfigError, match="theta_star"):
        sc_gym.load_scenario(p)
    p.write_text("name: bad\nimpact: sticky\n")
    with pytest.raises(ConfigError, match="impact"):
        sc_gym.load_scenario(p)
    with pytest.raises(ConfigError, match="not found"):
        sc_gym.load_scenario("no_such_scenario")


def test_configs_load_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert sc_gym.load_rig().n_modes == 2
    assert sc_gym.load_scenario("lab").name == "lab_position"
    assert sc_gym.load_scenario("paper", task="speed").name == "paper_speed"
    assert set(sc_gym.scenario_names()) >= {"fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "lab_position",
                                            "lab_speed", "paper_position", "paper_speed"}


@pytest.mark.parametrize("name", ["fig4", "fig5", "fig7", "fig8"])
def test_rk4_matches_reference_on_controlled_figure_scenarios(model, name):
    """docs/simulation.md accuracy contract over the controlled figure scenarios (their controllers from the
    scenario, hold zoh in both), including fig5/fig8's violent stabilizer switch."""
    sc = sc_gym.load_scenario(name)
    ref = sc_gym.simulation.simulate(model, scenario=sc, hold="zoh")
    fast = sc_gym.simulation.simulate(model, scenario=sc, integrator="rk4")
    assert ref.integrator == "reference" and fast.hold == "zoh" and np.abs(ref.u).max() > 0
    _compare(ref, fast, model.rig.rod_length)
