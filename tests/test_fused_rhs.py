"""The fused right-hand side (``sc_gym.physics.fused_rhs``) against the matrix form it replaces in the hot
path: Mhat, Nhat, J_B (``terms.reduced_terms``) and the pivoted solve (``terms.solve_accel``), an
independent formulation of the same equations (eq. 17), at random states of rigs with 0-4 modes,
with gravity, and in a CFM contact; and the per-step figures built on it (the validity ratio, the
VSC's theta'' = bq U - cn)."""

import numpy as np
import pytest

from baselines import vsc_kernels as F
from sc_gym.physics import kernels as kern
from sc_gym.physics.validity import axial_ratio, axial_ratio_state
from sc_gym.physics.dynamics import SliderCrankModel
from sc_gym.physics.fused_rhs import rhs_free, rk4_free
from sc_gym.physics.params import load_rig
from sc_gym.physics.terms import OMEGA_, accel

RIGS = [{}, {"n_modes": 0}, {"n_modes": 1}, {"n_modes": 4}, {"gravity": 9.81}]


def _states(model, rng, count=100):
    k = model.n_modes + 1
    for _ in range(count):
        y = np.zeros(2 * k + 3)
        y[0] = rng.uniform(-np.pi, 3 * np.pi)
        y[1:k] = rng.normal(scale=2e-3, size=k - 1)
        y[k] = rng.normal(scale=0.5)
        y[k + 1:2 * k] = rng.normal(scale=2e-2, size=k - 1)
        y[2 * k] = rng.uniform(0.2, 0.4)
        y[2 * k + 1] = rng.normal(scale=0.1)
        yield y, float(rng.normal(scale=10.0))


@pytest.mark.parametrize("over", RIGS, ids=[str(o) or "default" for o in RIGS])
def test_fused_rhs_equals_the_matrix_form(over):
    model = SliderCrankModel(load_rig(overrides=over))
    km = model.kernel_args
    k = model.n_modes + 1
    om = km.prm[OMEGA_]
    rng = np.random.default_rng(11)
    worst = 0.0
    for y, U in _states(model, rng):
        for side, active, K, mu in ((1.0, False, 0.0, 0.0), (-1.0, True, 3e7, 2e5), (1.0, True, 3e7, 2e5)):
            dy = np.empty_like(y)
            F_fused = rhs_free(y, U, side, active, K, mu, *km, dy)
            F_ref = kern.contact_force(y, side, K, mu, km.prm, k) if active else 0.0
            qdd = np.empty(k)
            accel(y[:k].copy(), om * y[k:2 * k], U, -side * F_ref, km, qdd)
            assert F_fused == pytest.approx(F_ref, rel=1e-12, abs=1e-9)
            np.testing.assert_array_equal(dy[:k], y[k:2 * k])
            scale = np.abs(qdd).max()
            worst = max(worst, np.abs(dy[k:2 * k] * om * om - qdd).max() / scale)
            assert dy[2 * k] == y[2 * k + 1]
            assert dy[2 * k + 1] == pytest.approx(side * F_ref / (km.prm[kern.MP_] * om * om), rel=1e-12, abs=1e-300)
    assert worst < 1e-12, worst


def test_rk4_step_dispatches_to_the_fused_form_and_keeps_the_matrix_form_for_axial_stiffening():
    rng = np.random.default_rng(5)
    for axial in (False, True):
        model = SliderCrankModel(load_rig(overrides={"axial_stiffening": axial}))
        km = model.kernel_args
        ny = 2 * (model.n_modes + 1) + 3
        for y, U in _states(model, rng, 10):
            y1, y2 = np.empty(ny), np.empty(ny)
            s1, s2 = np.empty((4, ny + 1)), np.empty((4, ny + 1))
            kern.rk4_step(y, 0.3, 1 / 60, U, 1.0, False, 0.0, 0.0, km, y1, s1)
            rk4_free(y, 0.3, 1 / 60, U, 1.0, False, 0.0, 0.0, *km, y2, s2, np.empty((4, ny)), np.empty(ny))
            if not axial:
                np.testing.assert_array_equal(y1, y2)
                np.testing.assert_array_equal(s1, s2)
            else:  # the geometric stiffness changes the modal rows, not the rigid kinematics
                assert np.abs(y1[1:model.n_q] - y2[1:model.n_q]).max() > 0.0


@pytest.mark.parametrize("axial", [False, True])
def test_axial_ratio_of_the_state_equals_the_matrix_form(axial):
    model = SliderCrankModel(load_rig(overrides={"axial_stiffening": axial}))
    km = model.kernel_args
    k = model.n_modes + 1
    rng = np.random.default_rng(2)
    checked = 0
    for y, U in _states(model, rng, 60):
        for active in (False, True):
            K, mu, side = 3e7, 2e5, 1.0
            F = kern.contact_force(y, side, K, mu, km.prm, k) if active else 0.0
            ref = axial_ratio(y, U, F, side, km)
            got = axial_ratio_state(y, U, side, active, K, mu, *km, np.empty(2 * k + 3))
            assert got == pytest.approx(ref, rel=1e-10, abs=1e-14)
            checked += ref > 0
    assert checked > 10  # compressive states were met


def test_vsc_theta_terms_equal_the_matrix_form():
    """bq and cn of theta'' = bq U - cn (the VSC's model terms) from the fused right-hand side
    equal A1 Qhat and A1 Nhat from the matrix form (the axial-stiffening branch of theta_terms,
    which the stiffened model takes, computes exactly that)."""
    model = SliderCrankModel(load_rig())
    km = model.kernel_args
    k = model.n_modes + 1
    om = km.prm[OMEGA_]
    rng = np.random.default_rng(8)
    for y, _ in _states(model, rng, 50):
        q, dq = y[:k].copy(), y[k:2 * k].copy()
        bq, cn = F.theta_terms(q, dq, k, om, km)
        qdd0, qdd1 = np.empty(k), np.empty(k)
        accel(q, om * dq, 0.0, 0.0, km, qdd0)
        accel(q, om * dq, 1.0, 0.0, km, qdd1)
        # theta'' is affine in U; solve_accel's pivoted elimination gives A1 (Qhat U - Nhat)
        assert bq == pytest.approx((qdd1[0] - qdd0[0]) / om**2, rel=1e-11)
        assert cn == pytest.approx(-qdd0[0] / om**2, rel=1e-11, abs=1e-12 * abs(bq))
