"""Algorithm 1: block coordinate descent over P2.1, P2.2b, P2.3b and P2.4b, with honest monotone steps."""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_secure_env import Plan, Scenario, score_plan
from uav_secure_env.plan import PlanError
from uav_secure_env.units import watt_to_dbw

from .convex import solve_problem
from .horizontal import HorizontalSubproblem
from .initial import SCHEMES, STARTS, initial_plan
from .params import NonFiniteParameterError
from .power import PowerSubproblem
from .schedule import ScheduleSubproblem
from .vertical import VerticalSubproblem

__all__ = ["SolverSettings", "SolverError", "BCDSolver", "blocks_of", "build_subproblem"]


class SolverError(RuntimeError, ValueError):
    """The solver cannot start (no feasible starting plan: the scenario is likely infeasible) or its
    result would hold non-finite values.

    A ValueError too, so that command-line tools report it as one line (``uav_secure_env.cli.run_cli``).
    ``violations`` maps each rejected start to ``{constraint: amount of violation}``.
    """

    def __init__(self, message: str, violations: dict | None = None):
        super().__init__(message)
        self.violations = violations or {}


def _infeasible_start_message(scenario: Scenario, scores: dict) -> str:
    """One line naming, per rejected start, each violated constraint of P1 with its value and limit."""
    parts = []
    for start, score in scores.items():
        items = []
        for name, amount in score.violations.items():
            c = score.constraints[name]
            items.append(f"{name} ({c.equation}: {c.value:.6g} {c.sense} {c.limit:.6g} fails by {amount:.3g})")
        parts.append(f"the {start} start violates {', '.join(items)}")
    hint = ""
    names = {n for score in scores.values() for n in score.violations}
    if "r_min" in names:
        hint = (f"; R_min = {scenario.r_min_bps_hz:g} bps/Hz may be out of reach at Gamma = "
                f"{watt_to_dbw(scenario.gamma_w):g} dBW (the GD powers that P tolerates) or with these budgets")
    return "no feasible starting plan: " + "; ".join(parts) + hint


@dataclass(frozen=True)
class SolverSettings:
    """Settings of Algorithm 1 (every field is part of the result's cache key).

    Attributes:
        scheme: "proposed" (all four blocks), "fuoj" (U's trajectory fixed at the start), "ujnp"
            (powers fixed at their start values, no P2.2b) or "uj2d" (altitudes fixed, no P2.4b).
        max_iterations: outer iterations of Algorithm 1 at most.
        epsilon: stop when an iteration with every block accepted raises the true ASSE by less than
            this fraction.
        horizontal_trust_m, vertical_trust_m: initial trust radii of P2.3b (per coordinate) and P2.4b.
            A rejected block halves its radius, an accepted one grows it by half, up to the initial.
        min_trust_m: a block whose radius falls below this is no longer tried.
        solvers: cvxpy solver names, tried in order (:func:`solvers.convex.solve_problem`).
        start: U's starting trajectory, "straight" or "tour" (:func:`~solvers.initial.initial_plan`).
    """

    scheme: str = "proposed"
    max_iterations: int = 40
    epsilon: float = 1e-5
    horizontal_trust_m: float = 30.0
    vertical_trust_m: float = 15.0
    min_trust_m: float = 0.5
    solvers: tuple[str, ...] = ("CLARABEL", "SCS")
    start: str = "straight"

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ValueError(f"settings.scheme: must be one of {list(SCHEMES)}, got {self.scheme!r}")
        if self.start not in STARTS:
            raise ValueError(f"settings.start: must be one of {list(STARTS)}, got {self.start!r}")
        if self.max_iterations < 1:
            raise ValueError(f"settings.max_iterations: must be >= 1, got {self.max_iterations}")
        if not self.epsilon >= 0:
            raise ValueError(f"settings.epsilon: must be >= 0, got {self.epsilon}")
        for name in ("horizontal_trust_m", "vertical_trust_m", "min_trust_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"settings.{name}: must be > 0, got {getattr(self, name)}")
        object.__setattr__(self, "solvers", tuple(self.solvers))

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "solvers": list(self.solvers)}


def blocks_of(scheme: str) -> tuple[str, ...]:
    """The subproblems Algorithm 1 cycles through for ``scheme``, in the paper's order."""
    return {"proposed": ("P2.1", "P2.2b", "P2.3b", "P2.4b"), "fuoj": ("P2.1", "P2.2b", "P2.3b", "P2.4b"),
            "ujnp": ("P2.1", "P2.3b", "P2.4b"), "uj2d": ("P2.1", "P2.2b", "P2.3b")}[scheme]


def build_subproblem(name: str, scenario: Scenario, scheme: str = "proposed"):
    """A new instance of subproblem ``name`` (P2.1, P2.2b, P2.3b or P2.4b) for ``scenario`` and ``scheme``
    (its cvxpy problem is compiled at its first solve)."""
    fix_u = scheme == "fuoj"
    build = {"P2.1": lambda: ScheduleSubproblem(scenario), "P2.2b": lambda: PowerSubproblem(scenario),
             "P2.3b": lambda: HorizontalSubproblem(scenario, fix_u=fix_u),
             "P2.4b": lambda: VerticalSubproblem(scenario, fix_u=fix_u)}
    if name not in build:
        raise ValueError(f"subproblem: must be one of {list(build)}, got {name!r}")
    return build[name]()


@dataclass
class _Block:
    name: str
    problem: Any
    trust_m: float | None = None
    stats: dict = field(default_factory=lambda: {"compile_s": None, "solves": 0, "solve_s": 0.0, "setup_s": 0.0,
                                                 "solver_iterations": 0})


class BCDSolver:
    """Algorithm 1 for one scenario: the subproblems are built once and re-solved with new parameters.

    After every block the candidate plan is scored with ``score_plan`` (the true objective with
    the binary schedule) and accepted only if it is feasible and its ASSE does not drop; otherwise
    the previous plan is kept and the block's trust radius halves. A failed or inaccurate solve is
    recorded with its status and never produces a plan that was not re-scored.
    """

    def __init__(self, scenario: Scenario, settings: SolverSettings | None = None):
        self.scenario = scenario
        self.settings = settings or SolverSettings()
        st = self.settings
        trust = {"P2.3b": st.horizontal_trust_m, "P2.4b": st.vertical_trust_m}
        start = time.perf_counter()
        self.blocks = [_Block(name, build_subproblem(name, scenario, st.scheme), trust.get(name))
                       for name in blocks_of(st.scheme)]
        self.build_s = time.perf_counter() - start

    def _candidate(self, block: _Block, plan: Plan) -> tuple[Plan | None, dict]:
        sub = block.problem
        try:
            if block.trust_m is None:
                sub.set_point(plan)
            else:
                sub.set_point(plan, block.trust_m)
        except NonFiniteParameterError as exc:  # reported as this block's failed solve; the plan is kept
            status = f"error ({exc})"
            return None, {"block": block.name, "status": status, "attempts": [status], "solver": "", "setup_s": 0.0,
                          "solve_s": 0.0, "solver_iterations": None, "surrogate": None, "trust_m": block.trust_m}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # cvxpy's notes on inaccurate solves: the status is recorded instead
            report = solve_problem(block.name, sub.problem, self.settings.solvers)
        stats = block.stats
        if stats["compile_s"] is None:
            stats["compile_s"] = report.setup_s
        else:
            stats["setup_s"] += report.setup_s
        stats["solves"] += 1
        stats["solve_s"] += report.solve_s
        stats["solver_iterations"] += report.iterations or 0
        entry = {"block": block.name, "status": report.status, "attempts": list(report.attempts),
                 "solver": report.solver, "setup_s": report.setup_s, "solve_s": report.solve_s,
                 "solver_iterations": report.iterations, "surrogate": report.objective, "trust_m": block.trust_m}
        if not report.usable:
            return None, entry
        try:  # Plan refuses NaN, infinite and absurdly large values (an inaccurate solve's junk)
            if block.name == "P2.1":
                cand = Plan(u=plan.u, j=plan.j, p_gd=plan.p_gd, p_j=plan.p_j, schedule=sub.schedule())
            elif block.name == "P2.2b":
                p_gd, p_j = sub.powers()
                cand = Plan(u=plan.u, j=plan.j, p_gd=np.where(plan.schedule >= 0, p_gd, 0.0), p_j=p_j,
                            schedule=plan.schedule)
            else:
                u, j = sub.positions()
                cand = Plan(u=u, j=j, p_gd=plan.p_gd, p_j=plan.p_j, schedule=plan.schedule)
        except PlanError as exc:
            entry["status"] += f" (unusable values: {exc})"
            return None, entry
        return cand, entry

    def solve(self, plan: Plan | None = None) -> tuple[Plan, list[dict]]:
        """Run Algorithm 1 from ``plan`` (default: :func:`~solvers.initial.initial_plan` with the
        configured start, or the other start if that one is infeasible).

        Returns the final plan and the history: one record per outer iteration with the true
        ASSE after it and each block's status, times, surrogate objective and acceptance.
        """
        s, st = self.scenario, self.settings
        if plan is not None:
            starts = [("given", plan)]
        else:  # the configured start first, then the other one if the first misses a constraint (e.g. R_min)
            order = [st.start] + [other for other in STARTS if other != st.start]
            starts = [(name, initial_plan(s, st.scheme, name)) for name in order]
        tried, rejected = {}, {}
        for name, candidate in starts:
            score = score_plan(s, candidate)
            if score.feasible and np.isfinite(score.asse):
                plan, start_name = candidate, name
                break
            tried[name], rejected[name] = score.violations, score
        else:
            raise SolverError(_infeasible_start_message(s, rejected), violations=tried)
        best = score.asse
        history = [{"iteration": 0, "asse": best, "asse_exact": score.asse_exact, "start": start_name,
                    "rejected_starts": tried, "blocks": []}]
        for m in range(1, st.max_iterations + 1):
            before = best
            entries, all_accepted = [], True
            for block in self.blocks:
                if block.trust_m is not None and block.trust_m < st.min_trust_m:
                    continue
                cand, entry = self._candidate(block, plan)
                accepted = False
                if cand is not None:
                    cand_score = score_plan(s, cand)
                    finite = bool(np.isfinite(cand_score.asse) and np.isfinite(cand_score.asse_exact))
                    entry["asse"] = cand_score.asse if finite else None
                    entry["feasible"] = cand_score.feasible and finite
                    if not finite:
                        entry["status"] += " (non-finite ASSE)"
                    elif not cand_score.feasible:
                        entry["violations"] = cand_score.violations
                    accepted = entry["feasible"] and cand_score.asse >= best - 1e-12
                    if accepted:
                        plan, best, score = cand, cand_score.asse, cand_score
                entry["accepted"] = accepted
                all_accepted &= accepted
                if block.trust_m is not None:
                    initial = st.horizontal_trust_m if block.name == "P2.3b" else st.vertical_trust_m
                    block.trust_m = min(block.trust_m * 1.5, initial) if accepted else block.trust_m / 2
                entries.append(entry)
            history.append({"iteration": m, "asse": best, "asse_exact": score.asse_exact, "blocks": entries})
            gain = (best - before) / max(abs(before), 1e-12)
            # a small gain ends the run unless a rejected trust-region block may still progress with a smaller radius
            can_shrink = any(b.trust_m is not None and b.trust_m >= st.min_trust_m for b in self.blocks)
            if gain < st.epsilon and (all_accepted or not can_shrink):
                break
        return plan, history

    def timings(self) -> dict[str, dict]:
        """Per block: first solve's compile (setup) time, later setup and solve times, and the solve count."""
        return {b.name: dict(b.stats) for b in self.blocks}
