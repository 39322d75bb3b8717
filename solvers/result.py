"""The solver's result (plan, history, settings, versions), saved as JSON and cached by a hash of its inputs."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uav_secure_env import Plan, Scenario, __version__, score_plan
from uav_secure_env.scenario import atomic_write_text, read_json

from .bcd import BCDSolver, SolverSettings

__all__ = ["SolveResult", "solve", "cache_key", "default_cache_dir", "SOLVER_REVISION"]

#: Bumped whenever a change to the algorithm can change its answer, so that old cache entries are not reused.
SOLVER_REVISION = 3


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


def cache_key(scenario: Scenario, settings: SolverSettings) -> str:
    """SHA-256 of the scenario, the settings and the solver revision."""
    payload = json.dumps({"scenario": scenario.to_dict(), "settings": settings.to_dict(),
                          "revision": SOLVER_REVISION}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()


@dataclass(frozen=True)
class SolveResult:
    """A finished solve: the plan (Plan schema), its true ASSE, the per-iteration history and context.

    JSON keys: ``plan`` (the Plan schema), ``asse`` (score_plan's ASSE of the plan), ``asse_exact``,
    ``feasible``, ``history`` (per iteration: true ASSE, and per block: status, attempts, setup and
    solve time, surrogate objective, candidate ASSE, accepted), ``timings``, ``scenario``,
    ``settings``, ``versions`` and ``cache_key``.
    """

    plan: Plan
    asse: float
    asse_exact: float
    feasible: bool
    history: list
    timings: dict
    scenario: Scenario
    settings: SolverSettings
    versions: dict
    cache_key: str

    @property
    def iterations(self) -> int:
        return len(self.history) - 1

    def to_dict(self) -> dict[str, Any]:
        return {"asse": self.asse, "asse_exact": self.asse_exact, "feasible": self.feasible,
                "plan": self.plan.to_dict(), "iterations": self.iterations, "history": self.history,
                "timings": self.timings, "scenario": self.scenario.to_dict(), "settings": self.settings.to_dict(),
                "versions": self.versions, "cache_key": self.cache_key}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "SolveResult":
        settings = dict(data["settings"])
        settings["solvers"] = tuple(settings["solvers"])
        return cls(plan=Plan.from_dict(data["plan"]), asse=float(data["asse"]), asse_exact=float(data["asse_exact"]),
                   feasible=bool(data["feasible"]), history=data["history"], timings=data["timings"],
                   scenario=Scenario.from_dict(data["scenario"]), settings=SolverSettings(**settings),
                   versions=data["versions"], cache_key=data["cache_key"])

    def save(self, path: str | os.PathLike) -> None:
        """Write the result JSON atomically."""
        atomic_write_text(path, json.dumps(self.to_dict(), indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike) -> "SolveResult":
        data = read_json(path, "result")
        try:
            return cls.from_dict(data)
        except KeyError as exc:
            raise ValueError(f"result file {path}: missing key {exc}") from None


def solve(scenario: Scenario | None = None, settings: SolverSettings | None = None, *, use_cache: bool = True,
          cache_dir: str | os.PathLike | None = None) -> SolveResult:
    """Solve ``scenario`` with Algorithm 1 (or a benchmark scheme), reusing a cached result when present.

    A cached result is re-scored with ``score_plan`` before it is trusted; one whose score differs
    (a changed physics model) is solved again.
    """
    scenario = scenario or Scenario.paper_default()
    settings = settings or SolverSettings()
    key = cache_key(scenario, settings)
    path = Path(cache_dir or default_cache_dir()) / f"{key}.json"
    if use_cache and path.exists():
        try:
            cached = SolveResult.load(path)
            if abs(score_plan(scenario, cached.plan).asse - cached.asse) <= 1e-12 * max(1.0, abs(cached.asse)):
                return cached
        except (ValueError, KeyError, TypeError):
            pass  # an unreadable or stale entry is solved again and overwritten
    start = time.perf_counter()
    solver = BCDSolver(scenario, settings)
    plan, history = solver.solve()
    total = time.perf_counter() - start
    score = score_plan(scenario, plan)
    result = SolveResult(plan=plan, asse=score.asse, asse_exact=score.asse_exact, feasible=score.feasible,
                         history=history, timings={"total_s": total, "build_s": solver.build_s,
                                                   "blocks": solver.timings()},
                         scenario=scenario, settings=settings, versions=_versions(), cache_key=key)
    if use_cache:
        result.save(path)
    return result
