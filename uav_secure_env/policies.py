"""Policies that play a plan in the environment, and the straight-line heuristic plan."""

from __future__ import annotations

import numpy as np

from . import actions, physics
from .plan import Plan
from .scenario import Scenario, constant_speed_track

__all__ = ["PlanPolicy", "straight_line_plan", "it_safe_powers"]


class PlanPolicy:
    """Replays a :class:`Plan` in ``DualUAVSecure-v0`` with SB3's ``predict`` interface.

    The slot is read from the observation's ``time_left`` entry, so the policy is stateless and
    works with any rollout loop (SB3's ``evaluate_policy`` included). Its actions are the exact
    inverse of the environment's action mapping (:func:`~uav_secure_env.actions.encode_action`),
    returned in float64 so that replaying a feasible plan reproduces its positions and powers to
    floating-point rounding and the episode return equals ``score_plan(...).asse``.
    """

    def __init__(self, scenario: Scenario, plan: Plan):
        plan.check_against(scenario)
        self.scenario = scenario
        self.plan = plan
        dt = scenario.slot_s
        n = scenario.n_slots
        v_u = np.vstack([np.diff(plan.u, axis=0) / dt, np.zeros((1, 3))])
        v_j = np.vstack([np.diff(plan.j, axis=0) / dt, np.zeros((1, 3))])
        self._actions = np.stack([actions.encode_action(scenario, v_u[i], v_j[i], plan.p_gd[i], plan.p_j[i],
                                                        int(plan.schedule[i])) for i in range(n)])

    def slot_of(self, obs: np.ndarray) -> np.ndarray:
        """0-based slot index from the observation's ``time_left = (N - n) / (N - 1)``."""
        n = self.scenario.n_slots
        time_left = np.asarray(obs, dtype=float)[..., 0]
        return np.clip(np.rint((1.0 - time_left) * (n - 1)).astype(np.int64), 0, n - 1)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        """Return ``(action, state)`` like ``stable_baselines3.common.base_class.BaseAlgorithm.predict``."""
        return self._actions[self.slot_of(observation)], state


def straight_line_plan(scenario: Scenario) -> Plan:
    """A simple, documented baseline: fly straight, serve the nearest GD, cap powers for the IT.

    * U and J fly straight from their start to their end positions at constant velocity (for the
      paper's scenario 10.26 m/s, about 126 W, within both horizontal budgets; no net climb).
    * Each slot schedules the GD nearest to U horizontally.
    * J jams at ``P_J^ave``, reduced where needed so that its own interference at P stays within
      Gamma / 2 (IT); the scheduled GD transmits at ``P_K^ave``, reduced so that the total
      interference stays within Gamma. Powers never exceed their averages, so (p01b, p01f) hold.

    It is open-loop and ignores E, so it is a floor for any learned or optimised policy.
    """
    s = scenario
    n = s.n_slots
    u = constant_speed_track(s.u_start_m, s.u_end_m, n)
    j = constant_speed_track(s.j_start_m, s.j_end_m, n)
    schedule = nearest_gd_schedule(s, u)
    p_gd, p_j = it_safe_powers(s, j, schedule, min(s.p_gd_avg_w, s.p_gd_max_w), min(s.p_j_avg_w, s.p_j_max_w))
    return Plan(u=u, j=j, p_gd=p_gd, p_j=p_j, schedule=schedule)


def nearest_gd_schedule(scenario: Scenario, u: np.ndarray) -> np.ndarray:
    """``[N]`` index of the GD nearest to U horizontally in each slot."""
    gd = scenario.gd_xy
    return np.argmin(np.hypot(u[:, None, 0] - gd[None, :, 0], u[:, None, 1] - gd[None, :, 1]), axis=1)


def it_safe_powers(scenario: Scenario, j: np.ndarray, schedule: np.ndarray, p_gd: float, p_j: float,
                   jammer_share: float = 0.5, margin: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Powers ``p_gd``, ``p_j`` per slot, each reduced only where needed to keep the IT constraint.

    J's own interference at P is kept within ``jammer_share * Gamma``; the scheduled GD then gets
    at most what is left of ``(1 - margin) Gamma`` (IT), so the plan is strictly feasible, as the
    solver's subproblems need at their expansion point. Idle slots carry no GD power.
    """
    s = scenario
    jam_gain = physics.jammer_interference_at_pu(1.0, np.hypot(j[:, 0] - s.pu_xy[0], j[:, 1] - s.pu_xy[1]), j[:, 2],
                                                 **physics.channel_constants(s))
    pj = np.minimum(p_j, jammer_share * s.gamma_w / jam_gain)
    headroom = s.gamma_w * (1.0 - margin) - pj * jam_gain
    active = np.asarray(schedule) >= 0
    gd = np.minimum(p_gd, headroom / s.gd_pu_mean_gain[np.maximum(schedule, 0)])
    return np.where(active, gd, 0.0), pj
