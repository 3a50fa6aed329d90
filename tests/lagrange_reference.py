"""An independent derivation of eq. (3) for the tests: Lagrange's equations from the kinetic
energy density, by symbolic differentiation (SymPy) and Gauss-Legendre quadrature along the rod.

Nothing here uses sc_gym's closed-form modal integrals or its hand-derived velocity terms: only
the kinematics R(x) = A + x e1 + w e2 of docs/model.md and the energies.
"""

from __future__ import annotations

import functools

import numpy as np
import sympy as sp


@functools.lru_cache(maxsize=None)
def _density_terms(n: int):
    """Lambdified per-length mass matrix and velocity terms of 1/2 rhoA |Rdot(x)|^2."""
    x, r, l = sp.symbols("x r l", real=True)
    phi, th = sp.symbols("phi theta", real=True)
    g = sp.symbols(f"g1:{n + 1}", real=True) if n else ()
    phid, thd = sp.symbols("phid thetad", real=True)
    gd = sp.symbols(f"gd1:{n + 1}", real=True) if n else ()
    Q = [phi, th, *g]
    Qd = [phid, thd, *gd]
    e1 = sp.Matrix([sp.cos(phi), -sp.sin(phi)])
    e2 = sp.Matrix([sp.sin(phi), sp.cos(phi)])
    A = sp.Matrix([r * sp.cos(th), r * sp.sin(th)])
    w = sum((g[i] * sp.sin((i + 1) * sp.pi * x / l) for i in range(n)), sp.Integer(0))
    R = A + x * e1 + w * e2
    # Rdot = sum_k dR/dQ_k Qdot_k
    Rd = sp.zeros(2, 1)
    for qk, qdk in zip(Q, Qd):
        Rd += sp.diff(R, qk) * qdk
    Tdens = sp.Rational(1, 2) * (Rd.T * Rd)[0, 0]  # per unit rhoA
    m = len(Q)
    Mdens = sp.Matrix(m, m, lambda i, j: sp.diff(Tdens, Qd[i], Qd[j]))
    # N_i = sum_j d2T/dQd_i dQ_j Qd_j - dT/dQ_i
    Ndens = sp.Matrix(
        [sum(sp.diff(Tdens, Qd[i], Q[j]) * Qd[j] for j in range(m)) - sp.diff(Tdens, Q[i]) for i in range(m)]
    )
    args = (x, r, l, *Q, *Qd)
    fM = sp.lambdify(args, Mdens, "numpy")
    fN = sp.lambdify(args, Ndens, "numpy")
    return fM, fN


def full_equations(rig, q, qd):
    """M(Q), N(Q, Qdot) of eq. (3) for Q = [phi, theta, g] (SI), derived independently.

    N includes velocity terms, modal stiffness/damping and crank friction (gravity 0 assumed).
    """
    n = rig.n_modes
    r, l, rA = rig.crank_length, rig.rod_length, rig.rho_A
    th, thd = q[0], qd[0]
    phi = np.arcsin(r * np.sin(th) / l)
    phid = r * np.cos(th) / (l * np.cos(phi)) * thd
    Q = [phi, th, *q[1:]]
    Qd = [phid, thd, *qd[1:]]
    fM, fN = _density_terms(n)
    xs, ws = np.polynomial.legendre.leggauss(48)
    xs = 0.5 * l * (xs + 1.0)
    ws = 0.5 * l * ws
    m = n + 2
    M = np.zeros((m, m))
    N = np.zeros(m)
    for xi, wi in zip(xs, ws):
        M += wi * rA * np.array(fM(xi, r, l, *Q, *Qd), dtype=float).reshape(m, m)
        N += wi * rA * np.array(fN(xi, r, l, *Q, *Qd), dtype=float).reshape(m)
    # crank inertia
    M[1, 1] += rig.crank_inertia
    # slider B: x_B(Q) = r cos(theta) + l cos(phi); T_B = 1/2 m_B (J_x Qd)^2
    mB = rig.slider_mass
    Jx = np.zeros(m)
    Jx[0] = -l * np.sin(phi)
    Jx[1] = -r * np.sin(th)
    M += mB * np.outer(Jx, Jx)
    # velocity terms of T_B = 1/2 m_B xdot^2 with xdot = Jx.Qd and dJx/dt = Jxd =
    # [-l cos(phi) phid, -r cos(theta) thd]: d/dt(m_B xdot Jx) - dT_B/dQ = m_B Jx (Jx.Qdd + Jxd.Qd)
    # + m_B xdot Jxd - m_B xdot Jxd; the Qdd part is in M, what is left is m_B Jx (Jxd.Qd)
    Jxd = np.zeros(m)
    Jxd[0] = -l * np.cos(phi) * phid
    Jxd[1] = -r * np.cos(th) * thd
    N += mB * Jx * (Jxd @ np.array(Qd, float))
    # stiffness, damping, friction
    k = rig.modal_stiffness
    c = 2.0 * rig.structural_damping * rig.modal_frequencies * rig.modal_mass
    N[1] += rig.viscous_friction * thd
    N[2:] += k * np.asarray(q[1:]) + c * np.asarray(qd[1:])
    return M, N, phi, phid


def dae_accelerations(rig, q, qd, U=0.0, F_Bx=0.0):
    """Solve the (n+3)x(n+3) augmented system of eq. (3) directly; returns qdd (SI)."""
    n = rig.n_modes
    r, l = rig.crank_length, rig.rod_length
    M, N, phi, phid = full_equations(rig, q, qd)
    m = n + 2
    PhiQ = np.zeros(m)
    PhiQ[0] = -l * np.cos(phi)
    PhiQ[1] = r * np.cos(q[0])
    gamma = r * np.sin(q[0]) * qd[0] ** 2 - l * np.sin(phi) * phid**2
    A = np.zeros((m + 1, m + 1))
    A[:m, :m] = M
    A[:m, m] = PhiQ
    A[m, :m] = PhiQ
    rhs = np.zeros(m + 1)
    rhs[:m] = -N
    rhs[1] += rig.torque_constant * U
    rhs[0] += -l * np.sin(phi) * F_Bx
    rhs[1] += -r * np.sin(q[0]) * F_Bx
    rhs[m] = gamma
    sol = np.linalg.solve(A, rhs)
    return sol[1:m]
