"""``sc-gym oracle``: the command over :mod:`agents.oracle` (its options, ``run`` and ``main``).

The optimal-control oracle of one evaluation cell (docs/agents.md, docs/oracle.md): warm starts from classical
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import sc_gym
from agents.oracle.cache import CACHE_DIR, DEFAULT_VERSION, DESCRIPTION, ENV_IDS, WARM_STARTS, cache_path, oracle_cost
from agents.oracle.solve import solve_cell
from sc_gym.apps.commands.parser import check_out_folder, command_main, int_at_least, path_text
from sc_gym.physics.params import ConfigError
from sc_gym.oracle.problem import OracleError

__all__ = ["add_arguments", "run", "main"]


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``sc-gym oracle``."""
    ap.add_argument("--task", choices=["position", "speed"], required=True)
    ap.add_argument("--impact", choices=["none", "gmb", "cfm", "cfm_emc"], required=True)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--seed", type=int_at_least(0), default=None, help="a randomized plant draw (evaluation seed); default nominal")
    g.add_argument("--seeds", type=int_at_least(1), default=None, help="the first N evaluation seeds' draws (1000000 up)")
    ap.add_argument("--reward-version", choices=sorted(ENV_IDS), default=DEFAULT_VERSION,
                    help=f"the env whose reward is solved and replayed: v1 = {sc_gym.ENV_ID_V1} (default), v0 = {sc_gym.ENV_ID}")
    ap.add_argument("--warm-start", action="append", default=None, metavar="NAME",
                    help="solve only from this warm start (repeatable; default all: "
                         + "; ".join(f"{t} {', '.join(n)}" for t, n in WARM_STARTS.items()) + ", oracle_none)")
    ap.add_argument("--max-iter", type=int_at_least(1), default=150, help="solver iterations per solve (>= 1)")
    ap.add_argument("--out", type=path_text, default=None, help="cache folder (default results/oracle)")
    ap.add_argument("--resume", action="store_true",
                    help="skip the cells whose solution is already cached (a long --seeds job resumes cell by cell)")


def run(args: argparse.Namespace) -> int:
    """``sc-gym oracle``: solve and cache the cell(s); 1 when a cell has no solution (nothing written)."""
    allowed = list(WARM_STARTS[args.task]) + ["oracle_none"]
    unknown = [w for w in args.warm_start or [] if w not in allowed]
    if unknown:
        raise ConfigError(f"--warm-start {', '.join(unknown)}: the {args.task} task's warm starts are {allowed}")
    seeds = [args.seed] if args.seeds is None else range(1_000_000, 1_000_000 + args.seeds)  # lazy: any N fits
    out = Path(args.out) if args.out is not None else None
    # the cache folder and the first cell's file, before the solves (minutes) that would write there
    check_out_folder("--out", out or CACHE_DIR, "the cells' <key>.json")
    first = cache_path(args.task, args.impact, seeds[0], out, args.reward_version)
    if first.is_dir():
        raise ConfigError(f"--out {first.parent}: {first} is a folder; the cell's cache file is written there")
    status = 0
    for seed in seeds:
        cell = f"{args.task}/{args.impact}/{'nominal' if seed is None else seed}"
        if args.resume and oracle_cost(args.task, args.impact, seed, out, args.reward_version) is not None:
            print(f"[oracle] {cell}: cached in {cache_path(args.task, args.impact, seed, out, args.reward_version)}; "
                  "skipped (--resume)", flush=True)
            continue
        try:
            solve_cell(args.task, args.impact, seed, max_iter=args.max_iter, cache_dir=out,
                       log=lambda s: print(s, flush=True), version=args.reward_version, warm_starts=args.warm_start)
        except OracleError as exc:  # iterations 0: raised by the cell's solve itself, status is its reason
            why = exc.status if exc.iterations == 0 else f"no solution ({exc})"
            print(f"[oracle] {cell}: {why}; nothing written", flush=True)
            status = 1
    return status


def main(argv=None) -> int:
    """``sc-gym oracle ...``: a bad argument exits with the usage and one error line."""
    return command_main("sc-gym oracle", DESCRIPTION, add_arguments, run, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


