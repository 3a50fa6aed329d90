"""The paper reproduction's figures: ``fig3.png`` ... ``fig8.png`` (docs/paper.md).

Each figure is a list of :class:`Panel` (one axis each, its curves in drawing order) built from
the runs of :data:`sc_gym.apps.paper.FIGURES`; :func:`plot_figure` draws any such list.  A run's
result is the dict of :meth:`sc_gym.apps.paper.Context.simulate` (``run``, ``traj``,
``controller``, ...).
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

#: matplotlib keywords of the reference-model curves
REFERENCE_STYLE = {"color": "k", "lw": 0.8}


@dataclass
class Curve:
    """One line of a panel: ``ax.plot(x, y, fmt, label=label, **kw)``."""

    x: np.ndarray
    y: np.ndarray
    fmt: str
    label: str
    kw: Dict = field(default_factory=dict)


@dataclass
class Panel:
    """One axis: its y label, its curves (in drawing order) and an optional x label."""

    ylabel: str
    curves: List[Curve]
    xlabel: Optional[str] = None


# ----------------------------------------------------------------------------------------
# the one plotting helper
# ----------------------------------------------------------------------------------------
def _caption(fig, res_list) -> None:
    """The runs' scenario, overrides, controller and integrator, small, at the figure's foot."""
    parts = []
    for res in res_list:
        r = res["run"]
        tr = res["traj"]
        ov = ", ".join(f"{k}={v}" for k, v in r.overrides.items())
        rg = ", ".join(f"{k}={v}" for k, v in r.rig.items())
        ctrl = res["controller"].name if res["controller"] is not None else "none"
        s = f"{r.label}: scenario {r.scenario}" + (f" + {ov}" if ov else "") + (f", rig {rg}" if rg else "")
        s += f", controller {ctrl}, {tr.integrator}/{tr.hold}"
        parts.append(s)
    fig.text(0.01, 0.005, "\n".join(textwrap.wrap("; ".join(parts), 150)), fontsize=6.5, va="bottom", ha="left")


def plot_figure(path: Path, title: str, panels: Sequence[Panel], caption_runs, legend_fontsize=7) -> Path:
    """Draw ``panels`` one above the other, with the caption of ``caption_runs``, into ``path``.

    Parameters
    ----------
    path : Path
        The PNG to write (110 dpi).
    title : str
        The figure's title.
    panels : sequence of Panel
        One axis each, top to bottom.
    caption_runs : list of dict
        The runs the caption describes.
    legend_fontsize : float or None
        The legends' font size (None: matplotlib's default).

    Returns
    -------
    Path
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(7.5, 2.1 * len(panels) + 0.9), sharex=False)
    axes = np.atleast_1d(axes)
    fig.suptitle(title, fontsize=10)
    for ax, panel in zip(axes, panels):
        for c in panel.curves:
            ax.plot(c.x, c.y, c.fmt, label=c.label, **c.kw)
        ax.set_ylabel(panel.ylabel)
        if panel.xlabel:
            ax.set_xlabel(panel.xlabel)
        ax.legend(fontsize=legend_fontsize)
    _caption(fig, caption_runs)
    fig.tight_layout(rect=(0, 0.05, 1, 0.97))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def per_run(runs, styles, series: Callable, colors=None) -> List[Curve]:
    """One curve per run, labelled with the run's label.

    Parameters
    ----------
    runs : list of dict
        Run results.
    styles : sequence of str
        A line format per run.
    series : callable
        ``series(res) -> (x, y)``, or None for a run without this curve.
    colors : sequence of str, optional
        A colour per run (default: matplotlib's cycle).
    """
    out = []
    for i, (res, fmt) in enumerate(zip(runs, styles)):
        xy = series(res)
        if xy is not None:
            kw = {"color": colors[i]} if colors is not None else {}
            out.append(Curve(xy[0], xy[1], fmt, res["run"].label, kw))
    return out


# ----------------------------------------------------------------------------------------
# the series the figures draw
# ----------------------------------------------------------------------------------------
def crank_speed(res):
    t = res["traj"]
    return t.tau, t.dq[:, 0]


def crank_angle(res):
    t = res["traj"]
    return t.tau, t.q[:, 0]


def current(res):
    t = res["traj"]
    return t.tau, t.u


def G_mm(res):
    t = res["traj"]
    return t.tau, t.G_norm * 1e3


def mode_mm(i: int) -> Callable:
    """The series of mode g_i in mm."""
    def series(res):
        t = res["traj"]
        return t.tau, t.q[:, i] * 1e3

    return series


def sliding_variable(res):
    t = res["traj"]
    return t.tau, res["controller"].sliding_history(t)["s"]


def first_contact_force(res):
    """F_BP of the first contact against (tau - tau_contact) x 1e3; None without a force history."""
    t = res["traj"]
    if t.impacts and t.impacts[0].trace_tau.size:
        ev = t.impacts[0]
        return (ev.trace_tau - ev.tau_start) * 1e3, ev.trace_F
    return None


def _modes_of(res, fmts, suffix="") -> List[Curve]:
    """Curves g1, g2 [mm] of one run."""
    t = res["traj"]
    return [Curve(t.tau, t.q[:, i] * 1e3, fmt, f"g{i}{suffix}") for i, fmt in zip((1, 2), fmts)]


def _reference(res, column: int, label: str) -> Curve:
    """The reference model's state ``xc[:, column]`` of one run."""
    t = res["traj"]
    return Curve(t.tau, t.xc[:, column], "-.", label, dict(REFERENCE_STYLE))


# ----------------------------------------------------------------------------------------
# the figures: (title, panels, captioned runs, legend font size)
# ----------------------------------------------------------------------------------------
def fig3(figs):
    r = figs["fig3"]["free"]
    panels = [Panel("g [mm]", _modes_of(r, ("-", "--")), xlabel="tau")]
    return "Fig. 3 (our rig): motion-induced vibration, free motion theta'(0) = 1, U = 0", panels, [r], None


def fig4(figs):
    runs = [figs["fig4"]["flexible"], figs["fig4"]["rigid"]]
    st = ("-", "--")
    panels = [
        Panel("theta' [rad/tau]", per_run(runs, st, crank_speed) + [_reference(runs[0], 0, "reference omega_rm (46)")]),
        Panel("I_q* [A]", per_run(runs, st, current)),
        Panel("g [mm]", _modes_of(runs[0], ("-", "--"), " (flexible)"), xlabel="tau"),
    ]
    return "Fig. 4 (our rig): speed VSC to theta'* = 1, flexible vs rigid rod", panels, runs, 7


def fig5(figs):
    runs = [figs["fig5"]["vsc"], figs["fig5"]["vsc_stabilizer"]]
    st = ("--", "-")
    panels = [
        Panel("theta [rad]", per_run(runs, st, crank_angle) + [_reference(runs[1], 0, "reference theta_rm (47)")]),
        Panel("I_q* [A]", per_run(runs, st, current)),
        Panel("||G|| [mm]", per_run(runs, st, G_mm)),
        Panel("s", per_run(runs, st, sliding_variable), xlabel="tau"),
    ]
    return "Fig. 5 (our rig): position VSC pi -> 2 pi with / without the stabilizer (tau_t = 10)", panels, runs, 7


def fig6(figs):
    runs = [figs["fig6"][k] for k in ("none", "cfm", "cfm_emc")]
    st, col = ("-", "--", ":"), ("C0", "C1", "C2")
    panels = [
        Panel("theta' [rad/tau]", per_run(runs, st, crank_speed, col), xlabel="tau"),
        Panel("g1 [mm]", per_run(runs, st, mode_mm(1), col), xlabel="tau"),
        Panel("g2 [mm]", per_run(runs, st, mode_mm(2), col), xlabel="tau"),
        Panel("F_BP [N]", per_run(runs, st, first_contact_force, col),
              xlabel="(tau - tau_contact) x 1e3   (first contact of each model)"),
    ]
    return "Fig. 6 (our rig): free motion theta'(0) = 2 with / without impact at half stroke", panels, runs, 7


def fig7(figs):
    runs = [figs["fig7"]["none"], figs["fig7"]["gmb"]]
    st = ("--", "-")
    panels = [
        Panel("theta' [rad/tau]", per_run(runs, st, crank_speed)),
        Panel("I_q* [A]", per_run(runs, st, current)),
        Panel("g1 [mm]", per_run(runs, st, mode_mm(1))),
        Panel("g2 [mm]", per_run(runs, st, mode_mm(2)), xlabel="tau"),
    ]
    return "Fig. 7 (our rig): speed VSC to theta'* = 2 with a GMB impact at half stroke", panels, runs, 7


def fig8(figs):
    runs = [figs["fig8"]["vsc"], figs["fig8"]["vsc_stabilizer"]]
    st = ("--", "-")
    panels = [
        Panel("theta' [rad/tau]", per_run(runs, st, crank_speed)),
        Panel("I_q* [A]", per_run(runs, st, current)),
        Panel("||G|| [mm]", per_run(runs, st, G_mm), xlabel="tau"),
    ]
    return "Fig. 8 (our rig): position VSC with / without the stabilizer, GMB impact", panels, runs, 7


#: figure file name -> builder
FIGURE_BUILDERS = {"fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8}


def plot_all(figs, out: Path, fast: bool) -> List[Path]:
    """Write ``fig3.png`` ... ``fig8.png`` into ``out``; returns their paths."""
    tag = " [--fast: rk4/zoh, short runs]" if fast else ""
    paths = []
    for name, build in FIGURE_BUILDERS.items():
        title, panels, caption_runs, legend_fontsize = build(figs)
        paths.append(plot_figure(Path(out) / f"{name}.png", title + tag, panels, caption_runs, legend_fontsize))
    return paths
