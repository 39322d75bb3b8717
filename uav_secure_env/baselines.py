"""The registry of baseline policies: one home for every named policy that ``evaluate.py``, the reports, the
leaderboard, ``EnvConfig.residual_to`` and the docs read (issue #25).

A :class:`Baseline` has a name, a description (the report's "Policies" section and the README's table say it), a
constructor ``build(scenario) -> (policy, seconds spent planning)`` of a policy with SB3's ``predict``, and, for a
heuristic that plans before the episode without a solver, ``plan(scenario) -> Plan`` (with ``prepare(scenario)``, a
one-off set-up for the scenario's shape that is done before the plan is timed, such as compiling it); a baseline with
a ``plan`` and ``residual_base=True`` is a base that ``EnvConfig(residual_to=NAME)`` corrects (residual policy learning,
:func:`uav_secure_env.core.residual_base`). Adding one is one call::

    from uav_secure_env.baselines import register

    register("hover", "both UAVs hover at their start (a toy)", plan=my_hover_plan, residual_base=True)

after which ``python evaluate.py hover``, ``resolve_policy("hover")``, ``EnvConfig(residual_to="hover")`` and
the leaderboard know it (``tests/test_baselines.py`` registers such a toy). The built-in ones are registered below.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .scenario import Scenario

__all__ = ["Baseline", "RandomPolicy", "register", "unregister", "get", "names", "residual_bases", "solver_names"]


@dataclass(frozen=True)
class Baseline:
    """A named policy (see the module docstring)."""

    name: str
    description: str
    build: Callable[[Scenario], tuple[Any, float]]
    plan: Callable[[Scenario], Any] | None = None
    residual_base: bool = False
    solver: bool = False  # planning solves the paper's problem (BCD and its benchmarks): the leaderboard's reference
    prepare: Callable[[Scenario], None] | None = None

    def timed_plan(self, scenario: Scenario) -> tuple[Any, float]:
        """``plan(scenario)`` and the seconds it took, after ``prepare(scenario)``, which is not counted (a one-off
        set-up per process and shape, as loading a policy is)."""
        if self.prepare is not None:
            self.prepare(scenario)
        start = time.perf_counter()
        made = self.plan(scenario)
        return made, time.perf_counter() - start


_REGISTRY: dict[str, Baseline] = {}


def register(name: str, description: str, *, build: Callable[[Scenario], tuple[Any, float]] | None = None,
             plan: Callable[[Scenario], Any] | None = None, residual_base: bool = False,
             solver: bool = False, prepare: Callable[[Scenario], None] | None = None) -> Baseline:
    """Register a baseline; ``build`` defaults to playing ``plan`` (:class:`~uav_secure_env.PlanPolicy`, its planning
    time measured). A name already registered, one that is not a plain word (``-`` allowed), ``none`` (the
    residual_to value for no base), or a residual base without a ``plan`` is a ValueError."""
    if not isinstance(name, str) or not name.replace("-", "").isalnum() or name == "none":
        raise ValueError(f"baseline name: a word of letters, digits and -, not 'none'; got {name!r}")
    if name in _REGISTRY:
        raise ValueError(f"baseline {name!r}: already registered ({_REGISTRY[name].description})")
    if build is None and plan is None:
        raise ValueError(f"baseline {name!r}: needs build or plan")
    if residual_base and plan is None:
        raise ValueError(f"baseline {name!r}: a residual base needs a plan (what the residual action corrects)")
    if prepare is not None and plan is None:
        raise ValueError(f"baseline {name!r}: prepare sets up a plan, and it has none")
    if build is None:
        def build(scenario: Scenario):
            from .policies import PlanPolicy

            made, seconds = baseline.timed_plan(scenario)
            return PlanPolicy(scenario, made), seconds

    baseline = Baseline(name, description, build, plan, residual_base, solver, prepare)
    _REGISTRY[name] = baseline
    return baseline


def unregister(name: str) -> None:
    """Remove a registered baseline (a test's toy)."""
    _REGISTRY.pop(name)


def get(name: str) -> Baseline:
    """The baseline of ``name``; an unknown name is a ValueError listing the known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"policy {name!r}: not one of the baselines {list(_REGISTRY)}") from None


def names() -> tuple[str, ...]:
    """Every registered baseline's name, in registration order."""
    return tuple(_REGISTRY)


def solver_names() -> tuple[str, ...]:
    return tuple(n for n, b in _REGISTRY.items() if b.solver)


def residual_bases() -> tuple[str, ...]:
    """The names ``EnvConfig.residual_to`` accepts besides ``"none"``."""
    return tuple(n for n, b in _REGISTRY.items() if b.residual_base)


class RandomPolicy:
    """Uniform random actions from a seeded generator (a floor for every other policy)."""

    def __init__(self, scenario: Scenario, seed: int = 0):
        from .actions import action_size

        self._rng = np.random.default_rng(seed)
        self._size = action_size(scenario.n_gds)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        return self._rng.uniform(-1.0, 1.0, self._size).astype(np.float32), state


def _solver(scheme: str):
    def build(scenario: Scenario):
        from solvers import BCDPolicy, SolverSettings, solve

        result = solve(scenario, SolverSettings(scheme=scheme))  # a suite's scenario: its shipped result
        return BCDPolicy(result), float(result.timings["total_s"])

    return build


def _straight_line(scenario: Scenario):
    from .policies import straight_line_plan

    return straight_line_plan(scenario)


def _tour(climb: bool, fair: bool = False):
    def plan(scenario: Scenario):
        from .policies import tour_plan

        return tour_plan(scenario, climb=climb, fair=fair)

    return plan


def _searched_tour(scenario: Scenario):
    from .tour_search import backend_plan

    return backend_plan(scenario)


def _prepare_searched_tour(scenario: Scenario) -> None:
    from .tour_search import prepare_backend

    prepare_backend(scenario)


register("bcd", "the paper's proposed scheme: BCD with SCA (Algorithm 1) over U's and J's 3D trajectories, the GDs' "
         "and J's powers and the schedule; the reference of every % of BCD", build=_solver("proposed"), solver=True)
register("fuoj", "the paper's Benchmark I: U's trajectory fixed (at the initial one), J's trajectory, all powers and "
         "the schedule optimised by the same BCD", build=_solver("fuoj"), solver=True)
register("ujnp", "the paper's Benchmark II: both 3D trajectories and the schedule optimised, the powers fixed at their "
         "averages P_K^ave and P_J^ave", build=_solver("ujnp"), solver=True)
register("uj2d", "the paper's Benchmark III: both UAVs at the minimum altitude H_min, their 2D trajectories, the "
         "powers and the schedule optimised", build=_solver("uj2d"), solver=True)
register("heuristic", "straight lines from start to end at constant speed, the nearest GD scheduled, average powers "
         "reduced for the IT limit (straight_line_plan; no solver, ignores E)", plan=_straight_line)
register("tour", "the loitering GD tour (tour_plan: U visits and loiters at every GD, J cruises, the nearest GD "
         "scheduled, IT-safe average powers; no solver), the base of the residual agents", plan=_tour(False),
         residual_base=True)
register("tour-climb", "the loitering GD tour with U's altitude of best rate to the scheduled GD in each slot "
         "(tour_plan(climb=True): high where U is far from it, low above it, within V_z, the vertical budget and "
         "D_min; no solver), the base of the climbing residual agents", plan=_tour(True), residual_base=True)
register("tour-fair", "the climbing tour with slots moved to the GDs short of R_min (tour_plan(climb=True, fair=True): "
         "rmin_schedule; where the nearest GD schedule meets R_min, the climbing tour)",
         plan=_tour(True, True), residual_base=True)
register("tour-search", "the best fair climbing tour over its visiting orders (the axis order, the shortest route "
         "through the m GDs of most hover value for m = K..1, tours that loiter at those m only and pass the rest by; "
         "waypoints pulled in where a tour breaks U's budget), J pursuing E's estimate a few slots ahead, ranked by "
         "score_plan, then its powers water-filled on its own and on the SE schedule (tour_search.searched_tour_plan, "
         "power_fill.fill_powers; no solver; compiled with --search-backend jax), the base of the wide agents",
         plan=_searched_tour, residual_base=True, prepare=_prepare_searched_tour)
register("random", "uniform random actions (a floor)", build=lambda s: (RandomPolicy(s), 0.0))
