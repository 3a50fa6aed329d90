"""The ``main(argv)`` of the agents' command modules (``python -m agents.train``, ``agents.evaluate``):
one argparse parser over the module's ``add_arguments`` and ``run``; a bad argument or a
:class:`~sc_gym.params.ConfigError` exits with the usage and one error line (code 2)."""

from __future__ import annotations

import argparse
from typing import Callable, Optional

from sc_gym.params import ConfigError

__all__ = ["command_main"]


def command_main(prog: str, description: str, add_arguments: Callable, run: Callable,
                 argv: Optional[list] = None) -> int:
    """Parse ``argv`` with the command's options and run it; returns the exit code."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except ConfigError as exc:
        parser.error(str(exc))
