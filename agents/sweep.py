"""``python -m agents.sweep``: a seed sweep; the command is :mod:`sc_gym.apps.commands.sweep`, the
library :mod:`agents.training.sweep` (whose public names this module re-exports, so that older code and the shipped
models that refer to ``agents.sweep`` keep working)."""

import sys

from agents.training.sweep import *  # noqa: F401,F403
from agents.training.sweep import __all__  # noqa: F401

if __name__ == "__main__":  # pragma: no cover
    from sc_gym.apps.commands.sweep import main

    sys.exit(main())
