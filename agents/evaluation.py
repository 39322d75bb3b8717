"""Playing a policy for one deterministic episode and grading its plan with ``score_plan``."""

from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym

import uav_secure_env  # noqa: F401
from uav_secure_env import Plan, PlanScore, Scenario, score_plan

__all__ = ["Episode", "play"]


@dataclass(frozen=True)
class Episode:
    """One played episode: its plan and score, the environment return, and the decision time."""

    plan: Plan
    score: PlanScore
    episode_return: float
    decision_s: float


def play(policy, scenario: Scenario, seed: int = 0) -> Episode:
    """Run ``policy.predict(obs, deterministic=True)`` for one episode of ``DualUAVSecure-v0``.

    The environment is deterministic for a seed, so one episode grades a deterministic policy.
    ``decision_s`` is the total time spent in ``predict``.
    """
    env = gym.make("DualUAVSecure-v0", scenario=scenario)
    obs, _ = env.reset(seed=seed)
    total, decide, done = 0.0, 0.0, False
    while not done:
        start = time.perf_counter()
        action, _ = policy.predict(obs, deterministic=True)
        decide += time.perf_counter() - start
        obs, reward, terminated, truncated, _ = env.step(action)
        total += reward
        done = terminated or truncated
    plan = env.unwrapped.episode_plan()
    env.close()
    return Episode(plan=plan, score=score_plan(scenario, plan), episode_return=total, decision_s=decide)
