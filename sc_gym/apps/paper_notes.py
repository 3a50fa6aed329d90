"""The paper reproduction's figure paragraphs in ``REPORT.md``: per figure, what agrees with the
paper and what differs on our rig, with the numbers read off the runs.

``figs[fig][key]`` is a run result of :meth:`sc_gym.apps.paper.Context.simulate`; each
``_figN`` returns one paragraph.
"""

from __future__ import annotations

import math

import numpy as np


def _first_after(traj, tau0) -> int:
    """Index of the first sample at or after ``tau0`` (the last one if none)."""
    i = int(np.searchsorted(traj.tau, tau0))
    return min(i, len(traj.tau) - 1)


def _speed_jump(traj, ev) -> str:
    """theta' just before -> just after the impact ``ev``."""
    i0 = _first_after(traj, ev.tau_start)
    return f"{traj.dq[i0 - 1, 0]:.3f} -> {traj.dq[min(i0 + 1, len(traj.tau) - 1), 0]:.3f}"


def _tail_ratio(a, b, span=10.0) -> float:
    """max ‖G‖ of run ``a`` over the last ``span`` tau of run ``b``, relative to ``b``'s."""
    tail = b.tau >= b.tau[-1] - span
    return a.G_norm[tail].max() / b.G_norm[tail].max()


def _fig3(figs, l) -> str:
    t = figs["fig3"]["free"]["traj"]
    g1, g2 = np.abs(t.q[:, 1]).max(), np.abs(t.q[:, 2]).max()
    return (f"**Fig. 3** ![fig3](fig3.png) Free motion with theta'(0) = 1 and U = 0.  As in the paper, the second "
            f"mode is a small fraction of the first (max |g2| / max |g1| = {g2 / g1:.3f}) and the response is not a "
            "single harmonic.  What differs: on our rig the amplitudes are large (max |g1| = "
            f"{g1 * 1e3:.1f} mm = {g1 / l * 100:.1f} % of l).  With tau = omega_1 t a crank speed theta' = 1 turns "
            "the crank once per period of the rod's first mode, so the inertial forcing is resonant; and with "
            f"U = 0 the crank is not held at constant speed (theta' between {t.dq[:, 0].min():.3f} and "
            f"{t.dq[:, 0].max():.3f}): it trades energy with the rod and the slider.  The paper calls this case "
            "'constant angular speed'.")


def _fig4(figs, l) -> str:
    rf, rr = figs["fig4"]["flexible"]["traj"], figs["fig4"]["rigid"]["traj"]
    dmax = float(np.max(np.abs(rf.dq[:, 0] - np.interp(rf.tau, rr.tau, rr.dq[:, 0]))))
    over = float(rf.dq[:, 0].max() - 1.0)
    g1f = np.abs(rf.q[:, 1]).max()
    off = np.nonzero(np.abs(rf.dq[:, 0] - 1.0) > 0.01)[0]
    settle = rf.tau[min(off[-1] + 1, len(rf.tau) - 1)] if off.size else 0.0
    cmp_u = "larger" if np.abs(rf.u).max() > np.abs(rr.u).max() else "smaller"
    return (f"**Fig. 4** ![fig4](fig4.png) Speed VSC to theta'* = 1 from rest, flexible vs rigid rod.  As in the "
            f"paper the crank speed is the same with and without the flexible rod (largest difference {dmax:.1e} "
            "rad/tau: the VSC linearizes the crank's dynamics exactly on either nominal model), it overshoots "
            f"theta'* (by {100 * over:.0f} %, following the reference (46), whose printed coefficients give a "
            f"complex pole pair) and stays within 1 % of it from tau = {settle:.2f}; the peak current with the flexible "
            f"rod is {cmp_u} than without "
            f"(peak {np.abs(rf.u).max():.2f} A vs {np.abs(rr.u).max():.2f} A) because the rod's vibration acts back "
            f"on the crank, and the modes are excited more than in Fig. 3 (max |g1| {g1f * 1e3:.0f} mm vs "
            f"{np.abs(figs['fig3']['free']['traj'].q[:, 1]).max() * 1e3:.0f} mm).  What differs: at theta' = 1 the "
            "drive is resonant with the first mode (see Fig. 3) and the undamped rod's g1 grows without bound, to "
            f"{g1f / l:.1f} l by tau = 20: meaningless physically, far outside the small-deflection model.  The "
            "paper's Fig. 4(a) shows the crank speed above the reference; ours equals it, as the law (45) implies "
            "for a nominal plant starting on the sliding surface (s(0) = 0).")


def _stabilizer_from_start(sfs, rv) -> str:
    """The Fig. 5 sentence on ``stabilizer_from_start`` (empty without that run)."""
    if sfs is None:
        return ""
    ts = sfs["traj"]
    mid = (ts.tau >= 15) & (ts.tau <= 20)
    return (f"  `stabilizer_from_start` (tau_t = 0, not drawn) reaches a residual ‖G‖ over tau in [15, 20] of "
            f"{ts.G_norm[mid].max() / rv.G_norm[mid].max():.1e} of the VSC alone, after a start transient "
            f"with a current peak of {np.abs(ts.u).max():.0f} A.")


def _fig5(figs, l, extra) -> str:
    rv, rs = figs["fig5"]["vsc"]["traj"], figs["fig5"]["vsc_stabilizer"]["traj"]
    pre = rv.tau < 10.0
    track = float(np.max(np.abs(rv.q[pre, 0] - rv.xc[pre, 0])))
    rat = _tail_ratio(rs, rv)
    after = rs.tau >= 10.0
    swing = float(np.max(np.abs(rs.q[after, 0] - 2 * math.pi)))
    small = rs.tau[after][rs.G_norm[after] < 0.01 * rv.G_norm[after].max()]
    settle = f"{small[0]:.1f}" if small.size else "n/a"
    return (f"**Fig. 5** ![fig5](fig5.png) Position VSC pi -> 2 pi with and without the stabilizer (tau_t = 10).  "
            f"As in the paper: the crank follows the reference (47) closely up to tau_t (max |theta - theta_rm| = "
            f"{track:.1e} rad), the modes are excited by "
            "the move and stay undamped under the VSC alone (the zero dynamics ±j, ±4j), the switch causes jumps in "
            "theta, in the current and in s that die out, and the stabilizer suppresses the vibration: max ‖G‖ "
            f"over the last 10 tau is {rat:.1e} times that of the VSC alone.  What differs: on our rig the move at "
            f"the paper's timing deflects the rod by {rv.G_norm.max() * 1e3:.0f} mm = {rv.G_norm.max() / l * 100:.0f} % "
            "of l (and compresses it far above its Euler load, see the validity table), so the linear stabilizer "
            "switches on far from its linearization: the jump is violent (current peak "
            f"{np.abs(rs.u).max():.0f} A with no limit, theta swings by up to {swing:.2f} rad around theta*, ‖G‖ "
            f"first rises to {rs.G_norm[after].max() * 1e3:.0f} mm) and ‖G‖ falls below 1 % of the VSC's level only "
            f"at tau = {settle}; the paper's figure shows a small, short jump.  This is why the env's default `lab` "
            "scenario slows the reference ten-fold." + _stabilizer_from_start(extra.get("fig5_sfs"), rv))


def _fig6(figs) -> str:
    r = {k: figs["fig6"][k]["traj"] for k in ("none", "cfm", "cfm_emc")}
    if not r["cfm"].impacts:
        return "**Fig. 6** ![fig6](fig6.png) No impact occurred in this run."
    parts = [f"{'CFM' if k == 'cfm' else 'CFM+EMC'}: theta' {_speed_jump(r[k], r[k].impacts[0])}, peak force "
             f"{r[k].impacts[0].peak_force:.0f} N" for k in ("cfm", "cfm_emc") if r[k].impacts]
    ev = r["cfm"].impacts[0]
    post = r["cfm"].tau > ev.tau_end
    g_imp = np.abs(r["cfm"].q[post, 1]).max()
    g_no = np.abs(r["none"].q[post, 1]).max()
    trend = "larger" if g_imp > g_no else "smaller"
    return (f"**Fig. 6** ![fig6](fig6.png) Free motion with theta'(0) = 2; B strikes P at half stroke (tau = "
            f"{ev.tau_start:.3f}).  As in the paper the crank speed jumps at the impact ({'; '.join(parts)}) and "
            "EMC gives the larger impact force (d).  What differs: the speed jump is the same for CFM and "
            "CFM+EMC (the impulse depends on the restitution, not on the stiffness), where the paper shows a "
            f"larger jump for EMC; and after the impact the modes are {trend} than without it (max |g1| "
            f"{g_imp * 1e3:.0f} vs {g_no * 1e3:.0f} mm), where the paper finds them increased: on our rig the "
            "impulse takes most of the crank's speed (U = 0, nothing restores it), which lowers the inertial "
            "forcing of the rod.  A GMB impact has no force history (Δtau = 0), as the paper notes.")


def _fig7(figs, l) -> str:
    rn, rg = figs["fig7"]["none"]["traj"], figs["fig7"]["gmb"]["traj"]
    if not rg.impacts:
        return "**Fig. 7** ![fig7](fig7.png) Speed VSC to theta'* = 2: no impact occurred in this run."
    ev = rg.impacts[0]
    return (f"**Fig. 7** ![fig7](fig7.png) Speed VSC to theta'* = 2 with a GMB impact at tau = {ev.tau_start:.3f}.  "
            f"As in the paper the crank speed and the current jump at the impact (theta' "
            f"{_speed_jump(rg, ev)}; current peak "
            f"{np.abs(rg.u).max():.0f} A, no limit), the VSC restores the speed within a few tau, g1 is slightly "
            "shifted in phase and the second mode is excited more than without the impact (max |g2| "
            f"{np.abs(rg.q[:, 2]).max() * 1e3:.1f} vs {np.abs(rn.q[:, 2]).max() * 1e3:.1f} mm).  The impulse is "
            f"{ev.impulse:.4f} N s (paper: 0.4155 N s on its rig).  The deflections are again large on our rig "
            f"(max ‖G‖ = {rg.G_norm.max() / l * 100:.0f} % of l).")


def _fig8(figs, l) -> str:
    rv, rs = figs["fig8"]["vsc"]["traj"], figs["fig8"]["vsc_stabilizer"]["traj"]
    if not rs.impacts:
        return "**Fig. 8** ![fig8](fig8.png) Position VSC: no impact occurred in this run."
    ev = rs.impacts[0]
    return (f"**Fig. 8** ![fig8](fig8.png) Position VSC with and without the stabilizer under a GMB impact at "
            f"tau = {ev.tau_start:.3f} (paper: about 1.5).  As in the paper the crank speed jumps at the impact "
            f"(theta' {_speed_jump(rs, ev)}) and so does the "
            "current, the VSC keeps tracking the reference, and "
            f"the stabilizer suppresses it after tau_t (max ‖G‖ over the last 10 tau: {_tail_ratio(rs, rv):.1e} of the "
            f"VSC alone).  The impulse is {ev.impulse:.4f} N s (paper 0.5996 N s).  As in Fig. 5 the deflection at "
            f"the paper's timing is large on our rig ({rv.G_norm.max() / l * 100:.0f} % of l) and the switch at "
            "tau_t is violent.")


def figure_notes(figs, extra) -> str:
    """One paragraph per figure (3-8), blank-line separated.

    Parameters
    ----------
    figs : dict
        ``figs[fig][key]``: the figure runs.
    extra : dict
        Runs the notes mention but no figure draws (``fig5_sfs``: ``stabilizer_from_start``).
    """
    l = figs["fig3"]["free"]["model"].rig.rod_length
    return "\n\n".join([_fig3(figs, l), _fig4(figs, l), _fig5(figs, l, extra), _fig6(figs), _fig7(figs, l),
                        _fig8(figs, l)])
