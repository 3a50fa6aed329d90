"""The oracle's cells: one optimal-control solve per (task, impact, seed) of the suite, its cache
in ``results/oracle/`` and the optimality gaps (``cells``).  See ``docs/oracle.md``."""
