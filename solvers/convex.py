"""Solving one convex subproblem robustly: Clarabel first, SCS as the fallback, every attempt recorded."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import cvxpy as cp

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

    @property
    def usable(self) -> bool:
        return self.status in ACCEPTED_STATUSES

    def to_dict(self) -> dict:
        return asdict(self)


#: Options per solver: SCS is only the fallback, asked for more accuracy than its default 1e-4.
SOLVER_OPTIONS = {"CLARABEL": {}, "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 20_000}}


def solve_problem(name: str, problem: cp.Problem, solvers: tuple[str, ...] = ("CLARABEL", "SCS")) -> SolveReport:
    """Solve ``problem`` with the first of ``solvers`` that returns a usable status.

    Clarabel occasionally raises ``SolverError`` or returns ``optimal_inaccurate`` on exponential
    cones. A raised error or an unusable status (infeasible, unbounded, ...) moves on to the next
    solver; an ``optimal_inaccurate`` answer is returned as such, flagged, for the caller to re-score
    rather than trust. Every attempt is recorded as ``"SOLVER:status"``: failures are reported,
    never hidden.
    """
    attempts: list[str] = []
    best: tuple[SolveReport, list] | None = None
    for solver in solvers:
        start = time.perf_counter()
        try:
            problem.solve(solver=solver, ignore_dpp=False, **SOLVER_OPTIONS.get(solver, {}))
            status = problem.status
        except (cp.error.SolverError, ArithmeticError, ValueError) as exc:  # solver-side numerical failure
            status = f"error ({type(exc).__name__})"
        elapsed = time.perf_counter() - start
        attempts.append(f"{solver}:{status}")
        usable = status in ACCEPTED_STATUSES
        stats = problem.solver_stats if usable else None
        solve_s = float(stats.solve_time) if stats is not None and stats.solve_time is not None else elapsed
        report = SolveReport(name=name, status=status, solver=solver, setup_s=max(elapsed - solve_s, 0.0),
                             solve_s=solve_s, objective=float(problem.value) if usable else None,
                             attempts=tuple(attempts))
        if usable:
            return report
        if best is None or (usable and not best[0].usable):
            best = (report, [(v, None if v.value is None else v.value.copy()) for v in problem.variables()])
    assert best is not None
    for variable, value in best[1]:  # restore the values of the attempt that is reported
        variable.value = value
    return SolveReport(**{**asdict(best[0]), "attempts": tuple(attempts)})
