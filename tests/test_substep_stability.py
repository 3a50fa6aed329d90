"""The RK4 sub-step follows the highest bending mode (docs/simulation.md): mode n runs at n^2 rad/tau,
RK4 is stable on the imaginary axis for |h w| <= 2 sqrt(2), and a run keeps h w_n <= RK4_STABLE_HW."""

import gymnasium as gym
import numpy as np
import pytest

import sc_gym
from sc_gym.env.single import ENV_SUBSTEP
from sc_gym.physics.dynamics import RK4_STABLE_HW, max_stable_substep, resolve_substep
from sc_gym.wrappers import ResidualWrapper


def _model(n):
    return sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"n_modes": n}))


def test_margin_is_inside_rk4s_stability_interval():
    """|R(i h w)| of RK4 (R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24) is <= 1 at the margin, > 1 past 2 sqrt(2)."""
    R = lambda z: 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24  # noqa: E731
    assert abs(R(1j * RK4_STABLE_HW)) <= 1.0
    assert abs(R(1j * 2.83)) > 1.0


@pytest.mark.parametrize("n", [1, 2, 12, 13, 16])
def test_bound_is_the_highest_modes(n):
    """omega_n / omega_1 = n^2 for the pinned-pinned rod: the bound is RK4_STABLE_HW / n^2 tau."""
    assert max_stable_substep(_model(n)) == pytest.approx(RK4_STABLE_HW / n**2, rel=1e-12)


def test_rigid_rod_has_no_bound():
    assert max_stable_substep(_model(0)) == np.inf


@pytest.mark.parametrize("n", [0, 2, 12])
def test_default_substep_unchanged_up_to_12_modes(n):
    """Where 1/60 tau is already stable the env's sub-step is exactly the old default (bit for bit)."""
    assert resolve_substep(_model(n), None, ENV_SUBSTEP) == ENV_SUBSTEP
    env = gym.make("SliderCrankImpact-v1", rig={"n_modes": n})
    assert env.unwrapped.spec_.substep == ENV_SUBSTEP


def _first_steps(substep, n_steps=500):
    env = ResidualWrapper(gym.make("SliderCrankImpact-v1", rig={"n_modes": 16}, substep=substep))
    env.reset(seed=0)
    out = []
    for _ in range(n_steps):
        _, _, terminated, _, info = env.step(np.zeros(1))
        assert not terminated
        out.append((info["tracking_error"], info["G_norm"]))
    return np.array(out)


def test_sixteen_modes_integrate_stably_under_the_default_base():
    """n_modes = 16: with 1/60 tau the 16th mode (256 rad/tau, h w = 4.3) diverged numerically at
    step 3.  The resolved sub-step (2.5/256 tau) runs and agrees with a 10x finer integration over the
    first 500 steps (tracking error to 1e-3 rad of its 9e-3 rad range, ||G|| to 1e-4 m; measured
    2.2e-4 rad and 1.4e-5 m), so the run is converged, not a numerical artefact."""
    a, fine = _first_steps(None), _first_steps(0.001)
    assert np.max(np.abs(a[:, 0] - fine[:, 0])) <= 1e-3
    assert np.max(np.abs(a[:, 1] - fine[:, 1])) <= 1e-4


def test_many_modes_conserve_energy_with_the_resolved_substep():
    """simulate's 0.005 tau is past the bound from n = 23 on; at n = 24 free motion without friction
    keeps its energy with the resolved sub-step (2.5/576 tau)."""
    model = sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"n_modes": 24, "viscous_friction": 0.0}))
    traj = sc_gym.simulate(model, tau_end=5.0, dq0=[1.0], integrator="rk4", dt=0.05)
    E = traj.energy(model)
    assert np.all(np.isfinite(E))
    assert np.max(np.abs(E - E[0])) / E[0] <= 1e-6


@pytest.mark.parametrize("where", ["env", "simulate"])
def test_a_substep_past_the_bound_is_refused(where):
    with pytest.raises(sc_gym.ConfigError, match=r"substep = 0\.0166.*unstable for mode 16.*must be <= 0\.009766 tau"):
        if where == "env":
            gym.make("SliderCrankImpact-v1", rig={"n_modes": 16}, substep=1 / 60)
        else:
            sc_gym.simulate(_model(16), tau_end=1.0, integrator="rk4", substep=1 / 60)


def test_nonfinite_message_says_why():
    """The hint of a non-finite state names the deflection, the crank speed and the sub-step's
    stability; past 0.1 l it names the model's own divergence."""
    from sc_gym.simulation.integrate_common import nonfinite_hint

    model = _model(2)
    y = np.zeros(2 * model.n_q + 3)
    y[1], y[model.n_q] = 0.06, 3.0  # g_1 = 0.2 l, theta' = 3 rad/tau
    msg = nonfinite_hint(model, y, 1 / 60)
    assert "||G||/l = 0.2" in msg and "theta' = 3 rad/tau" in msg
    assert "within the stability bound 0.625 tau of mode 2" in msg and "the model itself diverges" in msg
