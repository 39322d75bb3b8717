"""Playing a policy for one deterministic episode and grading its plan with ``score_plan``."""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym

import uav_secure_env  # noqa: F401
from uav_secure_env import Plan, PlanScore, Scenario, core, score_plan

__all__ = ["bcd_references", "left_out_line", "Episode", "SuiteGrade", "grade_on_suite", "play"]


@dataclass(frozen=True)
class Episode:
    """One played episode: its plan and score, the environment return, and the decision time (``base_plan_s`` of it
    building a residual base's plan, the rest in ``predict``)."""

    plan: Plan
    score: PlanScore
    episode_return: float
    decision_s: float
    base_plan_s: float = 0.0


def play(policy, scenario: Scenario, seed: int = 0) -> Episode:
    """Run ``policy.predict(obs, deterministic=True)`` for one episode of ``DualUAVSecure-v0``.

    The environment is deterministic for a seed, so one episode grades a deterministic policy. It
    has the policy's ``env_config`` where the policy has one (a trained agent plays in the
    configuration it was trained in, e.g. with ``enforce_budgets``), else the default.
    ``decision_s`` is the total time spent in ``predict``, after an untimed ``warm_up(obs)`` call where the
    policy has one (a trained agent's one-off set-up is not a decision), plus, for a policy whose environment
    corrects a residual base (``env_config.residual_to``), the time to build that base's plan, which the environment
    does at its reset on the policy's behalf (the time its first build took in this process).
    """
    config = getattr(policy, "env_config", None)
    env = gym.make("DualUAVSecure-v0", scenario=scenario, config=config)
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "warm_up"):
        policy.warm_up(obs)
    base_s = _base_plan_s(scenario, config)
    total, decide, done = 0.0, base_s, False
    while not done:
        start = time.perf_counter()
        action, _ = policy.predict(obs, deterministic=True)
        decide += time.perf_counter() - start
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        done = terminated or truncated
    plan = env.unwrapped.episode_plan()
    env.close()
    return Episode(plan=plan, score=score_plan(scenario, plan), episode_return=total, decision_s=decide,
                   base_plan_s=base_s)


def _base_plan_s(scenario: Scenario, config) -> float:
    """Seconds to build the plan of ``config.residual_to``'s base on ``scenario`` (0 without a residual base), as the
    environment's reset first built it in this process (:func:`uav_secure_env.core.residual_base_seconds`)."""
    return 0.0 if config is None else core.residual_base_seconds(scenario, config)


@dataclass(frozen=True)
class SuiteGrade:
    """A deterministic policy graded on every scenario of a suite against each one's BCD result.

    ``ratios[id]`` is the ASSE over BCD's (None where BCD's is zero), ``feasible[id]`` whether the
    plan meets every constraint. ``score`` is the mean over scenarios of the ratio of each feasible
    plan and 0 for an infeasible one (a grade is only given to a feasible plan); ``rank`` orders
    policies as model selection does: more feasible scenarios first, then the higher ``score``.
    """

    ratios: dict
    feasible: dict

    @property
    def n_feasible(self) -> int:
        return sum(self.feasible.values())

    @property
    def scores(self) -> dict:
        """Each scenario's score: the ratio of a feasible plan (0 where BCD's ASSE is zero), 0 for an infeasible one."""
        return {k: float(r or 0.0) if self.feasible[k] else 0.0 for k, r in self.ratios.items()}

    @property
    def score(self) -> float:
        return sum(self.scores.values()) / max(len(self.ratios), 1)

    @property
    def rank(self) -> tuple[int, float]:
        return self.n_feasible, self.score

    @property
    def graded(self) -> dict:
        """The ratio of each feasible plan (on a scenario where BCD's ASSE is positive), by scenario id."""
        return {k: r for k, r in self.ratios.items() if self.feasible[k] and r is not None}

    @property
    def mean_graded(self) -> float | None:
        """The mean ratio of the feasible plans, or None if there is none."""
        graded = self.graded
        return sum(graded.values()) / len(graded) if graded else None

    @property
    def worst(self) -> tuple[str, float] | None:
        """The feasible plan with the lowest ratio: ``(scenario id, ratio)``, or None if there is none."""
        graded = self.graded
        return min(graded.items(), key=lambda kv: kv[1]) if graded else None

    @property
    def mean_all(self) -> float:
        """The mean ratio of every plan, feasible or not (0 when no ratio is defined)."""
        ratios = [r for r in self.ratios.values() if r is not None]
        return sum(ratios) / max(len(ratios), 1)


def bcd_references(scenarios: dict[str, Scenario]) -> tuple[dict[str, float], dict[str, str]]:
    """BCD's ASSE on each scenario it solves (a shipped suite's shipped result, else the solver's cache or a solve) and
    the message of each it cannot: a grade against BCD leaves those out (there is nothing to grade against) and says
    so."""
    from solvers import solve
    from solvers.bcd import SolverError

    solved, failed = {}, {}
    for sid, scenario in scenarios.items():
        try:
            solved[sid] = solve(scenario).asse
        except SolverError as exc:
            failed[sid] = str(exc)
    return solved, failed


def left_out_line(failed: dict[str, str], suite: str) -> str:
    """The line saying which scenarios of ``suite`` a grade leaves out because BCD has no plan for them ("" if none)."""
    if not failed:
        return ""
    first = next(iter(failed.values())).split(";")[0]
    return (f"BCD found no feasible plan for {len(failed)} of suite {suite}'s scenarios ({', '.join(sorted(failed))}: "
            f"{first}); the grade leaves them out.")


def grade_on_suite(policy, scenarios: dict[str, Scenario], bcd_asse: dict[str, float]) -> SuiteGrade:
    """Play ``policy`` once on each scenario and grade it against ``bcd_asse[id]`` (see :class:`SuiteGrade`)."""
    ratios, feasible = {}, {}
    for sid, scenario in scenarios.items():
        score = play(policy, scenario).score
        ratios[sid] = score.asse / bcd_asse[sid] if bcd_asse[sid] > 0 else None
        feasible[sid] = bool(score.feasible)
    return SuiteGrade(ratios, feasible)
