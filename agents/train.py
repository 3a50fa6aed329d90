"""``python -m agents.train``: train one agent; the command is :mod:`sc_gym.apps.commands.train`, the
library :mod:`agents.training.train` (whose public names this module re-exports, so that older code and the shipped
models that refer to ``agents.train`` keep working)."""

import sys

from agents.training.train import *  # noqa: F401,F403
from agents.training.train import __all__  # noqa: F401

if __name__ == "__main__":  # pragma: no cover
    from sc_gym.apps.commands.train import main

    sys.exit(main())
