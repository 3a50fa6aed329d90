"""Learning curves: validation cost against env steps, the median and interquartile band over the
training seeds of each configuration (the runs ``<config>_seed<N>``, their ``validation/costs.csv``
from :mod:`agents.training.validation`), as a PNG.

    python -m agents.training.curves runs/sweep/ppo_position_residual_seed* [--out curves.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Dict, List

import numpy as np

from agents.evaluation.statistics import configuration
from agents.training.validation import read_curve

__all__ = ["curve_bands", "plot_learning_curves", "main"]


def curve_bands(runs: List[Path]) -> Dict[str, dict]:
    """configuration -> {steps, median, q25, q75, n_runs} over its runs, on the env steps all its
    runs have validated at."""
    groups: Dict[str, list] = {}
    for run in runs:
        groups.setdefault(configuration(Path(run).name), []).append(read_curve(run))
    out = {}
    for config, curves in groups.items():
        steps = sorted(set.intersection(*[set(c[:, 0]) for c in curves]))
        values = np.array([[dict(map(tuple, c))[s] for s in steps] for c in curves])
        q25, med, q75 = np.percentile(values, [25, 50, 75], axis=0)
        out[config] = {"steps": np.array(steps), "median": med, "q25": q25, "q75": q75, "n_runs": len(curves)}
    return out


def plot_learning_curves(runs: List[Path], path: Path) -> Dict[str, dict]:
    """Draw the bands of :func:`curve_bands` into ``path`` (PNG); returns them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bands = curve_bands(runs)
    n = len(bands)
    cols = min(n, 2)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.4 * rows), squeeze=False)
    for ax, (config, b) in zip(axes.flat, sorted(bands.items())):
        ax.plot(b["steps"], b["median"], label=f"median of {b['n_runs']} seeds")
        ax.fill_between(b["steps"], b["q25"], b["q75"], alpha=0.25, label="interquartile band")
        ax.axhline(b["median"][0], color="0.4", lw=0.8, ls="--", label="at the start (a residual agent: its base)")
        log = b["median"].max() > 20 * max(b["median"].min(), 1e-12)
        ax.set(title=config, xlabel="env steps", ylabel="validation cost", yscale="log" if log else "linear")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle("learning curves: validation cost (mean over the validation seeds) against env steps")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return bands


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.training.curves", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="run folders (runs/<config>_seed<N>)")
    ap.add_argument("--out", type=Path, default=Path("curves.png"))
    args = ap.parse_args(argv)
    missing = [str(r) for r in args.runs if not (r / "validation" / "costs.csv").is_file()]
    if missing:
        ap.error(f"no validation/costs.csv in {missing} (runs of agents.training.train)")
    plot_learning_curves(args.runs, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
