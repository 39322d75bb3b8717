"""Algorithm 1: block coordinate descent over P2.1, P2.2b, P2.3b and P2.4b, with honest monotone steps.

One :class:`BCDSolver` builds the four subproblems once per scenario and runs them from several
starting plans (:data:`~solvers.initial.STARTS`, and a caller's plan): a start that misses R_min
first goes through phase 1 (:mod:`solvers.phase1`), then every feasible start runs a short race of
Algorithm 1 and the best ones continue to convergence; the best feasible plan wins.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from uav_secure_env import Plan, PlanScore, Scenario, score_plan
from uav_secure_env.plan import PlanError
from uav_secure_env.scenario import MAX_SLOTS
from uav_secure_env.units import watt_to_dbw

from .convex import solve_problem
from .horizontal import HorizontalSubproblem
from .initial import SCHEMES, check_start, initial_plan
from .params import NonFiniteParameterError
from .phase1 import (PHASE1_PENALTY, PHASE1_SLOW, Targets, other_violations, phase1_better, phase1_targets,
                     r_min_shortfall)
from .power import PowerSubproblem
from .schedule import ScheduleSubproblem
from .vertical import VerticalSubproblem

__all__ = ["SolverSettings", "SolverError", "BCDSolver", "BCDOutcome", "blocks_of", "build_subproblem",
           "DEFAULT_STARTS", "STOP_REASONS"]

#: The default starts (see :class:`SolverSettings`).
DEFAULT_STARTS = ("straight", "tour", "tour-shortest", "tour-skip-weakest", "tour-skip-2-weakest")
#: Why a start's run ended: its gain fell below epsilon with no trust radius left to shrink, the
#: iteration cap, it lost the race, or phase 1 stalled or hit its cap without reaching R_min.
STOP_REASONS = ("converged", "iteration cap", "left after the race", "phase 1 stalled", "phase 1 cap")
#: Phase 1 stalls when an iteration cuts the R_min shortfall by less than this fraction, its penalty
#: weight is at its largest and no rejected trust-region block can shrink its radius and retry.
PHASE1_MIN_PROGRESS = 1e-3


#: Most slots the solver takes (the environment takes up to ``uav_secure_env.scenario.MAX_SLOTS``): its
#: subproblems' matrices grow as N^2, and N = 10,000 failed on one 11.9 GiB allocation, so 1,000 stays near 0.1 GiB.
MAX_SOLVER_SLOTS = 1_000


class SolverError(RuntimeError, ValueError):
    """The solver cannot start (no starting plan meets the constraints that phase 1 does not repair),
    phase 1 found no plan that meets R_min (the scenario is likely infeasible), or its result would
    hold non-finite values.

    A ValueError too, so that command-line tools report it as one line (``uav_secure_env.cli.run_cli``).
    ``violations`` maps each start to ``{constraint: amount of violation}`` (for phase 1: at the
    smallest shortfall it reached).
    """

    def __init__(self, message: str, violations: dict | None = None):
        super().__init__(message)
        self.violations = violations or {}


def _describe(score: PlanScore, names) -> str:
    """``name (equation: value sense limit fails by amount)`` for each of ``names``."""
    items = []
    for name in names:
        c = score.constraints[name]
        items.append(f"{name} ({c.equation}: {c.value:.6g} {c.sense} {c.limit:.6g} fails by {-c.slack:.3g})")
    return ", ".join(items)


def _r_min_hint(scenario: Scenario) -> str:
    return (f"; R_min = {scenario.r_min_bps_hz:g} bps/Hz may be out of reach at Gamma = "
            f"{watt_to_dbw(scenario.gamma_w):g} dBW (the GD powers that P tolerates) or with these budgets")


def _infeasible_start_message(scenario: Scenario, scores: dict) -> str:
    """One line naming, per rejected start, each violated constraint of P1 with its value and limit."""
    parts = [f"the {start} start violates {_describe(score, score.violations)}" for start, score in scores.items()]
    names = {n for score in scores.values() for n in score.violations}
    return "no feasible starting plan: " + "; ".join(parts) + (_r_min_hint(scenario) if "r_min" in names else "")


@dataclass(frozen=True)
class SolverSettings:
    """Settings of Algorithm 1 (every field is part of the result's cache key).

    Attributes:
        scheme: "proposed" (all four blocks), "fuoj" (U's trajectory fixed at the start), "ujnp"
            (powers fixed at their start values, no P2.2b) or "uj2d" (altitudes fixed, no P2.4b).
        max_iterations: outer iterations of Algorithm 1 (phase 2) at most, per start.
        epsilon: a start's run stops when an iteration raises the true ASSE by less than this
            fraction and no block rejected in it can retry with a smaller trust radius.
        horizontal_trust_m, vertical_trust_m: initial trust radii of P2.3b (per coordinate) and P2.4b.
            A rejected block halves its radius, an accepted one grows it by half, up to the initial.
        min_trust_m: a block whose radius falls below this is no longer tried.
        solvers: cvxpy solver names, tried in order (:func:`solvers.convex.solve_problem`).
        starts: U's starting trajectories (:func:`~solvers.initial.initial_plan`): "straight",
            "tour" (GDs in their order along the start-end axis), "tour-shortest" (the shortest
            route), "tour-skip-weakest" and "tour-skip-2-weakest" (the shortest route but for the one or
            two GDs where U's time is worth least, :func:`~solvers.initial.hover_value`, served in passing
            after phase 1) or "tour:<order>" such as "tour:1-0-2-3" or "tour:2-0" (some GDs).
            Starts that give the same plan run once (on the default scenario the tour is the shortest
            one). The default, every named start, reaches 6.3455 bps/Hz on the default scenario (from
            "tour-skip-weakest"; the straight start alone 6.2482) in about 4 s on 2 busy cores, and on
            20 random draws a median of 3.6 s; a start's plan does not depend on the others, so they
            could run in parallel (each process building its own subproblems).
        race_iterations: every start runs this many iterations of Algorithm 1 (after its phase 1)...
        race_keep: ...then the ``race_keep`` starts with the highest ASSE continue to convergence (3
            iterations rank the starts of the default scenario and of random draws as their finals
            do, up to a few 0.01 bps/Hz). ``race_keep >= len(starts)`` runs every start to convergence.
        phase1_iterations: iterations of phase 1 at most, per start.
    """

    scheme: str = "proposed"
    max_iterations: int = 40
    epsilon: float = 1e-5
    horizontal_trust_m: float = 30.0
    vertical_trust_m: float = 15.0
    min_trust_m: float = 0.5
    solvers: tuple[str, ...] = ("CLARABEL", "SCS")
    starts: tuple[str, ...] = DEFAULT_STARTS
    race_iterations: int = 3
    race_keep: int = 1
    phase1_iterations: int = 30

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ValueError(f"settings.scheme: must be one of {list(SCHEMES)}, got {self.scheme!r}")
        object.__setattr__(self, "starts", (self.starts,) if isinstance(self.starts, str) else tuple(self.starts))
        if not self.starts or len(set(self.starts)) != len(self.starts):
            raise ValueError(f"settings.starts: must name at least one start, each once, got {list(self.starts)}")
        for start in self.starts:
            try:
                check_start(start)
            except ValueError as exc:
                raise ValueError(f"settings.starts: {exc}") from None
        for name in ("max_iterations", "race_iterations", "race_keep", "phase1_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise ValueError(f"settings.{name}: must be an integer >= 1, got {value!r}")
        for name, low in (("epsilon", None), ("horizontal_trust_m", 0.0), ("vertical_trust_m", 0.0),
                          ("min_trust_m", 0.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) \
                    or (value <= 0 if low is not None else value < 0):
                raise ValueError(f"settings.{name}: must be a finite number {'> 0' if low is not None else '>= 0'}, "
                                 f"got {value!r}")
        object.__setattr__(self, "solvers", tuple(self.solvers))

    def to_dict(self) -> dict[str, Any]:
        return {**dataclasses.asdict(self), "solvers": list(self.solvers), "starts": list(self.starts)}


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
    stats: dict = field(default_factory=lambda: {"compile_s": None, "solves": 0, "solve_s": 0.0, "setup_s": 0.0,
                                                 "solver_iterations": 0})


@dataclass
class _Run:
    """One start's run: its current plan and score, trust radii, phase, history and counters."""

    name: str
    plan: Plan
    score: PlanScore
    trust: dict[str, float]
    history: list[dict]
    phase: int
    iterations: int = 0  # of phase 2 (Algorithm 1 proper)
    phase1_iterations: int = 0
    stop: str | None = None
    best_infeasible: PlanScore | None = None  # the least-violating plan of phase 1 so far
    penalty: float = PHASE1_PENALTY[0]  # phase 1's weight W of the GDs short of R_min (solvers.phase1)

    @property
    def feasible(self) -> bool:
        return self.phase == 2

    def summary(self, scenario: Scenario) -> dict:
        """The start's outcome for the result: ASSE, iterations of each phase, why it stopped."""
        out = {"start": self.name, "feasible": self.feasible, "asse": self.score.asse if self.feasible else None,
               "iterations": self.iterations, "phase1_iterations": self.phase1_iterations, "stop": self.stop,
               "start_asse": self.history[0]["asse"], "start_shortfall": self.history[0]["shortfall"]}
        if not self.feasible:
            out["shortfall"] = r_min_shortfall(scenario, self.best_infeasible)
        return out


class BCDOutcome(NamedTuple):
    """The best feasible plan, its start's history (one record per iteration, phase 1 first) and one
    summary per start in the order of the settings (:meth:`_Run.summary`; ``{"start", "rejected":
    violations}`` for a start that phase 1 cannot repair, ``{"start", "same_as"}`` for a duplicate)."""

    plan: Plan
    history: list[dict]
    starts: list[dict]


class BCDSolver:
    """Algorithm 1 for one scenario: the subproblems are built once and re-solved with new parameters,
    for every start.

    After every block the candidate plan is scored with ``score_plan`` (the true objective with
    the binary schedule). In phase 2 it is accepted only if it is feasible and its ASSE does not
    drop; in phase 1 only if every constraint but R_min holds, the R_min shortfall does not grow and
    the penalised ASSE does not fall (:func:`~solvers.phase1.phase1_better`). Otherwise the previous
    plan is kept and the block's trust radius halves. A failed or inaccurate solve is recorded with
    its status and never produces a plan that was not re-scored.
    """

    def __init__(self, scenario: Scenario, settings: SolverSettings | None = None):
        if scenario.n_slots > MAX_SOLVER_SLOTS:
            raise SolverError(f"scenario.duration_s: {scenario.duration_s:g} s is N = {scenario.n_slots} slots; the "
                              f"solver handles at most {MAX_SOLVER_SLOTS} (its subproblems grow as N^2: N = 10,000 "
                              f"asked for one 11.9 GiB allocation); the environment plays up to {MAX_SLOTS} slots")
        self.scenario = scenario
        self.settings = settings or SolverSettings()
        start = time.perf_counter()
        self.blocks = [_Block(name, build_subproblem(name, scenario, self.settings.scheme))
                       for name in blocks_of(self.settings.scheme)]
        self.build_s = time.perf_counter() - start

    def _initial_trust(self) -> dict[str, float]:
        st = self.settings
        return {name: r for name, r in (("P2.3b", st.horizontal_trust_m), ("P2.4b", st.vertical_trust_m))
                if name in blocks_of(st.scheme)}

    # ------------------------------------------------------------------ one block
    def _candidate(self, block: _Block, plan: Plan, trust_m: float | None, targets: Targets) -> tuple[Plan | None,
                                                                                                      dict]:
        sub = block.problem
        try:
            if trust_m is None:
                sub.set_point(plan, targets=targets)
            else:
                sub.set_point(plan, trust_m, targets=targets)
        except NonFiniteParameterError as exc:  # reported as this block's failed solve; the plan is kept
            status = f"error ({exc})"
            return None, {"block": block.name, "status": status, "attempts": [status], "solver": "", "setup_s": 0.0,
                          "solve_s": 0.0, "solver_iterations": None, "surrogate": None, "trust_m": trust_m}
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
                 "solver_iterations": report.iterations, "surrogate": report.objective, "trust_m": trust_m}
        if not report.usable:
            return None, entry
        try:  # Plan refuses NaN, infinite and absurdly large values (an inaccurate solve's junk)
            if block.name == "P2.1":
                schedule = sub.schedule()
                cand = Plan(u=plan.u, j=plan.j, p_gd=sub.powers(schedule), p_j=plan.p_j, schedule=schedule)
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

    def _accepts(self, run: _Run, cand: PlanScore) -> bool:
        """Phase 2: feasible and no lower ASSE; phase 1: :func:`~solvers.phase1.phase1_better`."""
        if run.phase == 2:
            return cand.feasible and cand.asse >= run.score.asse - 1e-12
        return phase1_better(self.scenario, cand, run.score, run.penalty)

    def _block_step(self, run: _Run, block: _Block) -> tuple[dict, bool]:
        """Solve ``block`` at the run's plan, score the candidate, accept it or not; returns the history
        entry and whether a trust-region block was rejected with a radius it can still halve."""
        s = self.scenario
        targets = Targets.normal(s) if run.phase == 2 else phase1_targets(s, run.score.gd_sse, run.penalty)
        trust = run.trust.get(block.name)
        cand, entry = self._candidate(block, run.plan, trust, targets)
        entry["phase"] = run.phase
        accepted = False
        if cand is not None:
            cand_score = score_plan(s, cand)
            finite = bool(np.isfinite(cand_score.asse) and np.isfinite(cand_score.asse_exact))
            entry["asse"] = cand_score.asse if finite else None
            entry["feasible"] = cand_score.feasible and finite
            if not finite:
                entry["status"] += " (non-finite ASSE)"
            else:
                if not cand_score.feasible:
                    entry["violations"] = cand_score.violations
                accepted = self._accepts(run, cand_score)
            if accepted:
                run.plan, run.score = cand, cand_score
                if run.phase == 1 and cand_score.feasible:
                    run.phase = 2  # R_min met: Algorithm 1 proper from here on
        entry["accepted"] = accepted
        retry = False
        if trust is not None:
            initial = self._initial_trust()[block.name]
            run.trust[block.name] = min(trust * 1.5, initial) if accepted else trust / 2
            retry = not accepted and run.trust[block.name] >= self.settings.min_trust_m
        return entry, retry

    # ------------------------------------------------------------------ one outer iteration
    def _iterate(self, run: _Run) -> None:
        """One outer iteration of the run (every block once), its history record and stopping test."""
        st, s = self.settings, self.scenario
        phase, before, short_before = run.phase, run.score.asse, r_min_shortfall(s, run.score)
        entries, retry = [], False
        for block in self.blocks:
            trust = run.trust.get(block.name)
            if trust is not None and trust < st.min_trust_m:
                continue
            entry, block_retry = self._block_step(run, block)
            entries.append(entry)
            retry |= block_retry
        shortfall = r_min_shortfall(s, run.score)
        run.history.append({"iteration": len(run.history), "phase": phase, "asse": run.score.asse,
                            "asse_exact": run.score.asse_exact, "shortfall": shortfall, "feasible": run.feasible,
                            "blocks": entries})
        if phase == 1:
            run.history[-1]["penalty"] = run.penalty
            run.phase1_iterations += 1
            if shortfall < r_min_shortfall(s, run.best_infeasible):
                run.best_infeasible = run.score
            cut = short_before - shortfall
            if run.phase == 1:
                if cut < PHASE1_MIN_PROGRESS * short_before and not retry and run.penalty >= PHASE1_PENALTY[1]:
                    run.stop = "phase 1 stalled"
                elif run.phase1_iterations >= st.phase1_iterations:
                    run.stop = "phase 1 cap"
                elif cut < PHASE1_SLOW * short_before:
                    run.penalty = min(run.penalty * 10, PHASE1_PENALTY[1])
        else:
            run.iterations += 1
            gain = (run.score.asse - before) / max(abs(before), 1e-12)
            # a small gain ends the run unless a block rejected in this iteration may progress with a smaller radius
            if gain < st.epsilon and not retry:
                run.stop = "converged"
            elif run.iterations >= st.max_iterations:
                run.stop = "iteration cap"
        if run.stop:
            run.history[-1]["stop"] = run.stop

    # ------------------------------------------------------------------ starts
    def _runs(self, given: Plan | None) -> tuple[list[_Run], dict[str, PlanScore], dict[str, str]]:
        """A run per distinct start that meets every constraint but R_min, the scores of the others, and
        the starts whose plan is an earlier start's (e.g. a tour that does not fit U's budget is the
        straight start) with the name of that start."""
        s, st = self.scenario, self.settings
        plans = [(name, initial_plan(s, st.scheme, name)) for name in st.starts]
        if given is not None:
            plans.append(("given", given))
        runs, rejected, duplicates, seen = [], {}, {}, []
        for name, plan in plans:
            same = next((other for other, p in seen if p == plan), None)
            if same is not None:
                duplicates[name] = same
                continue
            seen.append((name, plan))
            score = score_plan(s, plan)
            if other_violations(score) or not np.isfinite(score.asse):
                rejected[name] = score
                continue
            phase = 2 if score.feasible else 1
            record = {"iteration": 0, "phase": phase, "asse": score.asse, "asse_exact": score.asse_exact,
                      "shortfall": r_min_shortfall(s, score), "feasible": score.feasible, "start": name,
                      "rejected_starts": {}, "blocks": []}
            runs.append(_Run(name, plan, score, self._initial_trust(), [record], phase,
                             best_infeasible=None if score.feasible else score))
        for run in runs:
            run.history[0]["rejected_starts"] = {name: score.violations for name, score in rejected.items()}
        return runs, rejected, duplicates

    def _phase1_error(self, runs: list[_Run], rejected: dict[str, PlanScore]) -> SolverError:
        """No start reached R_min: name the smallest shortfall reached, its constraints and each start."""
        s = self.scenario
        best = min(runs, key=lambda r: r_min_shortfall(s, r.best_infeasible))
        score = best.best_infeasible
        parts = [f"the {r.name} start: {r_min_shortfall(s, r.best_infeasible):.4g} after {r.phase1_iterations} "
                 f"phase-1 iterations ({r.stop})" for r in runs]
        parts += [f"the {name} start violates {_describe(sc, sc.violations)}" for name, sc in rejected.items()]
        message = (f"no feasible plan: phase 1 reached a smallest R_min shortfall of "
                   f"{r_min_shortfall(s, score):.4g} bps/Hz (sum over GDs) from the {best.name} start, where "
                   f"{_describe(score, score.violations)}; per start: " + "; ".join(parts) + _r_min_hint(s))
        violations = {r.name: r.best_infeasible.violations for r in runs}
        return SolverError(message, violations={**violations, **{n: sc.violations for n, sc in rejected.items()}})

    def solve(self, plan: Plan | None = None) -> BCDOutcome:
        """Run Algorithm 1 from every configured start and from ``plan`` if given; keep the best.

        Every start first meets R_min (phase 1, if it does not), then runs ``race_iterations``
        iterations; the ``race_keep`` best continue until they stop (:data:`STOP_REASONS`). Raises
        :class:`SolverError` when no start meets the constraints that phase 1 does not repair, or
        when phase 1 reaches R_min from none.
        """
        st = self.settings
        runs, rejected, duplicates = self._runs(plan)
        if not runs:
            raise SolverError(_infeasible_start_message(self.scenario, rejected),
                              violations={name: score.violations for name, score in rejected.items()})
        for run in runs:  # phase 1 where needed, then the race
            while run.stop is None and run.iterations < st.race_iterations:
                self._iterate(run)
        feasible = sorted((r for r in runs if r.feasible), key=lambda r: -r.score.asse)
        if not feasible:
            raise self._phase1_error(runs, rejected)
        for run in feasible[: st.race_keep]:
            while run.stop is None:
                self._iterate(run)
        for run in runs:
            if run.stop is None:
                run.stop = "left after the race"
                run.history[-1]["stop"] = run.stop
        best = max((r for r in runs if r.feasible), key=lambda r: r.score.asse)
        summaries = {r.name: r.summary(self.scenario) for r in runs}
        summaries.update({name: {"start": name, "rejected": score.violations} for name, score in rejected.items()})
        summaries.update({name: {"start": name, "same_as": other} for name, other in duplicates.items()})
        order = list(st.starts) + ["given"]
        return BCDOutcome(best.plan, best.history, sorted(summaries.values(), key=lambda d: order.index(d["start"])))

    def timings(self) -> dict[str, dict]:
        """Per block: first solve's compile (setup) time, later setup and solve times, and the solve count."""
        return {b.name: dict(b.stats) for b in self.blocks}
