"""The one argument-error parser of every command: ``sc-gym <command>`` (``sc_gym.apps.cli``) and
each command module's own ``main(argv)`` (``python -m agents.train`` ...).  A usage error is one
line, ``<prog>: error: <message> (see '<prog> --help')``, exit code 2; so is a
:class:`~sc_gym.physics.params.ConfigError` that a command raises."""

from __future__ import annotations

import argparse
from typing import Callable, Optional

from sc_gym.physics.params import ConfigError

__all__ = ["OneLineErrorParser", "command_main"]


class OneLineErrorParser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line: ``<prog>: error: <message> (see ...)``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def command_main(prog: str, description: str, add_arguments: Callable, run: Callable,
                 argv: Optional[list] = None) -> int:
    """Parse ``argv`` with the command's options and run it; returns the exit code."""
    parser = OneLineErrorParser(prog=prog, description=description)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        parser.error(str(exc))
