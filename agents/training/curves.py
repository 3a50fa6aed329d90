"""Learning curves: validation cost against env steps, the median and interquartile band over the
training seeds of each configuration (the runs ``<config>_seed<N>``, their ``validation/costs.csv``
from :mod:`agents.training.validation`, continued by the policy search's
``search/validation/costs.csv`` where a run has one, :mod:`agents.training.policy_search`), as a PNG.

    python -m agents.training.curves runs/sweep/ppo_position_residual_seed* [--out curves.png]
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
from pathlib import Path
from typing import Dict, List

import numpy as np

from agents.evaluation.statistics import configuration
from agents.training.validation import read_curve
from sc_gym.physics.params import ConfigError

__all__ = ["read_curves", "curve_bands", "check_image_path", "plot_learning_curves", "main"]


def read_curves(runs: List[Path]) -> List[np.ndarray]:
    """Each run's validation curve (:func:`agents.training.validation.read_curve`), checked; a run
    with a policy search (``search/validation/costs.csv``) has the search's curve after it, its
    env steps counted on from the last of the training's; its first point, the model the search
    started from (the training's best validated one), stands one env step after the training's last.

    Raises
    ------
    ConfigError
        A run without ``validation/costs.csv``, or one that cannot be read (not UTF-8 text, a
        missing column, a cell that is not a number, no rows), naming the file.
    """
    return [_joined(*_training_and_search(Path(run))) for run in runs]


def _training_and_search(run: Path) -> tuple:
    """A run's training curve and its policy search's (None without one), checked."""
    path = run / "validation" / "costs.csv"
    if not path.is_file():
        raise ConfigError(f"{run}: no validation/costs.csv (a run folder of agents.training.train)")
    search = run / "search"
    has_search = (search / "validation" / "costs.csv").is_file()
    return _checked_curve(run, path), _checked_curve(search, search / "validation" / "costs.csv") if has_search else None


def _joined(training: np.ndarray, search) -> np.ndarray:
    """The training curve continued by the search's (:func:`read_curves`)."""
    if search is None:
        return training
    search = search.copy()
    search[0, 0] = 1.0  # the search's start, a step after the training's last validation
    return np.vstack([training, search + [training[-1, 0], 0.0]])


def _checked_curve(run: Path, path: Path) -> np.ndarray:
    """``read_curve(run)`` (the CSV ``path``), every failure a ConfigError naming the file."""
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
    return curve


def curve_bands(runs: List[Path]) -> Dict[str, dict]:
    """configuration -> {steps, median, q25, q75, n_runs, search_from} over its runs (``search_from``:
    where their policy search starts, NaN without one), on the env steps any of its
    runs validated at between the latest first and the earliest last validation, each run's cost
    carried forward from its last validation at or before the step (a policy search's validations
    fall at env steps that differ a little between seeds)."""
    groups: Dict[str, list] = {}
    search_from: Dict[str, float] = {}  # where a configuration's search starts: the latest end of its training
    for run in runs:
        config = configuration(Path(run).name)
        training, search = _training_and_search(Path(run))
        groups.setdefault(config, []).append(_joined(training, search))
        if search is not None:
            search_from[config] = max(search_from.get(config, -np.inf), float(training[-1, 0]))
    out = {}
    for config, curves in groups.items():
        first, last = max(c[0, 0] for c in curves), min(c[-1, 0] for c in curves)
        steps = sorted(s for s in set().union(*[set(c[:, 0]) for c in curves]) if first <= s <= last)
        if not steps:
            raise ConfigError(f"the {len(curves)} runs of {config} share no span of validated env steps (one "
                              "ends before another starts); give runs of one configuration's sweep")
        values = np.array([[c[np.searchsorted(c[:, 0], s, side="right") - 1, 1] for s in steps] for c in curves])
        q25, med, q75 = np.percentile(values, [25, 50, 75], axis=0)
        out[config] = {"steps": np.array(steps), "median": med, "q25": q25, "q75": q75, "n_runs": len(curves),
                       "search_from": search_from.get(config, float("nan"))}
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
        if np.isfinite(b["search_from"]):
            ax.axvline(b["search_from"], color="C3", lw=0.8, ls=":", label="CMA-ES policy search, from the best checkpoint")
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


class _OneLineParser(argparse.ArgumentParser):
    """A usage error is one line, ``<prog>: error: <message> (see '<prog> --help')``, exit code 2 (the
    form of every command's, sc_gym.apps.commands.parser, which this layer does not import)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _path(text: str) -> str:
    """An argparse ``type``: a path, not the empty text (``''`` would be the folder ``.``)."""
    if not text.strip() or "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r}: not a path; give a file or folder name")
    raw = os.fsencode(text)
    if len(raw) >= 4096 or any(len(part) > 255 for part in raw.split(b"/")):  # Linux's PATH_MAX, NAME_MAX
        raise argparse.ArgumentTypeError(f"{text[:40]!r}...: too long a path (at most 255 bytes a name, 4095 in all)")
    return text


_path.__name__ = "path"


def check_image_path(path: Path) -> None:
    """``--out``: a file matplotlib can write (a known image type), not a folder, in a folder that exists.

    Raises
    ------
    ConfigError
        Naming the path and what is wrong.
    """
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = sorted(FigureCanvasBase.get_supported_filetypes())
    if path.is_dir():
        raise ConfigError(f"--out {path}: is a folder; give a file name")
    if path.suffix.lower().lstrip(".") not in kinds:
        raise ConfigError(f"--out {path}: the file type {path.suffix or '(none)'!r} is not one of "
                          f"{', '.join('.' + k for k in kinds)}")
    folder = Path(os.path.abspath(path)).parent
    if not folder.is_dir():
        above = folder
        while not above.exists():
            above = above.parent
        if not above.is_dir():
            raise ConfigError(f"--out {path}: cannot be created: {above} is a file, not a folder")
        raise ConfigError(f"--out {path}: its folder {folder} does not exist")
    if not os.access(path if path.exists() else folder, os.W_OK):
        raise ConfigError(f"--out {path}: {'the file' if path.exists() else folder} is not writable")


def _add_arguments(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("runs", nargs="+", type=_path, help="run folders (runs/<config>_seed<N>)")
    ap.add_argument("--out", type=_path, default="curves.png", help="the image (default curves.png)")


def main(argv=None) -> int:
    """``python -m agents.training.curves RUN ... [--out PNG]``: the runs and --out are checked before the
    image is touched; a bad argument is one error line, exit code 2."""
    ap = _OneLineParser(prog="python -m agents.training.curves", description=__doc__.splitlines()[0])
    _add_arguments(ap)
    args = ap.parse_args(argv)
    runs = [Path(r) for r in args.runs]
    try:
        missing = [str(r) for r in runs if not (r / "validation" / "costs.csv").is_file()]
        if missing:
            raise ConfigError(f"no validation/costs.csv in {missing} (runs of agents.training.train)")
        check_image_path(Path(args.out))
        curve_bands(runs)  # every curve read and checked before the image is touched
    except ConfigError as exc:
        ap.error(str(exc))
    plot_learning_curves(runs, Path(args.out))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
