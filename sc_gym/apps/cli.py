"""The ``sc-gym`` command line: one argparse tree over the command modules.

* ``sc-gym train --algo ALGO --config FILE [--seed N] ...``: train an SB3 agent (``agents.training.train``).
* ``sc-gym sweep --configs FILE ... [--seeds N ...] [--executor ray]``: a seed sweep (``agents.training.sweep``).
* ``sc-gym evaluate [--quick] [--out DIR] [--seeds N] [--agents PATH ...]``: the evaluation harness,
  the main job (``agents.evaluation.evaluate``): every classical controller and every trained agent over the suite.
* ``sc-gym paper [--out DIR] [--fast]``: the paper's figures and REPORT.md (``sc_gym.apps.paper``).
* ``sc-gym demo [--fast]``: the physics demo (paper Fig. 3 and Fig. 6 on our rig, every impact model).
* ``sc-gym oracle --task T --impact I [--seed N | --seeds N]``: solve and cache an optimal-control
  oracle cell (``agents.oracle``).

A command is a module with ``add_arguments(parser)`` and ``run(args) -> int`` (each also has a
``main(argv)`` on the same two functions, e.g. ``python -m agents.train``); :data:`COMMANDS` lists
them.  A module that has only ``main(argv)`` mounts as a pass-through command (its argv goes to
``main`` unparsed), for commands that parse their own arguments.  A bad
argument, or a :class:`~sc_gym.physics.params.ConfigError` from a command, exits with one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass
from typing import List, Optional

from sc_gym.apps.commands.parser import OneLineErrorParser
from sc_gym.physics.params import ConfigError


@dataclass(frozen=True)
class Command:
    """One sub-command of ``sc-gym``.

    Attributes
    ----------
    name : str
        The sub-command (``sc-gym <name>``).
    module : str
        Its module: ``add_arguments(parser)`` and ``run(args) -> int``, or (``passthrough``) only
        ``main(argv) -> int``.
    help : str
        One line for ``sc-gym --help``.
    passthrough : bool
        Hand the rest of the command line to ``module.main`` instead of parsing it here.
    """

    name: str
    module: str
    help: str
    passthrough: bool = False

    def load(self):
        """Import the command's module."""
        return importlib.import_module(self.module)


#: the command tree, in ``--help`` order
COMMANDS = (
    Command("train", "sc_gym.apps.commands.train", "train an SB3 agent from a YAML config (configs/agents/)"),
    Command("sweep", "sc_gym.apps.commands.sweep", "train agent configs over many seeds in parallel (process pool or Ray)"),
    Command("evaluate", "sc_gym.apps.commands.evaluate", "evaluate every controller and agent over the suite (the main job)"),
    Command("paper", "sc_gym.apps.paper", "reproduce the paper's figures 3-8, §5.2 and Table 1 into DIR"),
    Command("demo", "sc_gym.apps.demo", "physics demo: fig3 / fig6 numbers for every impact model"),
    Command("oracle", "sc_gym.apps.commands.oracle", "solve one cell's optimal-control oracle (docs/oracle.md) into results/oracle/"),
)


#: ``sc-gym --help``'s description
DESCRIPTION = "Motion-control benchmark of the motor-driven flexible slider-crank mechanism under impact"


def _mount(sub, cmd: Command) -> None:
    """Add ``cmd``'s sub-parser to the tree."""
    if cmd.passthrough:
        sub.add_parser(cmd.name, help=cmd.help, description=cmd.help, add_help=False)  # main() dispatches it
        return
    module = cmd.load()
    p = sub.add_parser(cmd.name, help=cmd.help, description=getattr(module, "DESCRIPTION", cmd.help))
    module.add_arguments(p)
    p.set_defaults(run=module.run, command_parser=p)


def build_parser(commands=COMMANDS) -> argparse.ArgumentParser:
    """The ``sc-gym`` parser with one sub-parser per command."""
    parser = OneLineErrorParser(prog="sc-gym", description=DESCRIPTION)
    sub = parser.add_subparsers(dest="command_name", metavar="command", required=True)
    for cmd in commands:
        _mount(sub, cmd)
    return parser


def main(argv: Optional[List[str]] = None, commands=COMMANDS) -> int:
    """Run ``sc-gym`` on ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    passthrough = {c.name: c for c in commands if c.passthrough}
    if argv and argv[0] in passthrough:
        return int(passthrough[argv[0]].load().main(argv[1:]) or 0)
    args, extra = build_parser(commands).parse_known_args(argv)
    if extra:  # reported by the command's parser, which saw them
        args.command_parser.error(f"unrecognized arguments: {' '.join(extra)}")
    try:
        return int(args.run(args) or 0)
    except ConfigError as exc:
        args.command_parser.error(str(exc))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
