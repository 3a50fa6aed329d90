"""Building a cell's optimal-control problem (``sc_gym.oracle``): the contact law of each impact model in the smooth problem, the fine-sub-step windows around the contacts, the coarse sub-step (see ``docs/oracle.md``)."""

from __future__ import annotations

from typing import Optional

from agents.oracle.cache import DEFAULT_VERSION, cell_env
from sc_gym.oracle.model import OracleModel
from sc_gym.oracle.problem import ContactLaw, OracleError, OracleProblem, OracleTask
from sc_gym.physics.impact import cfm_damping_ratio

__all__ = ["WINDOW", "FINE_SUBSTEP", "GMB_PENETRATION_FACTOR", "contact_law", "contact_windows", "coarse_substep", "build_problem"]


#: contact window (control intervals either side of the warm start's contact onset) with fine sub-steps
WINDOW = 5


#: fine RK4 sub-steps (tau): CFM contacts last ~0.05 tau here; the GMB stand-in is 4x stiffer
FINE_SUBSTEP = {"cfm": 1.0 / 600.0, "cfm_emc": 1.0 / 600.0, "gmb": 1.0 / 1200.0}


#: the GMB jump's stand-in in the smooth problem: the exact-restitution CFM law with this design penetration
GMB_PENETRATION_FACTOR = 0.25


def contact_law(rig, impact: str, ev) -> ContactLaw:
    """The smoothed contact law standing in for the env's impact model at one of its impacts: the
    CFM law with the env's m_i (m_B, or CFM+EMC's m_f at that onset), restitution law and design
    penetration; K and mu follow the closing speed held at onset inside the problem.  GMB's jump
    is stood in for by the exact-restitution law of a 4x smaller design penetration, m_i = m_B."""
    m_i = float(ev.mass_i) if impact == "cfm_emc" else rig.slider_mass
    m_star = m_i * rig.free_slider_mass / (m_i + rig.free_slider_mass)
    law = "exact" if impact == "gmb" else rig.cfm_damping
    xi_m = rig.max_penetration * (GMB_PENETRATION_FACTOR if impact == "gmb" else 1.0)
    return ContactLaw(m_star, cfm_damping_ratio(rig.restitution, law), xi_m)


def contact_windows(events, rig, impact: str, control_dt: float, n_steps: int) -> list:
    """(first, last, law) per impact of an episode: the intervals from WINDOW before its onset to
    WINDOW after its end, split at the midpoint between successive impacts."""
    events = sorted(events, key=lambda e: e.tau_start)
    spans = [(int(e.tau_start / control_dt), int(e.tau_end / control_dt)) for e in events]
    out = []
    for m, (ev, (j0, j1)) in enumerate(zip(events, spans)):
        first = max(0, j0 - WINDOW) if m == 0 else (spans[m - 1][1] + j0) // 2 + 1
        last = min(n_steps - 1, j1 + WINDOW) if m == len(events) - 1 else (j1 + spans[m + 1][0]) // 2
        first = max(first, out[-1][1] + 1) if out else first
        if first <= last:
            out.append((first, last, contact_law(rig, impact, ev)))
    return out


def coarse_substep(model, control_dt: float) -> float:
    """RK4 sub-step outside contacts (tau): the control interval, or less where the highest mode
    would have omega h > 0.5 (documented coarser than the env's 1/60: on the nominal lqr episode
    one step per 0.1 tau changes theta by < 4e-7 rad against the env)."""
    n = model.n_modes
    if n == 0:
        return control_dt
    omega_n = n * n * model.rig.omega_1 / model.omega_ref  # rad/tau
    return min(control_dt, 0.5 / omega_n)


def build_problem(task: str, impact: str, seed: Optional[int], events, start_interval: int = 0,
                  y_start=None, version: str = DEFAULT_VERSION, u_prev: float = 0.0) -> OracleProblem:
    """The cell's optimal control problem (the env's plant draw, start, reference, limit, the reward
    of ``version``) with the contact windows of an episode's impacts ``events``; from
    ``start_interval`` on (with the env's state ``y_start`` there, and ``u_prev`` (A) the current
    held before it) it is the contact-free remainder of a staged solve."""
    env = cell_env(task, impact, seed, version)
    raw = env.unwrapped
    sp = raw.spec_
    start = raw.plant_state
    x_P0 = float(start.x_P) if impact != "none" else float(sp.scenario.x_P0 or 0.0)
    otask = OracleTask(task, float(start.q[0]), float(start.dq[0]), sp.target, tuple(float(a) for a in sp.tracker.coef.a),
                       x_P0, sp.side)
    staged = start_interval > 0
    windows = contact_windows(events, raw.plant_rig, impact, sp.control_dt, sp.n_steps) if impact != "none" else []
    contact = windows[0][2] if windows else ContactLaw()
    if impact != "none" and not windows and not staged:
        raise OracleError(f"no impact in the warm-start episode of {task}/{impact}", 0)
    return OracleProblem(OracleModel(raw.plant_model), otask, "none" if staged else impact, sp.tau_end, sp.control_dt,
                         sp.current_limit, contact=contact, substep=coarse_substep(raw.plant_model, sp.control_dt),
                         contact_windows=[] if staged else windows, fine_substep=FINE_SUBSTEP.get(impact, 1.0 / 600.0),
                         reward=dict(sp.config["reward"], **(sp.config["reward_v1"] if raw.version >= 1 else {})),
                         start_interval=start_interval, y_start=y_start, keep_apart=staged and impact != "none",
                         version=raw.version, u_prev=u_prev)

