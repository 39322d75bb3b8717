"""Model-based solvers for the dual-UAV problem: the paper's BCD/SCA algorithm and its benchmarks.

``solve(scenario, SolverSettings(scheme=...))`` runs Algorithm 1 (schemes: proposed, fuoj, ujnp,
uj2d) and returns a :class:`SolveResult`; :class:`BCDPolicy` plays it in ``DualUAVSecure-v0``;
:func:`shipped_result` answers from the results shipped with the suites; :func:`solve_many` solves
many scenarios serially, on worker processes or on Ray. Command line: ``python -m solvers solve
[--scenario S.json] [--scheme proposed] --out R.json`` and ``python -m solvers suite NAME|DIR --out DIR
[--jobs N] [--ray [ADDRESS]]``.
"""

from .bcd import BCDSolver, SolverError, SolverSettings, blocks_of
from .initial import SCHEMES, initial_plan
from .policy import BCDPolicy
from .result import SolveResult, cache_key, default_cache_dir, solve
from .shipped import shipped_result
from .sweep import solve_many

__all__ = ["BCDPolicy", "BCDSolver", "SCHEMES", "SolveResult", "SolverError", "SolverSettings", "blocks_of",
           "cache_key", "default_cache_dir", "initial_plan", "shipped_result", "solve", "solve_many"]
