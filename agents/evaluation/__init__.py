"""Evaluation: the suite of cells and the evaluated entries (``evaluate``, ``rollout``), running it
resumably over processes or Ray (``suite_run``, ``executor``), the episode metrics (``metrics``),
the statistics (``statistics``: paired tests and rliable) and the tables and plots (``report``).
See ``docs/agents.md``."""
