"""Plot the oracle beside lqr and vsc_stabilizer on the nominal position task with CFM impact.

``python docs/make_oracle_plot.py`` -> ``docs/oracle_cfm.png``: crank angle theta (with the reference
theta_rm), rod deflection ||G|| and motor current over tau, each episode run in the real env (the
oracle's cached optimal currents replayed open-loop).  Needs the cache ``results/oracle/`` (``python -m
agents.oracle --task position --impact cfm``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from agents.oracle import cache_path, replay, run_controller  # noqa: E402

OUT = Path(__file__).resolve().parent / "oracle_cfm.png"


def main(argv=None) -> int:
    task, impact, version = "position", "cfm", "v0"  # the figure of docs/oracle.md's v0 section
    record = json.loads(cache_path(task, impact, version=version).read_text())
    runs = {"oracle": replay(task, impact, None, record["u_A"], version)}
    for name in ("lqr", "vsc_stabilizer"):
        runs[name] = run_controller(task, impact, None, name, version)
    fig, ax = plt.subplots(3, 1, figsize=(8.0, 8.0), sharex=True)
    styles = {"oracle": dict(color="k", lw=1.6), "lqr": dict(color="tab:blue", lw=1.0),
              "vsc_stabilizer": dict(color="tab:orange", lw=1.0)}
    ref = runs["lqr"]
    ax[0].plot(ref["tau"], ref["reference"], color="0.6", ls="--", lw=1.0, label="reference $\\theta_{rm}$")
    for name, ep in runs.items():
        lab = f"{name} (cost {ep['cost']:.2f})"
        ax[0].plot(ep["tau"], ep["theta_rad"], label=lab, **styles[name])
        ax[1].plot(ep["tau"], 1e3 * np.asarray(ep["G_norm_m"]), **styles[name])
        ax[2].step(np.r_[0.0, ep["tau"][:-1]], ep["current_A"], where="post", **styles[name])
    for ev in runs["oracle"]["impacts"]:
        for a in ax:
            a.axvline(ev.tau_start, color="tab:red", lw=0.6, alpha=0.5)
    ax[0].set_ylabel("$\\theta$ (rad)")
    ax[1].set_ylabel("$\\|G\\|$ (mm)")
    ax[2].set_ylabel("current (A)")
    ax[2].set_xlabel("$\\tau$")
    ax[0].legend(loc="lower right", fontsize=8)
    ax[0].set_title("lab position task, CFM impact (red: contact onsets of the oracle's replay)")
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
