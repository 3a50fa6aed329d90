"""The paper reproduction's data (``sc-gym paper``): the paper's printed numbers, the runs behind
each figure and Table 1 (:class:`FigureRun`), and :class:`Reproduction`, everything the figures
and REPORT.md are written from (see ``docs/paper.md``)."""

from __future__ import annotations
from dataclasses import dataclass, field
from typing import Dict, List, Optional
from sc_gym.physics.params import Rig

__all__ = ["FAST_TAU_END", "FIGURES", "FigureRun", "PAPER_EIG", "PAPER_GMB", "PAPER_L", "PAPER_POLES", "PAPER_TABLE1", "Reproduction", "STABILIZER_FROM_START", "TABLE1_RUNS"]


# ----------------------------------------------------------------------------------------
# the paper's printed numbers
# ----------------------------------------------------------------------------------------
PAPER_EIG = [-6.0, complex(-2.121, 2.121), complex(-2.121, -2.121), 1j, -1j, 4j, -4j]
#: the printed closed-loop poles (the runs build them with ``baselines.paper_poles``)
PAPER_POLES = [-6.0, complex(-2.121, 2.121), complex(-2.121, -2.121), complex(-1, 1), complex(-1, -1),
               complex(-1, 4), complex(-1, -4)]
PAPER_L = [-3.3926, 16.9836, -47.1764, -159.2069, 63.2559, 9.4521, -2.5594]
PAPER_GMB = {"fig7": 0.4155, "fig8": 0.5996}  # N s
#: Table 1: (row label, scenario) -> {model: (delta_tau, F_max N)}
PAPER_TABLE1 = {
    ("Constant angular speed", "fig6"): {"cfm": (3.64e-3, 3.1593e3), "cfm_emc": (4.02e-3, 5.1317e3)},
    ("Constant angular speed control", "fig7"): {"cfm": (4.27e-3, 9.6203e2), "cfm_emc": (5.15e-3, 1.6886e3)},
    ("Angular position regulation", "fig8"): {"cfm": (3.14e-3, 1.8487e3), "cfm_emc": (4.02e-3, 3.2653e3)},
}


@dataclass
class FigureRun:
    """One simulation: a scenario plus overrides."""

    key: str
    scenario: str
    label: str
    controller: Optional[str] = None  # baselines name; None = the scenario's (or no input)
    overrides: Dict = field(default_factory=dict)  # simulate keywords
    rig: Dict = field(default_factory=dict)  # rig overrides (e.g. n_modes = 0)
    gains: Dict = field(default_factory=dict)


#: the figures' variants (docs/paper.md): scenario plus overrides
FIGURES: Dict[str, List[FigureRun]] = {
    "fig3": [FigureRun("free", "fig3", "flexible rod, U = 0")],
    "fig4": [
        FigureRun("flexible", "fig4", "flexible rod (vsc_speed)", "vsc_speed"),
        FigureRun("rigid", "fig4", "rigid rod, n_modes = 0 (vsc_speed on the rigid model)", "vsc_speed", rig={"n_modes": 0}),
    ],
    "fig5": [
        FigureRun("vsc", "fig5", "VSC alone", "vsc"),
        FigureRun("vsc_stabilizer", "fig5", "VSC + stabilizer from tau_t = 10", "vsc_stabilizer"),
    ],
    "fig6": [
        FigureRun("none", "fig6", "without impact", overrides={"impact": "none"}),
        FigureRun("cfm", "fig6", "CFM", overrides={"impact": "cfm"}),
        FigureRun("cfm_emc", "fig6", "CFM + EMC", overrides={"impact": "cfm_emc"}),
    ],
    "fig7": [
        FigureRun("none", "fig7", "without impact", "vsc_speed", overrides={"impact": "none"}),
        FigureRun("gmb", "fig7", "GMB impact", "vsc_speed"),
    ],
    "fig8": [
        FigureRun("vsc", "fig8", "VSC alone, GMB impact", "vsc"),
        FigureRun("vsc_stabilizer", "fig8", "VSC + stabilizer, GMB impact", "vsc_stabilizer"),
    ],
}

#: Table 1's extra runs (fig6's cfm / cfm_emc come from Figure 6)
TABLE1_RUNS = [
    FigureRun("cfm", "fig7", "speed VSC, CFM", "vsc_speed", overrides={"impact": "cfm"}),
    FigureRun("cfm_emc", "fig7", "speed VSC, CFM+EMC", "vsc_speed", overrides={"impact": "cfm_emc"}),
    FigureRun("cfm", "fig8", "position VSC + stabilizer, CFM", "vsc_stabilizer", overrides={"impact": "cfm"}),
    FigureRun("cfm_emc", "fig8", "position VSC + stabilizer, CFM+EMC", "vsc_stabilizer", overrides={"impact": "cfm_emc"}),
]

#: the run the Fig. 5 notes compare with (not drawn): the stabilizer from tau = 0
STABILIZER_FROM_START = FigureRun("stabilizer_from_start", "fig5", "stabilizer from tau = 0", "stabilizer_from_start")

#: tau_end of the --fast runs (rk4 is fast enough for the full length; shorten here if needed)
FAST_TAU_END: Dict[str, float] = {}


@dataclass
class Reproduction:
    """Everything the figures and REPORT.md are written from.

    Attributes
    ----------
    fast : bool
        The reduced run (``--fast``).
    rig : Rig
        The nominal rig.
    design : dict
        The §5.2 design (:func:`stabilizer_design`).
    figs : dict
        ``figs[fig][key]``: the result of each figure variant (:meth:`Context.simulate`).
    table1 : dict
        Table 1's rows (:func:`run_table1`).
    lab : list of dict
        Every baseline on the lab scenarios (:func:`lab_table`).
    refs : list of dict
        The reference model's printed and factored forms (:func:`reference_forms`).
    extra : dict
        Runs the notes mention but no figure draws (``fig5_sfs``).
    printed : dict
        The paper's printed numbers the report compares with (``eig``, ``L``, ``gmb``).
    wall : float
        Seconds for the whole reproduction (set once the figures are drawn).
    """

    fast: bool
    rig: Rig
    design: dict
    figs: Dict[str, Dict[str, dict]]
    table1: Dict
    lab: List[dict]
    refs: List[dict]
    extra: Dict
    printed: Dict = field(default_factory=lambda: {"eig": PAPER_EIG, "L": PAPER_L, "gmb": PAPER_GMB})
    wall: float = float("nan")


