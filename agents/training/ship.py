"""Copy finished runs into the shipped-agent layout (``agents/pretrained/``, docs/agents.md).

    python -m agents.training.ship runs/sweep20/ppo_position_distill_seed* [--to agents/pretrained]

Each run folder ``<config>_seed<N>`` gives ``<to>/<config>_seed<N>/`` with ``model.zip``,
``config.yaml``, ``obs_normalizer.npz`` (when trained with normalized observations) and the
learning curve ``validation/costs.csv`` (and, after a policy search, ``search/`` with its curve
``search/validation/costs.csv``, its generations and its result; behind a contact gate, the
gate's start ``contact_gate/start.zip``).  A run that started from a distilled policy
(``<run>/distill/distilled.zip``) also gives its start as an agent of its own,
``<to>/<config>_start_seed<N>/`` (the distilled policy and its normalizer, the config renamed
``<config>_start``), and ``distill/rounds.csv``, the DAgger curve: per round the mixture weight,
the episodes, the labels so far, the mean cost of the round's rollouts, and the validation of the
student fitted after it (``selected``: the round shipped as the start).
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from agents.agent import check_agent, load_config
from agents.contact_gate import START_FILE as GATE_START_FILE
from agents.scenario_switch import SWITCH_FIELDS

__all__ = ["ship_run", "ship_switch", "dagger_rounds", "main"]


def dagger_rounds(distill_folder: Path) -> list:
    """Rows of a run's labelled rounds: round, beta, episodes, labels so far, the mean cost of the
    round's rollouts, and the validation cost and success of the student fitted after it, with
    ``selected`` = 1 on the distilled policy's round (``distill/validation.csv``)."""
    from agents.training.distill import DistillSettings

    folder = Path(distill_folder)
    beta = DistillSettings.of(load_config(folder.parent / "config.yaml")).beta
    rows, total = [], 0
    r = 0
    while (folder / "labels" / f"round{r}").is_dir():
        costs, n = [], 0
        for f in sorted((folder / "labels" / f"round{r}").glob("seed*.npz")):  # not a stopped write's temporary
            with np.load(f, allow_pickle=False) as z:
                costs.append(float(z["cost"]))
                n += len(z["obs"])
        total += n
        rows.append(dict(round=r, beta=1.0 if r == 0 else beta ** r, episodes=len(costs), labels=total,
                         mean_rollout_cost=float(np.mean(costs)) if costs else float("nan")))
        r += 1
    val = {}
    if (folder / "validation.csv").is_file():  # the rounds' students on the validation seeds
        with open(folder / "validation.csv", newline="", encoding="utf-8") as fh:
            val = {int(v["round"]): v for v in csv.DictReader(fh)}
    for row in rows:
        v = val.get(row["round"], {})
        row.update(validation_cost=float(v.get("mean_cost", "nan")), validation_success=float(v.get("success", "nan")),
                   selected=int(v.get("selected", 0)))
    return rows


def _copy_agent(src_model: Path, src_norm: Path, cfg: dict, dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src_model, dest / "model.zip")
    if src_norm.is_file():
        shutil.copyfile(src_norm, dest / "obs_normalizer.npz")
    (dest / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")


def ship_run(run: Path, to: Path) -> list:
    """Ship one finished run (and its distilled start, if any); returns the folders written."""
    run, to = Path(run), Path(to)
    if not (run / "model.zip").is_file() or not (run / "config.yaml").is_file():
        raise SystemExit(f"{run}: not a finished run (model.zip and config.yaml expected)")
    cfg = load_config(run / "config.yaml")
    out = to / run.name
    _copy_agent(run / "model.zip", run / "obs_normalizer.npz", cfg, out)
    (out / "validation").mkdir(exist_ok=True)
    shutil.copyfile(run / "validation" / "costs.csv", out / "validation" / "costs.csv")
    written = [out]
    if (run / "search" / "result.json").is_file():  # the policy search's curve (agents.training.policy_search)
        (out / "search" / "validation").mkdir(parents=True, exist_ok=True)
        optional = ("validation/nominal.csv",)  # the rig's costs: a search with `nominal: true`
        for name in ("result.json", "generations.csv", "validation/costs.csv") + optional:
            if name not in optional or (run / "search" / name).is_file():
                shutil.copyfile(run / "search" / name, out / "search" / name)
    if (run / GATE_START_FILE).is_file():  # the start behind the contact gate (agents.contact_gate)
        (out / GATE_START_FILE).parent.mkdir(exist_ok=True)
        shutil.copyfile(run / GATE_START_FILE, out / GATE_START_FILE)
    start = run / "distill" / "distilled.zip"
    if start.is_file():
        rows = dagger_rounds(run / "distill")
        (out / "distill").mkdir(exist_ok=True)
        if rows:
            with open(out / "distill" / "rounds.csv", "w", newline="", encoding="utf-8") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
        elif (run / "distill" / "rounds.csv").is_file():  # a run made of a shipped agent: its labels are not shipped
            shutil.copyfile(run / "distill" / "rounds.csv", out / "distill" / "rounds.csv")
        start_cfg = {**{k: v for k, v in cfg.items() if k not in ("policy_search", "contact_gate")},  # the start alone
                     "name": f"{cfg['name']}_start", "start_of": cfg["name"]}
        dest = to / f"{cfg['name']}_start_seed{cfg['seed']}"
        _copy_agent(start, run / "distill" / "obs_normalizer.npz", start_cfg, dest)
        written.append(dest)
    return written


def ship_switch(absent: Path, present: Path, dest: Path) -> Path:
    """Compose the scenario-switched agent ``dest`` (its folder name is its name) of two agent folders:
    ``absent``'s files (its curves included) with its config renamed and given the section
    ``scenario_switch: {p_present: p_present}``, and a copy of ``present`` in ``dest/p_present``.
    A start (``absent``'s config has ``start_of``) keeps it, as ``<name without _start>``.  The
    result is checked as :func:`agents.agent.load_agent` checks it; ``dest`` must not exist."""
    absent, present, dest = Path(absent), Path(present), Path(dest)
    if dest.exists():
        raise SystemExit(f"{dest} exists; a switched agent is written to a new folder")
    for folder in (absent, present):
        check_agent(folder)
    cfg = load_config(absent / "config.yaml")
    name = dest.name.rsplit("_seed", 1)[0]
    cfg = {**cfg, "name": name, "scenario_switch": {SWITCH_FIELDS[0]: "p_present"}}
    if "start_of" in cfg:
        cfg["start_of"] = name[:-len("_start")] if name.endswith("_start") else name
    shutil.copytree(absent, dest)
    shutil.copytree(present, dest / "p_present")
    (dest / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False), encoding="utf-8")
    try:
        check_agent(dest)
    except Exception:
        shutil.rmtree(dest)
        raise
    return dest


def main(argv: Sequence[str] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.training.ship", description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help="finished run folders (runs/<config>_seed<N>)")
    ap.add_argument("--to", default=str(Path(__file__).resolve().parents[1] / "pretrained"))
    ap.add_argument("--switch", nargs=3, metavar=("ABSENT", "PRESENT", "NAME"),
                    help="compose the scenario-switched agent <to>/NAME of two agent folders (agents.scenario_switch)")
    args = ap.parse_args(argv)
    if args.switch:
        absent, present, name = args.switch
        print(ship_switch(Path(absent), Path(present), Path(args.to) / name))
    elif not args.runs:
        ap.error("give run folders, or --switch ABSENT PRESENT NAME")
    for run in args.runs:
        for folder in ship_run(Path(run), Path(args.to)):
            print(folder)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
