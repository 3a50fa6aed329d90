"""The reference path of ``simulate`` (``integrator="reference"``): SciPy ``solve_ivp`` DOP853,
rtol 1e-10, atol 1e-12, event location for contact onset/offset and GMB jumps; independent Python
impact code (docs/simulation.md)."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import minimize_scalar

from sc_gym.physics import kernels as kern
from sc_gym.simulation.controller import apply_limit, checked_current
from sc_gym.physics.impact import cfm_coefficients, emc_effective_mass, gmb_impulse, gmb_jump
from sc_gym.simulation.integrate_common import Run, stiffening_hint

__all__ = ["ReferenceRun", "REF_RTOL", "REF_ATOL"]

REF_RTOL = 1e-10
REF_ATOL = 1e-12


class ReferenceRun(Run):
    """SciPy DOP853 with event location (docs/simulation.md)."""

    def __init__(self, model, impact, side, ctrl, limit, continuous, profile=None):
        super().__init__(model, impact, side, ctrl)
        self.limit = limit
        self.continuous = continuous
        self.profile = profile  # CrankProfile (theta_profile) or None
        self._contact_segments: list = []  # dense outputs of the running contact
        self._dy = np.empty(self.ny)

    # right-hand side on [y, xc]
    def _fun(self, u_hold):
        ny, nc, ctrl, side = self.ny, self.nc, self.ctrl, self.side
        cs = self.cs
        active = cs[kern.CS_ACTIVE] != 0.0
        K, mu = cs[kern.CS_K], cs[kern.CS_MU]
        km = self.km

        profile = self.profile

        def fun(t, Y):
            y = Y[:ny]
            out = np.empty(ny + nc)
            u = u_hold
            if self.continuous or nc:
                plant = self.plant(t, y)
                xc = Y[ny:]
                if self.continuous:
                    u = apply_limit(checked_current(ctrl, t, xc, plant), self.limit) if ctrl is not None else 0.0
            dy = out[:ny]
            if profile is not None:
                th, thp, thpp = profile(t)
                kern.rhs_given(np.ascontiguousarray(y), th, thp, thpp, side, active, K, mu, km, dy)
                return out
            kern.rhs(np.ascontiguousarray(y), u, side, active, K, mu, km, dy)
            if nc:
                out[ny:] = ctrl.derivative(t, xc, plant, u)
            return out

        return fun

    def _gap_event(self, direction):
        ny, side, prm, k = self.ny, self.side, self.prm, self.k

        def ev(t, Y):
            return kern.gap(self._pin(t, Y[:ny]), side, prm, k)

        ev.terminal = True
        ev.direction = direction
        return ev

    def _kink_event(self):
        # K + mu xi_dot = 0: where the CFM force's clamp at zero engages (a kink in F)
        k, side, prm = self.k, self.side, self.prm
        K, mu = self.cs[kern.CS_K], self.cs[kern.CS_MU]
        w = self.model.omega_ref

        def ev(t, Y):
            Y = self._pin(t, Y[: self.ny])
            _, _, _, _, dxB = kern.kinematics(Y[0], w * Y[k], prm)
            xid = side * (dxB * w * Y[k] - w * Y[2 * k + 1])
            return K + mu * xid

        ev.terminal = True
        ev.direction = -1
        return ev

    def _pin(self, t, Y):
        """Y (contiguous) with theta, theta' set to the profile's at t (a copy when pinned)."""
        Y = np.array(Y, dtype=float)
        if self.profile is None:
            return Y
        th, thp, _ = self.profile(t)
        Y[0] = th
        Y[self.k] = thp
        return Y

    def interval(self, t0, t1, y, xc, u):
        Y = np.concatenate([y, xc])
        tau = t0
        ny = self.ny
        guard = 0
        while tau < t1:
            guard += 1
            if guard > 100000:
                raise RuntimeError(f"reference integrator: too many events in tau [{t0:g}, {t1:g}]")
            active = self.cs[kern.CS_ACTIVE] != 0.0
            events = []
            if self.code != 0:
                if active:
                    events = [self._gap_event(-1), self._kink_event()]
                else:
                    events = [self._gap_event(+1)]
            sol = solve_ivp(
                self._fun(u), (tau, t1), Y, method="DOP853", rtol=REF_RTOL, atol=REF_ATOL,
                events=events or None, dense_output=active,
            )
            if not sol.success and sol.status != 1:
                raise RuntimeError(f"reference integrator failed at tau = {sol.t[-1]:g}: {sol.message}"
                                   f"{stiffening_hint(self.model, sol.y[:, -1])}")
            t_stop = sol.t[-1]
            if active:
                self._contact_segments.append((sol.t[0], t_stop, sol.sol))
            fired = [i for i, te in enumerate(sol.t_events or []) if len(te)] if sol.status == 1 else []
            if not fired:
                Y = self._pin(t1, sol.y[:, -1])
                tau = t1
                break
            i = fired[0]
            te = float(sol.t_events[i][0])
            Y = self._pin(te, np.array(sol.y_events[i][0], dtype=float))
            tau = te
            if active and i == 1:
                continue  # kink of the force law: restart the step sequence there
            if active:
                self._end_contact(te, Y)
            else:
                Y = self._onset(te, Y)
        return Y[:ny], Y[ny:]

    def _onset(self, te, Y):
        model, k, side = self.model, self.k, self.side
        w = model.omega_ref
        y = Y[: self.ny]
        q = y[:k]
        qd = w * y[k : 2 * k]
        vP = w * y[2 * k + 1]
        xid = side * (float(model.J_B(q) @ qd) - vP)
        if xid <= 0:
            return Y
        rig = model.rig
        if self.code == 1 and self.profile is not None:
            # prescribed crank: the drive takes the impulse (m_B,eff = infinity), q' unchanged
            H = gmb_impulse(math.inf, rig.free_slider_mass, xid, rig.restitution)
            Y = Y.copy()
            Y[2 * k + 1] += side * H / rig.free_slider_mass / w
            Y[2 * k + 2] += H
            xid_out = side * (float(model.J_B(q) @ qd) - (vP + side * H / rig.free_slider_mass))
            self._event(1, te, te, H, xid, xid_out, np.nan, np.nan, math.inf, [], [], np.nan)
            return Y
        if self.code == 1:
            dqd, dvP, H = gmb_jump(model, q, qd, vP, int(side))
            Y = Y.copy()
            Y[k : 2 * k] += dqd / w
            Y[2 * k + 1] += dvP / w
            Y[2 * k + 2] += H
            xid_out = side * (float(model.J_B(q) @ (qd + dqd)) - (vP + dvP))
            self._event(1, te, te, H, xid, xid_out, np.nan, np.nan, model.effective_mass_B(q), [], [], np.nan)
            return Y
        m_i = emc_effective_mass(model, q, qd) if self.code == 3 else rig.slider_mass
        K, mu = cfm_coefficients(m_i, rig.free_slider_mass, xid, rig.max_penetration, rig.restitution, rig.cfm_damping)
        cs = self.cs
        cs[kern.CS_ACTIVE] = 1.0
        cs[kern.CS_K] = K
        cs[kern.CS_MU] = mu
        cs[kern.CS_MI] = m_i
        cs[kern.CS_TAU0] = te
        cs[kern.CS_I0] = Y[2 * k + 2]
        cs[kern.CS_XID_IN] = xid
        self._contact_segments = []
        return Y

    def _end_contact(self, te, Y):
        k, side = self.k, self.side
        w = self.model.omega_ref
        cs = self.cs
        y = Y[: self.ny]
        xid_out = side * (float(self.model.J_B(y[:k]) @ (w * y[k : 2 * k])) - w * y[2 * k + 1])
        # the contact's force history from the dense output, and its peak
        tr_t, tr_F = [], []
        best = (-1.0, None)
        for a, b, dense in self._contact_segments:
            ts = np.linspace(a, b, 129)
            Fs = np.array([self._force_of(self._pin(t, dense(t)[: self.ny])) for t in ts])
            tr_t.append(ts)
            tr_F.append(Fs)
            j = int(np.argmax(Fs))
            if Fs[j] > best[0]:
                best = (Fs[j], (dense, ts[max(j - 1, 0)], ts[min(j + 1, len(ts) - 1)]))
        peak = best[0]
        if best[1] is not None:
            dense, lo, hi = best[1]
            if hi > lo:
                r = minimize_scalar(lambda t: -self._force_of(self._pin(t, dense(t)[: self.ny])), bounds=(lo, hi),
                                    method="bounded",
                                    options={"xatol": 1e-15})
                peak = max(peak, -r.fun)
        tt = np.concatenate(tr_t) if tr_t else np.empty(0)
        FF = np.concatenate(tr_F) if tr_F else np.empty(0)
        self._event(self.code, cs[kern.CS_TAU0], te, Y[2 * k + 2] - cs[kern.CS_I0], cs[kern.CS_XID_IN], xid_out,
                    cs[kern.CS_K], cs[kern.CS_MU], cs[kern.CS_MI], tt, FF, peak)
        cs[kern.CS_ACTIVE] = 0.0
        self._contact_segments = []

    def _force_of(self, Y):
        return kern.contact_force(np.ascontiguousarray(Y[: self.ny]), self.side, self.cs[kern.CS_K],
                                  self.cs[kern.CS_MU], self.prm, self.k)
