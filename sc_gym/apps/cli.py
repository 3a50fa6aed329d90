"""The ``sc-gym`` command line.

Sub-commands import what they need lazily, so ``import sc_gym`` stays light:

* ``sc-gym demo``: the physics demo (paper Fig. 3 and Fig. 6 on our rig, every impact model).
* ``sc-gym paper --out DIR``: the paper's figures and REPORT.md (``sc_gym.apps.paper``).
* ``sc-gym evaluate [--quick] [--out DIR] [--seeds N] [--agents PATH ...]``: the evaluation harness
  (``agents.evaluate``): every classical controller and every trained agent over the suite.
"""

from __future__ import annotations

import argparse
import sys


def _demo(args: argparse.Namespace) -> int:
    from .demo import main as demo_main

    return demo_main(fast=args.fast)


def _paper(args: argparse.Namespace) -> int:
    from .paper import main as paper_main

    return paper_main(["--out", args.out] + (["--fast"] if args.fast else []))


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "evaluate":  # its own argument parser (python -m agents.evaluate)
        from agents.evaluate import main as evaluate_main

        return int(evaluate_main(argv[1:]) or 0)
    parser = argparse.ArgumentParser(prog="sc-gym", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="physics demo: fig3 / fig6 numbers for every impact model")
    p.add_argument("--fast", action="store_true", help="rk4 only (skip the reference integrator)")
    p.set_defaults(func=_demo)
    p = sub.add_parser("paper", help="reproduce the paper's figures 3-8 and Table 1 into DIR")
    p.add_argument("--out", default="results/paper", help="output folder (default results/paper)")
    p.add_argument("--fast", action="store_true", help="reduced size (for tests)")
    p.set_defaults(func=_paper)
    sub.add_parser("evaluate", help="evaluate controllers and agents (see sc-gym evaluate --help)")
    args = parser.parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
