"""The BCD benchmark policy: plays a solver result in ``DualUAVSecure-v0``."""

from __future__ import annotations

from uav_secure_env import PlanPolicy

from .result import SolveResult

__all__ = ["BCDPolicy"]


class BCDPolicy(PlanPolicy):
    """SB3-style ``predict(obs, deterministic=True)`` policy that replays a :class:`SolveResult`.

    Its undiscounted episode return in the result's scenario equals ``result.asse`` (the plan is
    feasible, so no penalty applies), to floating-point rounding.
    """

    def __init__(self, result: SolveResult):
        super().__init__(result.scenario, result.plan)
        self.result = result
