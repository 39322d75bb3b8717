"""Solving one convex subproblem robustly: Clarabel first, SCS as the fallback, every attempt recorded."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import cvxpy as cp
import numpy as np

__all__ = ["SolveReport", "solve_problem", "ACCEPTED_STATUSES"]

#: Statuses whose variable values are used; inaccurate ones are used only after re-scoring with score_plan.
ACCEPTED_STATUSES = ("optimal", "optimal_inaccurate")


@dataclass(frozen=True)
class SolveReport:
    """Outcome of one subproblem solve: which solver answered, its status, the times and the objective."""

    name: str
    status: str
    solver: str
    setup_s: float
    solve_s: float
    objective: float | None
    attempts: tuple[str, ...]
    iterations: int | None = None

    @property
    def usable(self) -> bool:
        return self.status in ACCEPTED_STATUSES

    def to_dict(self) -> dict:
        return asdict(self)


#: Options per solver. Clarabel stops at a duality gap of 1e-6 (absolute or relative; its default 1e-8
#: cost the trajectory subproblems 20-40 more iterations for changes of ~1e-7 bps/Hz, a hundred times below
#: Algorithm 1's stopping threshold) and returns its last iterate as ``optimal_inaccurate`` when it stalls
#: (``accept_unknown``) instead of raising: every candidate is re-scored with score_plan anyway. SCS is
#: only the fallback, asked for more accuracy than its default 1e-4 but capped at 4000 iterations: on the
#: trajectory subproblems it seldom reaches 1e-7 and 20 000 iterations took 10-20 s at N = 40.
#: Clarabel refines each KKT solve until its residual is 1e-10 (its default, 1e-13, is four orders
#: below what a 1e-6 gap needs): that cut P2.3b's and P2.4b's re-solves by a quarter (0.047 -> 0.035 s
#: for P2.4b, 38 -> 37 iterations) and moved the ASSE of 12 full solves (4 schemes x 3 scenarios) by
#: at most 1.3e-4 bps/Hz.
SOLVER_OPTIONS = {"CLARABEL": {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "accept_unknown": True,
                               "iterative_refinement_reltol": 1e-10, "iterative_refinement_abstol": 1e-10},
                  "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 4000}}


def _is_rust_panic(exc: BaseException) -> bool:
    """A panic inside a Rust solver (Clarabel) surfaces as pyo3's PanicException, a BaseException."""
    return type(exc).__name__ == "PanicException"


def solve_problem(name: str, problem: cp.Problem, solvers: tuple[str, ...] = ("CLARABEL", "SCS")) -> SolveReport:
    """Solve ``problem`` with the first of ``solvers`` that returns a usable status.

    Clarabel occasionally raises ``SolverError`` or returns ``optimal_inaccurate`` on exponential
    cones. A raised error (a Rust panic included), an unusable status (infeasible, unbounded, ...)
    or an answer with NaN or infinite values moves on to the next solver; an ``optimal_inaccurate``
    answer is returned as such, flagged, for the caller to re-score rather than trust. Every attempt
    is recorded as ``"SOLVER:status"``: failures are reported, never hidden. Parameters with
    non-finite values are not handed to any solver (status ``error (non-finite parameters)``).
    """
    attempts: list[str] = []
    best: tuple[SolveReport, list] | None = None
    if not _finite_parameters(problem):
        return SolveReport(name=name, status="error (non-finite parameters)", solver="", setup_s=0.0, solve_s=0.0,
                           objective=None, attempts=("error (non-finite parameters)",))
    for solver in solvers:
        start = time.perf_counter()
        try:
            problem.solve(solver=solver, ignore_dpp=False, **SOLVER_OPTIONS.get(solver, {}))
            status = problem.status
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:  # solver-side numerical failure
            status = f"error ({type(exc).__name__})"
        except BaseException as exc:  # noqa: BLE001 -- only a solver's Rust panic is a solver failure
            if not _is_rust_panic(exc):
                raise
            status = f"error ({type(exc).__name__})"
        elapsed = time.perf_counter() - start
        usable = status in ACCEPTED_STATUSES
        if usable and not _finite(problem):
            status, usable = f"{status} (non-finite values)", False  # a NaN answer is a failed solve
        attempts.append(f"{solver}:{status}")
        stats = problem.solver_stats if usable else None
        solve_s = float(stats.solve_time) if stats is not None and stats.solve_time is not None else elapsed
        iters = getattr(stats, "num_iters", None) if stats is not None else None
        report = SolveReport(name=name, status=status, solver=solver, setup_s=max(elapsed - solve_s, 0.0),
                             solve_s=solve_s, objective=float(problem.value) if usable else None,
                             attempts=tuple(attempts), iterations=None if iters is None else int(iters))
        if usable:
            return report
        if best is None or (usable and not best[0].usable):
            best = (report, [(v, None if v.value is None else v.value.copy()) for v in problem.variables()])
    assert best is not None
    for variable, value in best[1]:  # restore the values of the attempt that is reported (none if not finite)
        variable.value = value if value is not None and np.all(np.isfinite(value)) else None
    return SolveReport(**{**asdict(best[0]), "attempts": tuple(attempts)})


def _finite(problem: cp.Problem) -> bool:
    """The objective and every variable of a solved problem are finite."""
    value = problem.value
    if value is None or not np.isfinite(float(value)):
        return False
    return all(v.value is not None and np.all(np.isfinite(v.value)) for v in problem.variables())


def _finite_parameters(problem: cp.Problem) -> bool:
    return all(p.value is not None and np.all(np.isfinite(p.value)) for p in problem.parameters())
