"""The oracle's evaluation cells: one optimal-control solve per (task, impact, plant seed) of the
suite, cached in ``results/oracle/``, and the optimality gaps it gives (see ``docs/oracle.md``).

* ``cache``: a cell's key, its file, its cached cost, the summary table;
* ``episodes``: a cell's env, the warm starts' closed-loop episodes and the open-loop replay;
* ``problem``: building the cell's problem (contact laws, fine-sub-step windows);
* ``solve``: the staged solve (:func:`solve_cell`).

The command is ``sc-gym oracle`` (``sc_gym.apps.commands.oracle``).
"""

from agents.oracle.cache import (
    CACHE_DIR,
    DEFAULT_VERSION,
    ENV_IDS,
    WARM_STARTS,
    cache_path,
    cell_env,
    cell_key,
    oracle_cost,
    rig_hash,
    summary_table,
)
from agents.oracle.episodes import replay, run_controller
from agents.oracle.problem import build_problem
from agents.oracle.solve import solve_cell

__all__ = ["CACHE_DIR", "DEFAULT_VERSION", "ENV_IDS", "WARM_STARTS", "build_problem", "cache_path", "cell_env",
           "cell_key", "oracle_cost", "replay", "rig_hash", "run_controller", "solve_cell", "summary_table"]
