"""The optimal-control oracle (CasADi, IPOPT): the open-loop optimum of one episode of the env's
task on a known plant, the lower bound the evaluation's optimality gap divides by
(see ``docs/oracle.md``).  ``model``: the CasADi model of the plant; ``problem``: the problem,
its objective terms and the solve.  Importing this package does not import CasADi."""

from sc_gym.oracle.problem import (
    ContactLaw,
    OracleError,
    OracleProblem,
    OracleSolution,
    OracleTask,
    checked_currents,
    objective_terms,
    simulate_open_loop,
    solve,
)

__all__ = ["ContactLaw", "OracleError", "OracleProblem", "OracleSolution", "OracleTask", "checked_currents",
           "objective_terms", "simulate_open_loop", "solve"]
