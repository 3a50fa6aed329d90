"""``python -m agents.tune``: a hyperparameter search; the command is :mod:`sc_gym.apps.commands.tune`, the
library :mod:`agents.training.tune` (whose public names this module re-exports, so that older code and the shipped
models that refer to ``agents.tune`` keep working)."""

import sys

from agents.training.tune import *  # noqa: F401,F403
from agents.training.tune import __all__  # noqa: F401

if __name__ == "__main__":  # pragma: no cover
    from sc_gym.apps.commands.tune import main

    sys.exit(main())
