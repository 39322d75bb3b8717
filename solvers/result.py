"""The solver's result (plan, history, settings, versions), saved as JSON and cached by a hash of its inputs."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import platform
import time
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uav_secure_env import Plan, Scenario, __version__, score_plan
from uav_secure_env.scenario import atomic_write_text, read_json

from .bcd import BCDSolver, SolverError, SolverSettings

__all__ = ["SolveResult", "solve", "cache_key", "default_cache_dir", "SOLVER_REVISION"]

#: Bumped whenever a change to the algorithm can change its answer, so that old cache entries are not reused.
SOLVER_REVISION = 6


def default_cache_dir() -> Path:
    """``$UAV_SECURE_ENV_CACHE`` if set, else ``~/.cache/uav-secure-env/bcd``."""
    return Path(os.environ.get("UAV_SECURE_ENV_CACHE", Path.home() / ".cache" / "uav-secure-env" / "bcd"))


def _versions() -> dict[str, str]:
    import clarabel
    import cvxpy
    import numpy

    return {"uav_secure_env": __version__, "solver_revision": str(SOLVER_REVISION), "cvxpy": cvxpy.__version__,
            "clarabel": getattr(clarabel, "__version__", "unknown"), "numpy": numpy.__version__,
            "python": platform.python_version()}


def cache_key(scenario: Scenario, settings: SolverSettings, start_plan: Plan | None = None) -> str:
    """SHA-256 of the scenario, the settings, the caller's starting plan (if any) and the solver revision.

    The scenario enters as :meth:`~uav_secure_env.Scenario.canonical_dict` (its version-1 form, a later parameter
    only where it is not at its default), so the key of a scenario does not change when the scenario file format
    grows, and shipped and cached results stay found."""
    inputs = {"scenario": scenario.canonical_dict(), "settings": settings.to_dict(), "revision": SOLVER_REVISION}
    if start_plan is not None:
        inputs["start_plan"] = start_plan.to_dict()
    payload = json.dumps(inputs, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()


@dataclass(frozen=True)
class SolveResult:
    """A finished solve: the plan (Plan schema), its true ASSE, the per-iteration history and context.

    JSON keys: ``plan`` (the Plan schema), ``asse`` (score_plan's ASSE of the plan), ``asse_exact``,
    ``feasible``, ``iterations``, ``stop`` (why the winning start's run ended: ``converged``,
    ``iteration cap``, see :data:`~solvers.bcd.STOP_REASONS`), ``start`` (the winning start),
    ``starts`` (per start: ASSE, iterations of phase 1 and 2, stop reason; see
    :class:`~solvers.bcd.BCDOutcome`), ``failed_solves`` (every solve of the winning start's run that
    was not ``optimal`` at the first solver's first attempt, with the status of each attempt),
    ``history`` (the winning start's run, per iteration: phase (1 while R_min is not met), true ASSE,
    R_min shortfall, and per block: status, attempts, setup and solve time, solver iterations,
    surrogate objective, candidate ASSE, accepted; ``stop`` on the last), ``timings``, ``scenario``,
    ``settings``, ``versions`` and ``cache_key``.
    """

    plan: Plan
    asse: float
    asse_exact: float
    feasible: bool
    history: list
    starts: list
    timings: dict
    scenario: Scenario
    settings: SolverSettings
    versions: dict
    cache_key: str
    #: where this object came from: "solved" (this call), "cache" (the result cache) or "shipped" (a suite's
    #: result); not saved, so ``timings`` of a reused result are those of the solve that made it
    source: str = field(default="solved", compare=False)

    @property
    def iterations(self) -> int:
        """Outer iterations of the winning start's run, phase 1 included."""
        return len(self.history) - 1

    @property
    def stop(self) -> str:
        return self.history[-1].get("stop", "")

    @property
    def start(self) -> str:
        return self.history[0]["start"]

    @property
    def failed_solves(self) -> list[dict]:
        """Every subproblem solve that was not ``optimal`` at its first solver's first attempt (a raised
        error, an infeasible, inaccurate or non-finite answer, a fallback): iteration, block, status,
        every attempt (``"SOLVER:status"``) and whether its candidate plan was accepted after re-scoring."""
        first_ok = [f"{self.settings.solvers[0]}:optimal"]
        return [{"iteration": h["iteration"], "block": b["block"], "status": b["status"], "attempts": b["attempts"],
                 "accepted": b.get("accepted", False)}
                for h in self.history[1:] for b in h["blocks"] if list(b["attempts"]) != first_ok]

    def to_dict(self) -> dict[str, Any]:
        return {"asse": self.asse, "asse_exact": self.asse_exact, "feasible": self.feasible,
                "plan": self.plan.to_dict(), "iterations": self.iterations, "stop": self.stop, "start": self.start,
                "starts": self.starts, "failed_solves": self.failed_solves, "history": self.history,
                "timings": self.timings, "scenario": self.scenario.to_dict(),
                "settings": self.settings.to_dict(), "versions": self.versions, "cache_key": self.cache_key}

    def check_finite(self) -> None:
        """Raise :class:`~solvers.bcd.SolverError` naming the first NaN or infinite number in the result."""
        where = _first_nonfinite(self.to_dict())
        if where is not None:
            raise SolverError(f"the solver's result holds a non-finite value at {where}; it is not returned")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "SolveResult":
        settings = dict(data["settings"])
        settings["solvers"], settings["starts"] = tuple(settings["solvers"]), tuple(settings["starts"])
        return cls(plan=Plan.from_dict(data["plan"]), asse=float(data["asse"]), asse_exact=float(data["asse_exact"]),
                   feasible=bool(data["feasible"]), history=data["history"], starts=data["starts"],
                   timings=data["timings"],
                   scenario=Scenario.from_dict(data["scenario"]), settings=SolverSettings(**settings),
                   versions=data["versions"], cache_key=data["cache_key"])

    def save(self, path: str | os.PathLike) -> None:
        """Write the result JSON atomically (a temporary file in the same folder, then a rename).

        Strict JSON: a NaN or infinity raises :class:`~solvers.bcd.SolverError` instead of being written.
        """
        self.check_finite()
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "SolveResult":
        data = read_json(path, "result")
        try:
            return cls.from_dict(data)
        except KeyError as exc:
            raise ValueError(f"result file {path}: missing key {exc}") from None


def solve(scenario: Scenario | None = None, settings: SolverSettings | None = None, *, use_cache: bool = True,
          cache_dir: str | os.PathLike | None = None, start_plan: Plan | None = None) -> SolveResult:
    """Solve ``scenario`` with Algorithm 1 (or a benchmark scheme), reusing a cached result when present.

    ``start_plan`` (an agent's plan, say) is one more start, named ``"given"``, besides
    ``settings.starts``. A cached result is re-scored with ``score_plan`` before it is trusted; one
    whose score differs (a changed physics model) is solved again. With ``use_cache``, a scenario of a
    shipped suite is answered from the result shipped with it (:func:`solvers.shipped.shipped_result`:
    same cache key, re-scored here), or with its recorded refusal. Raises
    :class:`~solvers.bcd.SolverError` when no start meets the constraints that phase 1 does not
    repair, when phase 1 reaches R_min from none (one-line reports naming each violated constraint
    and the smallest shortfall reached) or, as a guard, when the result would hold a NaN; a failed
    subproblem solve never ends the run: its block keeps the best plan so far and the status of each
    attempt is recorded (``failed_solves``).
    """
    scenario = Scenario.paper_default() if scenario is None else scenario
    settings = SolverSettings() if settings is None else settings
    if not isinstance(scenario, Scenario):
        raise ValueError(f"scenario: expected a Scenario or None, got {type(scenario).__name__}")
    if not isinstance(settings, SolverSettings):
        raise ValueError(f"settings: expected a SolverSettings or None, got {type(settings).__name__}")
    if start_plan is not None:
        if not isinstance(start_plan, Plan):
            raise ValueError(f"start_plan: expected a Plan or None, got {type(start_plan).__name__}")
        start_plan.check_against(scenario)
    key = cache_key(scenario, settings, start_plan)
    path = Path(cache_dir or default_cache_dir()) / f"{key}.json"
    if use_cache and path.exists():
        try:
            cached = SolveResult.load(path)
            if abs(score_plan(scenario, cached.plan).asse - cached.asse) <= 1e-12 * max(1.0, abs(cached.asse)):
                return dataclasses.replace(cached, source="cache")
        except (ValueError, KeyError, TypeError):
            pass  # an unreadable or stale entry is solved again and overwritten
    if use_cache and start_plan is None:
        from .shipped import shipped_result  # (it imports this module)

        shipped = shipped_result(scenario, settings)  # a suite's scenario: the result shipped with it
        if shipped is not None:
            return dataclasses.replace(shipped, source="shipped")
    start = time.perf_counter()
    solver = BCDSolver(scenario, settings)
    plan, history, starts = solver.solve(start_plan)
    total = time.perf_counter() - start
    score = score_plan(scenario, plan)
    result = SolveResult(plan=plan, asse=score.asse, asse_exact=score.asse_exact, feasible=score.feasible,
                         history=history, starts=starts, timings={"total_s": total, "build_s": solver.build_s,
                                                   "blocks": solver.timings()},
                         scenario=scenario, settings=settings, versions=_versions(), cache_key=key)
    result.check_finite()
    if use_cache:
        try:
            result.save(path)
        except OSError as exc:  # a read-only or full cache costs the reuse, never the result
            logging.getLogger(__name__).warning(
                "note: the result was not cached: cannot write %s (%s); set UAV_SECURE_ENV_CACHE to a writable folder "
                "or pass --no-cache", path.parent, exc.strerror or type(exc).__name__)
    return result


def _first_nonfinite(obj: Any, path: str = "result") -> str | None:
    """The JSON path of the first NaN or infinite float in ``obj`` (dicts, lists, numbers), or None."""
    if isinstance(obj, float):
        return None if math.isfinite(obj) else path
    if isinstance(obj, dict):
        for key, value in obj.items():
            found = _first_nonfinite(value, f"{path}.{key}")
            if found:
                return found
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            found = _first_nonfinite(value, f"{path}[{i}]")
            if found:
                return found
    return None
