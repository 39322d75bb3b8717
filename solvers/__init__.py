"""Model-based solvers for the dual-UAV problem: the paper's BCD/SCA algorithm and its benchmarks.

``solve(scenario, SolverSettings(scheme=...))`` runs Algorithm 1 (schemes: proposed, fuoj, ujnp,
uj2d) and returns a :class:`SolveResult`; :class:`BCDPolicy` plays it in ``DualUAVSecure-v0``.
Command line: ``python -m solvers solve [--scenario S.json] [--scheme proposed] --out R.json``.
"""

from .bcd import BCDSolver, SolverError, SolverSettings, blocks_of
from .initial import SCHEMES, initial_plan
from .policy import BCDPolicy
from .result import SolveResult, cache_key, default_cache_dir, solve

__all__ = ["BCDPolicy", "BCDSolver", "SCHEMES", "SolveResult", "SolverError", "SolverSettings", "blocks_of",
           "cache_key", "default_cache_dir", "initial_plan", "solve"]
