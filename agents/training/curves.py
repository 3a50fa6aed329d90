"""Learning curves: validation cost against env steps, the median and interquartile band over the
training seeds of each configuration (the runs ``<config>_seed<N>``, their ``validation/costs.csv``
from :mod:`agents.training.validation`), as a PNG.

    python -m agents.training.curves runs/sweep/ppo_position_residual_seed* [--out curves.png]
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import Dict, List

import numpy as np

from agents.evaluation.statistics import configuration
from agents.training.validation import read_curve
from sc_gym.physics.params import ConfigError

__all__ = ["read_curves", "curve_bands", "plot_learning_curves", "main"]


def read_curves(runs: List[Path]) -> List[np.ndarray]:
    """Each run's validation curve (:func:`agents.training.validation.read_curve`), checked.

    Raises
    ------
    ConfigError
        A run without ``validation/costs.csv``, or one that cannot be read (not UTF-8 text, a
        missing column, a cell that is not a number, no rows), naming the file.
    """
    curves = []
    for run in runs:
        path = Path(run) / "validation" / "costs.csv"
        if not path.is_file():
            raise ConfigError(f"{run}: no validation/costs.csv (a run folder of agents.training.train)")
        try:
            curve = read_curve(run)
        except UnicodeDecodeError:
            raise ConfigError(f"{path}: is not UTF-8 text (a CSV of agents.training.validation)") from None
        except csv.Error as exc:
            raise ConfigError(f"{path}: is not a readable CSV ({exc})") from None
        except KeyError as exc:
            raise ConfigError(f"{path}: no column {exc} (needs env_steps and mean_cost)") from None
        except (TypeError, ValueError):  # a short row (None) or a cell that is not a number
            raise ConfigError(f"{path}: a row's env_steps or mean_cost is missing or not a number") from None
        except OSError as exc:
            raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
        if not len(curve):
            raise ConfigError(f"{path}: no validation rows")
        curves.append(curve)
    return curves


def curve_bands(runs: List[Path]) -> Dict[str, dict]:
    """configuration -> {steps, median, q25, q75, n_runs} over its runs, on the env steps all its
    runs have validated at."""
    groups: Dict[str, list] = {}
    for run, curve in zip(runs, read_curves(runs)):
        groups.setdefault(configuration(Path(run).name), []).append(curve)
    out = {}
    for config, curves in groups.items():
        steps = sorted(set.intersection(*[set(c[:, 0]) for c in curves]))
        if not steps:
            raise ConfigError(f"the {len(curves)} runs of {config} share no validated env steps (runs of different "
                              "eval.freq?); give runs of one configuration's sweep")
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


def _add_arguments(ap: argparse.ArgumentParser) -> None:
    from sc_gym.apps.commands.parser import path_text

    ap.add_argument("runs", nargs="+", type=path_text, help="run folders (runs/<config>_seed<N>)")
    ap.add_argument("--out", type=path_text, default="curves.png", help="the image (default curves.png)")


def _run(args: argparse.Namespace) -> int:
    """Check the runs and --out, then draw; a bad argument is a ConfigError (one line)."""
    from matplotlib.backend_bases import FigureCanvasBase

    from sc_gym.apps.commands.parser import check_out_file

    runs = [Path(r) for r in args.runs]
    missing = [str(r) for r in runs if not (r / "validation" / "costs.csv").is_file()]
    if missing:
        raise ConfigError(f"no validation/costs.csv in {missing} (runs of agents.training.train)")
    check_out_file("--out", args.out, sorted(FigureCanvasBase.get_supported_filetypes()))
    curve_bands(runs)  # every curve read and checked before the image is touched
    plot_learning_curves(runs, Path(args.out))
    print(f"wrote {args.out}")
    return 0


def main(argv=None) -> int:
    """``python -m agents.training.curves RUN ... [--out PNG]``: a bad argument is one error line, exit 2."""
    from sc_gym.apps.commands.parser import command_main  # the commands' one-line parser (an entry point, not the library)

    return command_main("python -m agents.training.curves", __doc__.splitlines()[0], _add_arguments, _run, argv)


if __name__ == "__main__":
    sys.exit(main())
