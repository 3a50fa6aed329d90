"""``python -m agents.evaluate``: the evaluation harness; the command is :mod:`sc_gym.apps.commands.evaluate`, the
library :mod:`agents.evaluation.evaluate` (whose public names this module re-exports, so that older code and the shipped
models that refer to ``agents.evaluate`` keep working)."""

import sys

from agents.evaluation.evaluate import *  # noqa: F401,F403
from agents.evaluation.evaluate import __all__  # noqa: F401

if __name__ == "__main__":  # pragma: no cover
    from sc_gym.apps.commands.evaluate import main

    sys.exit(main())
