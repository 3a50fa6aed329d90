"""The compiled fixed-step path of ``simulate`` (``integrator="rk4"``, zero-order hold only): RK4
sub-steps with contact onset/end located inside the sub-step and CFM refinement (``sc_gym.physics.kernels``),
the controller's states integrated along the recorded stages."""

from __future__ import annotations

import numpy as np

from sc_gym.physics import kernels as kern
from sc_gym.simulation.controller import PlantState
from sc_gym.physics.fused_rhs import rk4_combination
from sc_gym.simulation.integrate_common import Run, impact_event, nonfinite_hint, parabolic_peak, stiffening_hint

__all__ = ["RK4Run", "controller_rk4", "impact_events"]


class RK4Run(Run):
    """The compiled fixed-step path (zero-order hold only)."""

    STAGE_ROWS = 1 << 16
    TRACE_ROWS = 1 << 16
    EVENT_ROWS = 256

    def __init__(self, model, impact, side, ctrl, substep, prof=None):
        super().__init__(model, impact, side, ctrl)
        self.h = float(substep)
        self.prof = prof  # profile table (theta_profile) or None
        self.record = self.nc > 0
        self.rec = np.empty((self.STAGE_ROWS if self.record else 4, self.ny + 2))
        self.trace = np.empty((self.TRACE_ROWS, 2))
        self.evbuf = np.empty((self.EVENT_ROWS, kern.N_EV))
        self.counts = np.zeros(kern.N_CT, dtype=np.int64)
        self._tr_tau: list = []  # (tau, F) samples of the running contact, one array per interval
        rig = model.rig
        self.r_e = rig.restitution
        self.xi_m = rig.max_penetration
        self.m_B = rig.slider_mass

    def interval(self, t0, t1, y, xc, u):
        c = self.counts
        c[:] = 0
        if self.prof is None:
            kern.advance(
                y, t0, t1, u, self.h, self.code, self.side, self.r_e, self.c_ratio, self.xi_m, self.m_B,
                self.cs, *self.km, self.record, self.rec,
                self.trace, self.evbuf, c,
            )
        else:
            kern.advance(
                y, t0, t1, u, self.h, self.code, self.side, self.r_e, self.c_ratio, self.xi_m, self.m_B,
                self.cs, *self.km, self.record, self.rec,
                self.trace, self.evbuf, c, self.prof,
            )
        status = int(c[3])
        if status != kern.OK:
            msg = {
                kern.ERR_STAGE_BUFFER: "too many sub-steps in one control interval",
                kern.ERR_TRACE_BUFFER: "too many contact samples in one control interval",
                kern.ERR_EVENT_BUFFER: "too many impacts in one control interval",
                kern.ERR_ZENO: "more than 10000 contact onsets in one control interval (chattering contact)",
                kern.ERR_NONFINITE: "the state became non-finite",
            }[status]
            hint = nonfinite_hint(self.model, y, self.h) if status == kern.ERR_NONFINITE else stiffening_hint(self.model, y)
            raise RuntimeError(f"rk4 integrator stopped in tau [{t0:g}, {t1:g}]: {msg}{hint}")
        # contact traces and finished events
        nt = int(c[1])
        if nt:
            self._tr_tau.append(self.trace[:nt].copy())
        if int(c[2]):
            evs, self._tr_tau = impact_events(self.evbuf[: int(c[2])], self._tr_tau)
            self.events.extend(evs)
        if self.nc:
            xc = controller_rk4(self.ctrl, self.rec[: int(c[0])], xc, u)
        return y, xc


def controller_rk4(ctrl, rec: np.ndarray, xc: np.ndarray, u: float) -> np.ndarray:
    """A controller's states after one zero-order-hold interval: RK4 along the plant's recorded
    stage states ``rec`` (rows [tau, h, y], four per accepted sub-step; the plant does not depend
    on xc inside the interval, so this is the coupled RK4 step).  ``u``: the applied current (A)."""
    for s0 in range(0, rec.shape[0], 4):
        h = rec[s0, 1]
        ks = []
        xs = xc
        for st in range(4):
            row = rec[s0 + st]
            if st == 1 or st == 2:
                xs = xc + 0.5 * h * ks[-1]
            elif st == 3:
                xs = xc + h * ks[-1]
            ks.append(np.asarray(ctrl.derivative(row[0], xs, PlantState.from_vector(row[0], row[2:]), u), float))
        xc = xc + rk4_combination(h, ks[0], ks[1], ks[2], ks[3])
    return xc


def impact_events(rows: np.ndarray, traces: list):
    """ImpactEvents from the rk4 kernel's event rows (``_kernels.EV_*`` columns) and the contact
    samples gathered since the last finished CFM event (a list of (m, 2) arrays [tau, F]).
    Returns (events, traces left for a contact still running)."""
    out = []
    for e in rows:
        code = int(e[kern.EV_CODE])
        if code == 1:
            tt = FF = np.empty(0)
            peak = float("nan")
        else:
            tr = np.concatenate(traces) if traces else np.empty((0, 2))
            sel = (tr[:, 0] >= e[kern.EV_TAU0]) & (tr[:, 0] <= e[kern.EV_TAU1])
            tt, FF = tr[sel, 0], tr[sel, 1]
            peak = parabolic_peak(tt, FF)
            # samples after this contact's end belong to the next one (a second contact in the same interval)
            rest = tr[tr[:, 0] > e[kern.EV_TAU1]]
            traces = [rest] if rest.shape[0] else []
        out.append(impact_event(code, e[kern.EV_TAU0], e[kern.EV_TAU1], e[kern.EV_IMP], e[kern.EV_XID_IN],
                                 e[kern.EV_XID_OUT], e[kern.EV_K], e[kern.EV_MU], e[kern.EV_MI], tt, FF, peak))
    return out, traces
