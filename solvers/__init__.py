"""Model-based solvers for the dual-UAV problem: the paper's BCD/SCA algorithm and its benchmarks.

``solve(scenario, SolverSettings(scheme=...))`` runs Algorithm 1 (schemes: proposed, fuoj, ujnp,
uj2d) and returns a :class:`SolveResult`; :class:`BCDPolicy` plays it in ``DualUAVSecure-v0``;
:func:`shipped_result` answers from the results shipped with the suites; :func:`solve_many` solves
many scenarios serially, on worker processes or on Ray. Command line: ``python -m solvers solve
[--scenario S.json] [--scheme proposed] --out R.json`` and ``python -m solvers suite NAME|DIR --out DIR
[--jobs N] [--ray [ADDRESS]]``.
"""

import importlib

#: each public name and the submodule that defines it: imported on first use (PEP 562), so that `python -m
#: solvers` can catch Ctrl-C while cvxpy loads (solvers/__main__.py) and `import solvers` stays light
_EXPORTS = {"BCDSolver": "bcd", "SolverError": "bcd", "SolverSettings": "bcd", "blocks_of": "bcd",
            "SCHEMES": "initial", "initial_plan": "initial", "BCDPolicy": "policy", "SolveResult": "result",
            "cache_key": "result", "default_cache_dir": "result", "solve": "result", "shipped_result": "shipped",
            "solve_many": "sweep"}

__all__ = ["BCDPolicy", "BCDSolver", "SCHEMES", "SolveResult", "SolverError", "SolverSettings", "blocks_of",
           "cache_key", "default_cache_dir", "initial_plan", "shipped_result", "solve", "solve_many"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
