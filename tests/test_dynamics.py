"""The reduced model against independent ground truth (docs/model.md)."""

import math

import numpy as np
import pytest
from scipy.optimize import approx_fprime

import sc_gym
from lagrange_reference import dae_accelerations, full_equations


def _model(**over):
    return sc_gym.SliderCrankModel(sc_gym.load_rig(overrides=over or None))


def _random_state(rng, n):
    q = np.r_[rng.uniform(-np.pi, np.pi), rng.normal(0.0, 5e-3, n)]
    qd = np.r_[rng.normal(0.0, 150.0), rng.normal(0.0, 1.0, n)]
    return q, qd


@pytest.mark.parametrize("n", [0, 1, 2, 4])
def test_partitioning_matches_augmented_dae(n):
    """Co-ordinate partitioning (eq. 5/17) == the (n+3)x(n+3) system of eq. (3) solved directly,
    with M and N of eq. (3) derived independently (SymPy Lagrange + quadrature)."""
    rig = sc_gym.load_rig(overrides={"n_modes": n, "structural_damping": 0.02})
    model = sc_gym.SliderCrankModel(rig)
    rng = np.random.default_rng(100 + n)
    worst = 0.0
    for _ in range(100):
        q, qd = _random_state(rng, n)
        U, F = rng.normal(0, 5.0), rng.normal(0, 200.0)
        ours = model.accel(q, qd, U, F)
        dae = dae_accelerations(rig, q, qd, U, F)
        worst = max(worst, np.linalg.norm(ours - dae) / np.linalg.norm(dae))
        # the model's own augmented system of eq. (3) gives the same accelerations
        A, rhs = model.augmented_system(q, qd, U, F)
        own = np.linalg.solve(A, rhs)[1 : n + 2]
        assert np.linalg.norm(own - dae) <= 1e-9 * np.linalg.norm(dae)
    assert worst <= 1e-9


def test_mass_matrix_matches_independent_lagrangian():
    """M_hat = S^T M S with M from the independent derivation."""
    rig = sc_gym.load_rig()
    model = sc_gym.SliderCrankModel(rig)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q, qd = _random_state(rng, 2)
        M, _, phi, _ = full_equations(rig, q, qd)
        phi_th = rig.crank_length * math.cos(q[0]) / (rig.rod_length * math.cos(phi))
        S = np.zeros((4, 3))
        S[0, 0] = phi_th
        S[1:, :] = np.eye(3)
        np.testing.assert_allclose(model.M_hat(q), S.T @ M @ S, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("theta", [0.0, 2 * np.pi])
def test_spot_values_at_dead_centre(theta):
    """docs/model.md: at theta = 0 (or 2 pi), g = 0: M_gg = (rhoA l/2) I, M_theta,g_i = rhoA r l/(i pi)."""
    model = _model(n_modes=4)
    rig = model.rig
    M = model.M_hat(np.r_[theta, np.zeros(4)])
    np.testing.assert_allclose(M[1:, 1:], 0.5 * rig.rho_A * rig.rod_length * np.eye(4), rtol=1e-14, atol=1e-18)
    i = np.arange(1, 5)
    np.testing.assert_allclose(M[0, 1:], rig.rho_A * rig.crank_length * rig.rod_length / (i * np.pi), rtol=1e-12)


def _rigid_inertia(rig, th):
    """Closed-form generalised inertia of the rigid slider-crank about the crank axis."""
    r, l = rig.crank_length, rig.rod_length
    m_rod = rig.rho_A * l
    phi = math.asin(r * math.sin(th) / l)
    phi_th = r * math.cos(th) / (l * math.cos(phi))
    # rod centre G = A + (l/2) e1; dG/dtheta
    dG = np.array([-r * math.sin(th), r * math.cos(th)]) + 0.5 * l * phi_th * np.array([-math.sin(phi), -math.cos(phi)])
    dxB = -r * math.sin(th) - l * math.sin(phi) * phi_th
    return rig.crank_inertia + m_rod * dG @ dG + m_rod * l * l / 12.0 * phi_th**2 + rig.slider_mass * dxB**2


def test_rigid_limit_equals_closed_form_slider_crank():
    """n_modes = 0: M_hat = J_eq(theta) and N_hat = 1/2 J_eq'(theta) thetadot^2 + B_m thetadot."""
    model = _model(n_modes=0)
    rig = model.rig
    for th in np.linspace(-3.0, 3.0, 25):
        J = _rigid_inertia(rig, th)
        assert model.M_hat([th])[0, 0] == pytest.approx(J, rel=1e-12)
        dJ = (_rigid_inertia(rig, th + 1e-6) - _rigid_inertia(rig, th - 1e-6)) / 2e-6
        thd = 37.0
        expected = 0.5 * dJ * thd**2 + rig.viscous_friction * thd
        assert model.N_hat([th], [thd])[0] == pytest.approx(expected, rel=1e-7)


@pytest.mark.parametrize("n", [2, 4])
@pytest.mark.parametrize("theta", [0.0, 1.0, np.pi, 4.0])
def test_zero_dynamics_eigenvalues(n, theta):
    """Crank clamped at rest: the modes oscillate at +-j i^2 in tau units (docs/model.md)."""
    model = _model(n_modes=n)
    w = model.omega_ref

    def N_g(g):
        return model.N_hat(np.r_[theta, g], np.zeros(n + 1))[1:]

    Kg = np.array([approx_fprime(np.zeros(n), lambda g, i=i: N_g(g)[i], 1e-9) for i in range(n)])
    Mgg = model.M_hat(np.r_[theta, np.zeros(n)])[1:, 1:]
    lam2 = np.linalg.eigvals(-np.linalg.solve(Mgg, Kg)) / w**2
    eig = np.sort(np.sqrt(-lam2.real))
    np.testing.assert_allclose(eig, np.arange(1, n + 1) ** 2, rtol=1e-6)


def test_modal_frequencies_and_omega_1():
    rig = sc_gym.load_rig()
    assert rig.rho_A == pytest.approx(0.0785, rel=1e-12)
    assert rig.EI == pytest.approx(0.0416667, rel=1e-6)
    assert rig.omega_1 == pytest.approx(79.894, abs=5e-4)
    np.testing.assert_allclose(rig.modal_frequencies, rig.omega_1 * np.array([1.0, 4.0]), rtol=1e-12)
    assert rig.P_cr == pytest.approx(math.pi**2 * rig.EI / rig.rod_length**2, rel=1e-14)


def test_omega_ref_sets_time_base():
    rig = sc_gym.load_rig()
    m = sc_gym.SliderCrankModel(rig, omega_ref=50.0)
    assert m.omega_ref == 50.0
    with pytest.raises(ValueError, match="omega_ref"):
        sc_gym.SliderCrankModel(rig, omega_ref=-1.0)
