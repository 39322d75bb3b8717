"""Subproblem P2.1: GD scheduling for fixed powers and trajectories, a linear program."""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from uav_secure_env import Plan, physics
from uav_secure_env.scenario import Scenario

from .channels import jammer_pu_gain

__all__ = ["ScheduleSubproblem"]


class ScheduleSubproblem:
    """P2.1 with a_k[n] relaxed to [0, 1] (p11c), built once per scenario and re-solved with new parameters.

    ``max sum_k eta_k`` s.t. ``eta_k <= (1/N) sum_n a_k[n] R_sec^k[n]`` and ``eta_k >= R_min`` (p01r),
    ``sum_k a_k[n] <= 1`` (diaodu1), the IT constraint (IT) and the shared GD power budget (p01b).
    The secrecy SE ``R_sec^k[n]`` is what D_k would get in slot n at that slot's GD power, from
    :func:`uav_secure_env.physics.slot_outcome`. Every constraint is scaled to O(1): rates in
    bps/Hz, interference divided by Gamma, power by P_K^ave.

    Binary recovery: slot n schedules ``argmax_k a_k[n]`` when that value is at least 0.5 and no
    GD otherwise; the BCD loop then re-scores the rounded schedule with ``score_plan`` and keeps it
    only if it is feasible and not worse.
    """

    def __init__(self, scenario: Scenario, r_min_margin: float = 1e-6):
        s = scenario
        n, k = s.n_slots, s.n_gds
        self.scenario = s
        self.a = cp.Variable((k, n), name="a")  # a_k[n]
        self.eta = cp.Variable(k, name="eta")  # eta_k
        self.r_sec = cp.Parameter((k, n), name="R_sec")  # R_sec^k[n], bps/Hz
        self.it_gd = cp.Parameter((k, n), nonneg=True, name="P_k_hkP_over_Gamma")  # P_k[n] E[h_kP] / Gamma
        self.it_room = cp.Parameter(n, name="IT_room")  # (Gamma - J's interference) / Gamma
        self.power = cp.Parameter((k, n), nonneg=True, name="P_k_over_PKave")  # P_k[n] / P_K^ave
        constraints = [
            self.eta <= cp.sum(cp.multiply(self.a, self.r_sec), axis=1) / n,
            self.eta >= s.r_min_bps_hz * (1 + r_min_margin),  # p01r
            cp.sum(self.a, axis=0) <= 1,  # diaodu1
            self.a >= 0, self.a <= 1,  # p11c
            cp.sum(cp.multiply(self.a, self.it_gd), axis=0) <= self.it_room,  # IT
            cp.sum(cp.multiply(self.a, self.power)) <= n,  # p01b: (1/N) sum a P <= P_K^ave
        ]
        self.problem = cp.Problem(cp.Maximize(cp.sum(self.eta)), constraints)
        assert self.problem.is_dpp()

    def set_point(self, plan: Plan) -> None:
        """Fill the parameters from the current plan (its positions and per-slot powers)."""
        s = self.scenario
        k, n = s.n_gds, s.n_slots
        every = np.repeat(np.arange(k)[:, None], n, axis=1)
        out = physics.slot_outcome(s, plan.u[None], plan.j[None], s.e_track[None], plan.p_gd[None], plan.p_j[None],
                                   every)
        self.r_sec.value = out.sse
        self.it_gd.value = plan.p_gd[None, :] * s.gd_pu_mean_gain[:, None] / s.gamma_w
        room = 1.0 - plan.p_j * jammer_pu_gain(s, plan.j) / s.gamma_w
        self.it_room.value = room * (1 - 1e-7)
        self.power.value = np.repeat(plan.p_gd[None, :], k, axis=0) / max(s.p_gd_avg_w, 1e-300)

    def schedule(self) -> np.ndarray:
        """The rounded schedule from the relaxed solution (see the class docstring)."""
        a = np.asarray(self.a.value)
        best = np.argmax(a, axis=0)
        return np.where(a.max(axis=0) >= 0.5, best, -1)
