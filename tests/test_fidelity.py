"""Model fidelity (docs/fidelity.md): axial-force geometric stiffening, prescribed crank motion and the
validity monitor, each against an independent ground truth (closed forms, a Newton-Euler
computation of rigid rod segments, the SymPy derivation of tests/lagrange_reference.py, energy
and work balances)."""

import math

import numpy as np
import pytest
from scipy.interpolate import BPoly

import sc_gym
from sc_gym import ConfigError
from sc_gym.physics import fidelity
from sc_gym.physics.fidelity import axial_force, geometric_stiffness, ramp_profile

import lagrange_reference as ref

RNG = np.random.default_rng(20240611)


@pytest.fixture(scope="module")
def rig():
    return sc_gym.load_rig()


@pytest.fixture(scope="module")
def model(rig):
    return sc_gym.SliderCrankModel(rig)


@pytest.fixture(scope="module")
def stiff(rig):
    return sc_gym.SliderCrankModel(rig.replace(axial_stiffening=True))


def _random_state(n, rng):
    q = np.concatenate([[rng.uniform(-math.pi, math.pi)], rng.normal(0, 3e-3, n)])
    qd = np.concatenate([[rng.uniform(-150, 150)], rng.normal(0, 0.3, n)])
    return q, qd


# ----------------------------------------------------------------------------------------
# axial_stiffening = false is the paper's model, unchanged
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_modes", [0, 1, 3])
def test_flag_false_equals_independent_lagrange_reference(rig, n_modes):
    r = rig.replace(n_modes=n_modes, axial_stiffening=False)
    m = sc_gym.SliderCrankModel(r)
    rng = np.random.default_rng(7 + n_modes)
    for _ in range(4):
        q, qd = _random_state(n_modes, rng)
        U, F = rng.uniform(-2, 2), rng.uniform(-5, 5)
        want = ref.dae_accelerations(r, q, qd, U=U, F_Bx=F)
        got = m.accel(q, qd, U, F)
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * np.max(np.abs(want)))


def test_flag_false_simulate_identical_to_default_rig(rig, model):
    assert rig.axial_stiffening is False  # the shipped default is the paper's model
    explicit = sc_gym.SliderCrankModel(sc_gym.load_rig(overrides={"axial_stiffening": False}))
    sc = sc_gym.load_scenario("fig6")
    for integ in ("rk4", "reference"):
        a = sc_gym.simulation.simulate(model, scenario=sc, integrator=integ, tau_end=6.0)
        b = sc_gym.simulation.simulate(explicit, scenario=sc, integrator=integ, tau_end=6.0)
        for name in ("q", "dq", "F", "x_P", "v_P", "axial_load_ratio"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
        assert [e.impulse for e in a.impacts] == [e.impulse for e in b.impacts]


def test_flag_true_changes_only_the_g_rows_by_the_geometric_stiffness(rig, model, stiff):
    """accel with the flag = the solve of [Mhat + K_G[N_1] g e_theta^T] qdd = rhs - K_G[N_0] g,
    built here from the public Mhat, Nhat and the K_G matrices (thetadd-affine N)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd = _random_state(rig.n_modes, rng)
        U, F = rng.uniform(-1, 1), rng.uniform(-3, 3)
        M, N, JB = model.M_hat(q), model.N_hat(q, qd), model.J_B(q)
        g = q[1:]
        K0 = geometric_stiffness(model, q[0], qd[0], 0.0, F)
        K1 = geometric_stiffness(model, q[0], qd[0], 1.0, F) - K0
        A = M.copy()
        A[1:, 0] += K1 @ g
        b = -N + JB * F + model.Q_hat() * U
        b[1:] -= K0 @ g
        want = np.linalg.solve(A, b)
        got = stiff.accel(q, qd, U, F)
        assert np.allclose(got, want, rtol=1e-11, atol=1e-11 * np.abs(want).max())
        # consistency: the g-rows hold with K_G of the *solved* thetadd
        KG = geometric_stiffness(model, q[0], qd[0], got[0], F)
        terms = [M[1:] @ got, N[1:], KG @ g]
        scale = max(np.abs(t).max() for t in terms)
        assert np.allclose(sum(terms), 0.0, atol=1e-10 * scale)
        # Mhat itself stays the symmetric inertia
        assert np.array_equal(stiff.M_hat(q), model.M_hat(q))


# ----------------------------------------------------------------------------------------
# the axial force and its effect: ground truths of docs/fidelity.md
# ----------------------------------------------------------------------------------------
def test_geometric_integrals_closed_form_vs_quadrature(rig):
    m = sc_gym.SliderCrankModel(rig.replace(n_modes=4))
    D = fidelity.geometric_integrals(m)
    l = rig.rod_length
    x, wq = np.polynomial.legendre.leggauss(80)
    x = 0.5 * l * (x + 1)
    wq = 0.5 * l * wq
    i = np.arange(1, 5)[:, None]
    dpsi = (i * np.pi / l) * np.cos(i * np.pi * x[None, :] / l)
    for p in range(3):
        want = (dpsi * wq * x**p) @ dpsi.T
        assert np.allclose(D[p], want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("theta", [0.0, math.pi])
def test_mode_frequencies_under_constant_compressive_load(rig, theta):
    """Crank held (theta fixed, theta' = theta'' = 0) at a dead centre, a constant x-force P
    pushing B towards A: mode i's frequency is omega_i sqrt(1 - P / (i^2 P_cr)) (exact for the
    sine modes); tension (P < 0) raises it; without the flag it stays omega_i."""
    n = 3
    for flag in (True, False):
        m = sc_gym.SliderCrankModel(rig.replace(n_modes=n, axial_stiffening=flag))
        omega = rig.replace(n_modes=n).modal_frequencies
        for frac in (0.3, 0.8, -0.5):
            P = frac * rig.P_cr
            # B lies on the +x side of A at both dead centres, so "towards A" is -x
            F_Bx = -P
            q0 = np.zeros(n + 1)
            q0[0] = theta
            J = np.empty((n, n))
            h = 1e-4
            for j in range(n):
                dq = np.zeros(n + 1)
                dq[1 + j] = h
                ap, _ = m.accel_prescribed(q0 + dq, np.zeros(n + 1), 0.0, F_Bx)
                am, _ = m.accel_prescribed(q0 - dq, np.zeros(n + 1), 0.0, F_Bx)
                J[:, j] = (ap[1:] - am[1:]) / (2 * h)
            w2 = np.sort(np.linalg.eigvals(-J).real)
            i = np.arange(1, n + 1)
            want = omega**2 * (1 - P / (i**2 * rig.P_cr)) if flag else omega**2
            assert np.allclose(w2, np.sort(want), rtol=1e-8), (flag, frac, w2, want)


def test_centrifugal_tension_of_uniformly_rotating_rod(rig, model):
    """Closed form: the crank turning uniformly (thetadd = 0) through dead centre theta = 0.
    The rod then turns at phidot = r thetadot / l (its centrifugal tension is that of a rod
    spinning about B, rhoA phidot^2 (l^2 - x^2)/2), crank pin A's centripetal acceleration
    r thetadot^2 points along the rod towards O (the rod beyond x carries rhoA r thetadot^2 (l - x))
    and slider B decelerates at -r thetadot^2 (1 + r/l), pulling with m_B r thetadot^2 (1 + r/l)."""
    r, l, rA, mB = rig.crank_length, rig.rod_length, rig.rho_A, rig.slider_mass
    x = np.linspace(0, l, 7)
    for thd in (20.0, 80.0, 160.0):
        N = axial_force(model, x, 0.0, thd, 0.0, 0.0)
        phid = r * thd / l
        want = rA * phid**2 * (l**2 - x**2) / 2 + rA * r * thd**2 * (l - x) + mB * r * thd**2 * (1 + r / l)
        assert np.allclose(N, want, rtol=1e-13)
        # the same, spinning the other way
        assert np.allclose(axial_force(model, x, 0.0, -thd, 0.0, 0.0), want, rtol=1e-13)
    # a compressive x-force on B adds to it uniformly at a dead centre (the rod lies along x)
    N = axial_force(model, x, 0.0, 80.0, 0.0, -2.0)
    assert np.allclose(N - axial_force(model, x, 0.0, 80.0, 0.0, 0.0), -2.0)


def _newton_euler_axial_force(rig, theta, thd, thdd, F_Bx, cuts, n_seg=2000):
    """Independent ground truth: the rigid rod as n_seg rigid segments (point masses at their
    centres), accelerations by a 6th-order finite-difference stencil of the exact constrained
    positions along theta(t) = theta + thd t + thdd t^2/2, the pin force at B from slider B's
    x-balance and the rod's moment balance about A (2x2 solve in x, y), and N at a cut from
    Newton's law for the segments beyond it, projected on the chord."""
    r, l, rA, mB, grav = rig.crank_length, rig.rod_length, rig.rho_A, rig.slider_mass, rig.gravity
    dx = l / n_seg
    s = (np.arange(n_seg) + 0.5) * dx

    def positions(t):
        th = theta + thd * t + 0.5 * thdd * t * t
        A = np.array([r * math.cos(th), r * math.sin(th)])
        B = np.array([r * math.cos(th) + math.sqrt(l * l - (r * math.sin(th)) ** 2), 0.0])
        u = (B - A) / l
        return A, B, A[None, :] + s[:, None] * u[None, :]

    h = 2e-4
    cst = {-3: -1 / 90, -2: 3 / 20, -1: -3 / 2, 0: 49 / 18, 1: -3 / 2, 2: 3 / 20, 3: -1 / 90}
    acc_pts = np.zeros((n_seg, 2))
    acc_B = np.zeros(2)
    for kk, cc in cst.items():
        A_, B_, P_ = positions(kk * h)
        acc_pts -= cc * P_  # 2nd derivative stencil coefficients (sign: -f'' ~ sum c f)
        acc_B -= cc * B_
    acc_pts /= h * h
    acc_B /= h * h
    A0, B0, P0 = positions(0.0)
    mseg = rA * dx
    fg = np.array([0.0, -grav * mseg])
    # slider: m_B a_Bx = F_Bx - F_B,x  (F_B: force of the slider on the rod)
    FBx_comp = F_Bx - mB * acc_B[0]
    # rod moments about A: sum (P - A) x m a = (B - A) x F_B + sum (P - A) x f_g
    rel = P0 - A0
    Mreq = np.sum(rel[:, 0] * mseg * acc_pts[:, 1] - rel[:, 1] * mseg * acc_pts[:, 0])
    Mreq -= np.sum(rel[:, 0] * fg[1] - rel[:, 1] * fg[0])
    d = B0 - A0
    # unknown F_B = (fx, fy): fx = FBx_comp; d_x fy - d_y fx = Mreq
    fx = FBx_comp
    fy = (Mreq + d[1] * fx) / d[0]
    FB = np.array([fx, fy])
    e1 = d / l
    out = []
    for xc in cuts:
        sel = s > xc
        # Newton for the part beyond the cut: T + F_B + sum f_g = sum m a; N = -T . e1
        T = np.sum(mseg * acc_pts[sel], axis=0) - FB - fg * np.count_nonzero(sel)
        out.append(-float(T @ e1))
    return np.array(out)


@pytest.mark.parametrize("gravity", [0.0, 9.81])
def test_axial_force_vs_newton_euler_of_rigid_segments(rig, gravity):
    r = rig.replace(gravity=gravity)
    m = sc_gym.SliderCrankModel(r)
    rng = np.random.default_rng(11)
    l = r.rod_length
    # cuts at segment boundaries (the segment sums are then exact partitions)
    cuts = np.array([0.0, 0.25, 0.5, 0.75, 0.999]) * l
    cuts = np.round(cuts / (l / 2000)) * (l / 2000)
    for _ in range(5):
        th = rng.uniform(-math.pi, math.pi)
        thd = rng.uniform(-150, 150)
        thdd = rng.uniform(-2e4, 2e4)
        F = rng.uniform(-3, 3)
        want = _newton_euler_axial_force(r, th, thd, thdd, F, cuts)
        got = axial_force(m, cuts, th, thd, thdd, F)
        scale = np.abs(want).max()
        assert np.allclose(got, want, rtol=0, atol=1e-6 * scale), (got, want)


# ----------------------------------------------------------------------------------------
# prescribed crank motion
# ----------------------------------------------------------------------------------------
def _free_motion_profile(m, tau_end, dtheta0):
    """theta(tau) of a free-motion reference run as a quintic Hermite interpolant
    (theta, theta', theta'' at fine samples; theta'' from the model's acceleration solve)."""
    fr = sc_gym.simulation.simulate(m, tau_end=tau_end, dq0=[dtheta0], integrator="reference", dt=0.0025)
    w = m.omega_ref
    thpp = np.array([m.accel(q, w * dq)[0] / w**2 for q, dq in zip(fr.q, fr.dq)])
    bp = BPoly.from_derivatives(fr.tau, np.stack([fr.q[:, 0], fr.dq[:, 0], thpp], axis=1))
    d1, d2 = bp.derivative(1), bp.derivative(2)
    return fr, (lambda t: (float(bp(t)), float(d1(t)), float(d2(t))))


@pytest.mark.parametrize("flag", [False, True])
def test_profile_of_free_motion_needs_no_current_and_reproduces_g(rig, flag):
    m = sc_gym.SliderCrankModel(rig.replace(axial_stiffening=flag))
    fr, f = _free_motion_profile(m, 8.0, 0.4)
    for integ in ("reference", "rk4"):
        tr = sc_gym.simulation.simulate(m, tau_end=8.0, theta_profile=f, integrator=integ, dt=0.02)
        frs = fr.q[::8]
        assert np.allclose(tr.tau, fr.tau[::8])
        # theta follows f exactly at the samples
        assert np.array_equal(tr.q[:, 0], np.array([f(t)[0] for t in tr.tau]))
        assert np.max(np.abs(tr.g - frs[:, 1:])) <= 1e-6 * rig.rod_length
        # the current a free motion takes: none (scale: the ramp's ~0.3 A)
        assert np.max(np.abs(tr.u)) < 1e-7, np.max(np.abs(tr.u))
        assert np.array_equal(tr.u, tr.u_cmd)


def test_constant_speed_profile_energy_delivered_by_motor(rig, model):
    """theta' = 0.5 constant from tau = 0 (g = 0): the work of K_t U (minus friction) equals the
    change of the mechanism's energy, at every sample (flag false: the model conserves energy)."""
    Om = 0.5
    f = lambda t: (0.3 + Om * t, Om, 0.0)  # noqa: E731
    tr = sc_gym.simulation.simulate(model, tau_end=10.0, theta_profile=f, integrator="reference", dt=0.005)
    w = model.omega_ref
    E = tr.energy(model)
    # power in W = K_t U thetadot - B_m thetadot^2 per tau: divide by omega
    p = (rig.torque_constant * tr.u * w * tr.dq[:, 0] - rig.viscous_friction * (w * tr.dq[:, 0]) ** 2) / w
    from scipy.integrate import cumulative_simpson

    W = cumulative_simpson(p, x=tr.tau, initial=0.0)
    dE = E - E[0]
    assert np.max(np.abs(dE)) > 1e-4  # the rod really vibrates and exchanges energy
    assert np.max(np.abs(W - dE)) < 1e-6 * np.max(np.abs(dE)) + 1e-12
    assert np.max(np.abs(tr.u)) > 0.01


@pytest.mark.parametrize("flag", [False, True])
def test_ramp_rk4_agrees_with_reference(rig, flag):
    """docs/simulation.md accuracy contract for theta_profile runs (the cross-check ramp, 20 tau)."""
    m = sc_gym.SliderCrankModel(rig.replace(axial_stiffening=flag))
    f = ramp_profile(0.25, 5.0)
    a = sc_gym.simulation.simulate(m, tau_end=20.0, theta_profile=f, integrator="rk4")
    b = sc_gym.simulation.simulate(m, tau_end=20.0, theta_profile=f, integrator="reference")
    assert np.max(np.abs(a.q[:, 0] - b.q[:, 0])) <= 1e-6
    assert np.max(np.abs(a.dq[:, 0] - b.dq[:, 0])) <= 1e-6
    assert np.max(np.abs(a.g - b.g)) <= 1e-6 * rig.rod_length
    assert np.max(np.abs(a.u - b.u)) <= 1e-6 * np.max(np.abs(b.u))
    assert np.max(np.abs(b.g[:, 0])) > 1e-3  # a real deflection


@pytest.mark.parametrize("impact", ["gmb", "cfm"])
def test_profile_with_impact(rig, model, impact):
    """The crank is driven at constant speed through an impact on P: the drive takes it, the
    crank keeps its motion, P rebounds (GMB: H = (1 + r_e) m_P xi_dot^-, xi_dot^+ = -r_e xi_dot^-)
    and both integrators agree."""
    f = lambda t: (0.1 * t, 0.1, 0.0)  # noqa: E731
    kw = dict(tau_end=20.0, theta_profile=f, impact=impact, x_P0=0.30, side=-1)
    a = sc_gym.simulation.simulate(model, integrator="rk4", **kw)
    b = sc_gym.simulation.simulate(model, integrator="reference", **kw)
    assert len(a.impacts) == len(b.impacts) >= 1
    for ea, eb in zip(a.impacts, b.impacts):
        assert abs(ea.tau_start - eb.tau_start) < 1e-6
        assert abs(ea.impulse - eb.impulse) < 1e-6 * abs(eb.impulse)
    e = b.impacts[0]
    if impact == "gmb":
        assert e.impulse == pytest.approx((1 + rig.restitution) * rig.free_slider_mass * e.xi_dot_in, rel=1e-12)
        assert e.xi_dot_out == pytest.approx(-rig.restitution * e.xi_dot_in, rel=1e-9)
    assert np.array_equal(a.q[:, 0], b.q[:, 0])
    assert np.max(np.abs(a.g - b.g)) <= 1e-6 * rig.rod_length


def test_profile_argument_checks(model):
    f = ramp_profile()
    with pytest.raises(ConfigError, match="controller"):
        sc_gym.simulation.simulate(model, tau_end=1.0, theta_profile=f, controller=lambda t, p: 0.0)
    with pytest.raises(ConfigError, match="q0"):
        sc_gym.simulation.simulate(model, tau_end=1.0, theta_profile=f, q0=[0.5])
    with pytest.raises(ConfigError, match="three numbers"):
        sc_gym.simulation.simulate(model, tau_end=1.0, theta_profile=lambda t: (t, 1.0))
    with pytest.raises(ConfigError, match="callable"):
        sc_gym.simulation.simulate(model, tau_end=1.0, theta_profile=3.0)
    # a scenario's controller gives way to the profile
    sc = sc_gym.load_scenario("lab")
    tr = sc_gym.simulation.simulate(model, scenario=sc, tau_end=1.0, impact="none",
                         theta_profile=lambda t: (math.pi + 0.01 * t * t, 0.02 * t, 0.02))
    assert tr.q[0, 0] == math.pi and tr.xc.shape[1] == 0


# ----------------------------------------------------------------------------------------
# validity figures
# ----------------------------------------------------------------------------------------
def test_validity_static_axial_load_analytic(rig, model):
    """A static compressive force P on B at a dead centre: ratio = P / P_cr exactly; a static
    pull: 0."""
    for P in (0.5, 2.0, 7.0):
        for theta in (0.0, math.pi):
            q = np.array([theta, 0.0, 0.0])
            r = fidelity.axial_load_ratio(model, q, np.zeros(3), F=P, side=1, ddtheta=0.0)
            assert r == pytest.approx(P / rig.P_cr, rel=1e-13)
            assert fidelity.axial_load_ratio(model, q, np.zeros(3), F=P, side=-1, ddtheta=0.0) == 0.0


def test_validity_in_trajectory_static_gravity_load(rig):
    """Crank held at theta = pi/2 under gravity: the rod leans at phi = asin(r/l), slider B takes
    no x-force, so N(x) = rhoA g sin(phi) (l/2 - x) and the largest compression (at B) is
    rhoA g l sin(phi) / 2; every sample of the Trajectory carries it."""
    r = rig.replace(gravity=9.81)
    m = sc_gym.SliderCrankModel(r)
    tr = sc_gym.simulation.simulate(m, tau_end=2.0, theta_profile=lambda t: (math.pi / 2, 0.0, 0.0), integrator="rk4")
    sphi = r.crank_length / r.rod_length
    want = r.rho_A * 9.81 * r.rod_length * sphi / 2 / r.P_cr
    assert tr.axial_load_ratio.shape == tr.tau.shape
    assert np.allclose(tr.axial_load_ratio, want, rtol=1e-12)
    assert np.allclose(tr.deflection_ratio, np.linalg.norm(tr.g, axis=1) / r.rod_length)


def test_validity_summary_and_warnings(model):
    # fig6 free motion at theta' = 2: far past the Euler load (docs/env.md)
    tr = sc_gym.simulation.simulate(model, scenario=sc_gym.load_scenario("fig6"), integrator="rk4", impact="none")
    assert np.all(np.isfinite(tr.axial_load_ratio)) and np.all(tr.axial_load_ratio >= 0)
    s = fidelity.validity_summary(tr)
    assert s["max_axial_load_ratio"] == pytest.approx(np.max(tr.axial_load_ratio))
    assert s["max_axial_load_ratio"] > 1.0 and s["above_euler_load"] and not s["ok"]
    assert any("P_cr" in w for w in s["warnings"])
    assert fidelity.validity_warnings(tr) == s["warnings"]
    n_above = np.count_nonzero(tr.axial_load_ratio > 0.5)
    assert 0 < n_above < len(tr.tau) and s["tau_above_axial_threshold"] == pytest.approx(n_above * tr.dt)
    # the lab pace is inside both thresholds
    lab = sc_gym.simulation.simulate(model, tau_end=100.0, theta_profile=_lab_like_profile(), integrator="rk4", dt=0.1)
    sl = fidelity.validity_summary(lab)
    assert sl["ok"] and sl["warnings"] == [] and sl["max_axial_load_ratio"] < 0.5
    # thresholds from the config, overridable
    th = fidelity.load_validity_thresholds()
    assert th == {"axial_load_ratio": 0.5, "deflection_ratio": 0.05}
    assert not fidelity.validity_summary(lab, {"axial_load_ratio": 1e-3})["ok"]


def _lab_like_profile():
    # a smooth slow move pi -> 2 pi over 80 tau (the lab task's pace)
    def f(t):
        s = min(t / 80.0, 1.0)
        sm = s**3 * (10 - 15 * s + 6 * s * s)
        dsm = (30 * s**2 - 60 * s**3 + 30 * s**4) / 80.0 if t < 80 else 0.0
        ddsm = (60 * s - 180 * s**2 + 120 * s**3) / 6400.0 if t < 80 else 0.0
        return math.pi * (1 + sm), math.pi * dsm, math.pi * ddsm

    return f


def test_validity_thresholds_file_checked(tmp_path):
    p = tmp_path / "v.yaml"
    p.write_text("axial_load_ratio: -1\n")
    with pytest.raises(ConfigError, match="axial_load_ratio"):
        fidelity.load_validity_thresholds(p)
    p.write_text("bogus: 1\n")
    with pytest.raises(ConfigError, match="unknown"):
        fidelity.load_validity_thresholds(p)
