"""The optimal-control oracle of one evaluation cell (docs/agents.md, docs/oracle.md): warm starts from classical
controllers (and the cell's no-impact oracle solution), IPOPT solves (``sc_gym.oracle.problem``), open-loop replay in the real env, a JSON cache.

A cell is (task, impact, plant = nominal or one evaluation seed's randomized draw) on the ``lab``
scenario with the reward of one env version: ``v1`` (``SliderCrankImpact-v1``, the default) or
``v0`` (``SliderCrankImpact-v0``, whose cached cells stay as they were solved).  For each
warm-start controller the classical episode runs in that env (``ResidualWrapper`` with zero
residual, as ``agents.evaluation.evaluate`` runs it); its applied currents
warm-start a solve; the optimal currents are **replayed open-loop in the real env** and the best
replayed cost is the oracle's cost.  The cache ``results/oracle/<key>.json`` (the key ends in the reward
version and the rig's hash) holds the currents,
the replayed cost and its reward terms, IPOPT's status, iterations and wall time, and the
warm starts' costs.  A failed solve writes nothing.

CLI: ``sc-gym oracle --task position --impact cfm [--seed N | --seeds N] [--reward-version v0|v1]``.

The oracle cache of the evaluation cells: a cell's key (task, impact, plant seed, reward version and the rig's hash), its JSON file in ``results/oracle/``, the cached cost, and the summary table (see ``docs/oracle.md``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path
from typing import Optional

import gymnasium as gym
import numpy as np

import sc_gym

__all__ = ["WARM_STARTS", "SCENARIO", "ENV_IDS", "DEFAULT_VERSION", "CACHE_DIR", "DESCRIPTION", "reset_seed", "env_id", "cell_env", "rig_hash", "cell_key", "cache_path", "listed", "oracle_cost", "summary_table"]


#: classical controllers whose episodes warm-start the solves, per task
WARM_STARTS = {"position": ("lqr", "vsc_stabilizer"), "speed": ("vsc_speed", "pid_speed")}


SCENARIO = "lab"


#: reward version -> the env whose reward the oracle minimises and whose replay prices it
ENV_IDS = {"v0": sc_gym.ENV_ID, "v1": sc_gym.ENV_ID_V1}


DEFAULT_VERSION = "v1"


CACHE_DIR = Path(__file__).resolve().parents[2] / "results" / "oracle"


#: one line for ``--help`` and the command tree
DESCRIPTION = __doc__.split("\n\n")[0].replace("\n", " ")


def reset_seed(seed: Optional[int]) -> int:
    return 0 if seed is None else int(seed)


def env_id(version: str) -> str:
    """The env id of a reward version ("v0" or "v1"), or a clear ValueError."""
    if version not in ENV_IDS:
        raise ValueError(f"version = {version!r}: must be one of {list(ENV_IDS)} (the reward of {list(ENV_IDS.values())})")
    return ENV_IDS[version]


def cell_env(task: str, impact: str, seed: Optional[int], version: str = DEFAULT_VERSION):
    """The raw env of the cell (randomized draw when ``seed`` is given), reset with its seed."""
    env = gym.make(env_id(version), task=task, impact=impact, scenario=SCENARIO,
                   randomize=seed is not None, disable_env_checker=True)
    env.reset(seed=reset_seed(seed))
    return env


def rig_hash(rig) -> str:
    """Short hash of the nominal rig's fields (part of the cache key)."""
    blob = json.dumps(dataclasses.asdict(rig), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:10]


def cell_key(task: str, impact: str, seed: Optional[int] = None, version: str = DEFAULT_VERSION) -> str:
    """Cache key of a cell: task, impact, plant draw, scenario, reward version, rig."""
    env_id(version)
    plant = "nominal" if seed is None else f"seed{int(seed)}"
    return f"{task}_{impact}_{plant}_{SCENARIO}_{version}_{rig_hash(sc_gym.load_rig())}"


def cache_path(task: str, impact: str, seed: Optional[int] = None, cache_dir: Optional[Path] = None,
               version: str = DEFAULT_VERSION) -> Path:
    return Path(cache_dir or CACHE_DIR) / f"{cell_key(task, impact, seed, version)}.json"


def listed(u):
    return None if u is None else [float(x) for x in u]


def oracle_cost(task: str, impact: str, seed: Optional[int] = None, cache_dir: Optional[Path] = None,
                version: str = DEFAULT_VERSION) -> Optional[float]:
    """The cached oracle cost of a cell under the reward ``version`` ("v1" or "v0"; its env replay),
    or None where no solution is cached."""
    path = cache_path(task, impact, seed, cache_dir, version)
    if not path.exists():
        return None
    cost = json.loads(path.read_text()).get("cost")
    return float(cost) if cost is not None and math.isfinite(cost) else None


def summary_table(metrics_csv: Optional[Path] = None, cache_dir: Optional[Path] = None,
                  version: str = DEFAULT_VERSION) -> str:
    """Markdown table of the cached nominal cells of the reward ``version`` beside the classical
    controllers' costs: v0, the evaluation's ``metrics.csv`` (nominal rows; mean over its seeds);
    v1, the classical episodes the cache recorded (the nominal plant is deterministic)."""
    import csv

    v1 = env_id(version) != sc_gym.ENV_ID
    names = ("tracking", "vibration", "speed", "current", "current_rate") if v1 else ("tracking", "vibration", "current")
    rows = []
    if not v1:
        path = Path(metrics_csv or CACHE_DIR.parent / "eval" / "metrics.csv")
        rows = [r for r in csv.DictReader(path.open()) if r["randomized"] == "0" and not r["controller"].startswith("agent:")]
    lines = ["| task | impact | oracle cost | " + " | ".join(n.replace("_", " ") for n in names)
             + " | best classical | warm starts (oracle cost) | IPOPT (iterations, s) |",
             "|---|---|---|" + "---|" * len(names) + "---|---|---|"]
    for task in ("position", "speed"):
        for impact in ("none", "gmb", "cfm", "cfm_emc"):
            p = cache_path(task, impact, None, cache_dir, version)
            if not p.exists():
                lines.append(f"| {task} | {impact} | (not solved) |" + " |" * len(names) + " | | |")
                continue
            rec = json.loads(p.read_text())
            cls = {}
            for r in rows:
                if r["task"] == task and r["impact"] == impact:
                    cls.setdefault(r["controller"], []).append(float(r["cost"]))
            for n, c in rec.get("classical", {}).items() if v1 else ():
                cls[n] = [c["cost"]]
            name, cost = min(((n, float(np.mean(v))) for n, v in cls.items()), key=lambda t: t[1])
            t = rec["terms"]
            per = {}
            for r in rec["runs"]:
                if not r.get("failed") and not r.get("replay_diverged"):
                    per[r["warm_start"]] = min(per.get(r["warm_start"], math.inf), r["replayed_cost"])
            warm = ", ".join(f"{k} {v:.3f}" for k, v in per.items())
            ipopt = "; ".join(f"{r['warm_start']} s{r.get('stage', 1)}: {r['iterations']}, {r.get('wall_s', float('nan')):.0f}"
                              for r in rec["runs"] if not r.get("failed"))
            split = " | ".join(f"{t[n]:.3f}" if n in t else "–" for n in names)
            lines.append(f"| {task} | {impact} | {rec['cost']:.3f} | {split} | "
                         f"{name} {cost:.3f} ({100 * (1 - rec['cost'] / cost):.0f} % lower) | {warm} | {ipopt} |")
    return "\n".join(lines)

