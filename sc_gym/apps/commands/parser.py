"""The one argument-error parser of every command: ``sc-gym <command>`` (``sc_gym.apps.cli``) and
each command module's own ``main(argv)`` (``python -m agents.train`` ...).  A usage error is one
line, ``<prog>: error: <message> (see '<prog> --help')``, exit code 2; so is a
:class:`~sc_gym.physics.params.ConfigError` that a command raises."""

from __future__ import annotations

import argparse
from typing import Callable, Optional

from sc_gym.physics.params import ConfigError

__all__ = ["OneLineErrorParser", "command_main", "int_at_least"]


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


def int_at_least(low: int):
    """An argparse ``type``: a whole number >= ``low``, or the usage error
    ``argument --x: -1: must be a whole number >= 1`` (checked at parse time, before any work)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: must be a whole number >= {low}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{value}: must be a whole number >= {low}")
        return value

    parse.__name__ = f"whole number >= {low}"
    return parse
