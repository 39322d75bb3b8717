"""Subproblem P2.1: GD scheduling for fixed powers and trajectories, a linear program."""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from uav_secure_env import Plan, physics
from uav_secure_env.scenario import Scenario

from .channels import jammer_pu_gain
from .phase1 import Targets

__all__ = ["ScheduleSubproblem"]


class ScheduleSubproblem:
    """P2.1 with a_k[n] relaxed to [0, 1] (p11c), built once per scenario and re-solved with new parameters.

    ``max sum_k w_k eta_k`` s.t. ``eta_k <= (1/N) sum_n a_k[n] R_sec^k[n]``, ``eta_k <= cap_k``, ``eta_k >= r_req_k``
    (p01r),
    ``sum_k a_k[n] <= 1`` (diaodu1), the IT constraint (IT) and the shared GD power budget (p01b).
    The secrecy SE ``R_sec^k[n]`` is what D_k would get in slot n at that slot's GD power, from
    :func:`uav_secure_env.physics.slot_outcome`. Every constraint is scaled to O(1): rates in
    bps/Hz, interference divided by Gamma, power by P_K^ave. The weights ``w_k``, caps ``cap_k`` and
    requirements ``r_req_k`` are parameters (:class:`~solvers.phase1.Targets`): 1, none and R_min in
    Algorithm 1 proper.

    The plan holds one power per slot, that of the scheduled GD; P2.1's ``P_k[n]`` of any other GD
    k is that power capped by what the IT constraint leaves for D_k in slot n (``(Gamma - J's
    interference) / E[h_kP]``), so every binary schedule meets IT and p01b at the powers
    :meth:`powers` returns, and the current schedule keeps its powers and its value.

    Binary recovery: slot n schedules ``argmax_k a_k[n]`` when that value is at least 0.5 and no
    GD otherwise; then every GD left below R_min takes, one at a time, the slots with the largest
    ``a_k[n]`` from GDs (or idle slots) that stay at or above R_min without them (:meth:`schedule`).
    The BCD loop re-scores the schedule with ``score_plan`` and keeps it only if it is feasible and not
    worse (phase 1: if the R_min shortfall does not grow).
    """

    def __init__(self, scenario: Scenario):
        s = scenario
        n, k = s.n_slots, s.n_gds
        self.scenario = s
        self.a = cp.Variable((k, n), name="a")  # a_k[n]
        self.eta = cp.Variable(k, name="eta")  # eta_k
        self.r_sec = cp.Parameter((k, n), name="R_sec")  # R_sec^k[n], bps/Hz
        self.it_gd = cp.Parameter((k, n), nonneg=True, name="P_k_hkP_over_Gamma")  # P_k[n] E[h_kP] / Gamma
        self.it_room = cp.Parameter(n, name="IT_room")  # (Gamma - J's interference) / Gamma
        self.power = cp.Parameter((k, n), nonneg=True, name="P_k_over_PKave")  # P_k[n] / P_K^ave
        self.r_req = cp.Parameter(k, name="r_req")  # r_req_k, bps/Hz
        self.weight = cp.Parameter(k, nonneg=True, name="w_k")
        self.cap = cp.Parameter(k, name="cap_k")  # bps/Hz
        constraints = [
            self.eta <= cp.sum(cp.multiply(self.a, self.r_sec), axis=1) / n,
            self.eta <= self.cap,
            self.eta >= self.r_req,  # p01r
            cp.sum(self.a, axis=0) <= 1,  # diaodu1
            self.a >= 0, self.a <= 1,  # p11c
            cp.sum(cp.multiply(self.a, self.it_gd), axis=0) <= self.it_room,  # IT
            cp.sum(cp.multiply(self.a, self.power)) <= n,  # p01b: (1/N) sum a P <= P_K^ave
        ]
        self.problem = cp.Problem(cp.Maximize(self.weight @ self.eta), constraints)
        assert self.problem.is_dpp()

    def set_point(self, plan: Plan, targets: Targets | None = None) -> None:
        """Fill the parameters from the current plan (its positions and per-slot powers) and the
        targets (default :meth:`Targets.normal <solvers.phase1.Targets.normal>`)."""
        s = self.scenario
        k, n = s.n_gds, s.n_slots
        targets = targets or Targets.normal(s)
        self.r_req.value, self.weight.value, self.cap.value = targets.r_req, targets.weight, targets.cap
        self._goal = Targets.normal(s).r_req
        room = 1.0 - plan.p_j * jammer_pu_gain(s, plan.j) / s.gamma_w
        cap = np.maximum(room, 0.0) * (1 - 1e-7) * s.gamma_w / s.gd_pu_mean_gain[:, None]  # IT's P_k[n] cap
        every = np.repeat(np.arange(k)[:, None], n, axis=1)
        self._p_k = np.where(every == plan.schedule[None, :], plan.p_gd[None, :], np.minimum(plan.p_gd[None, :], cap))
        out = physics.slot_outcome(s, plan.u[None], plan.j[None], s.e_track[None], self._p_k, plan.p_j[None], every)
        self.r_sec.value = out.sse
        self.it_gd.value = self._p_k * s.gd_pu_mean_gain[:, None] / s.gamma_w
        self.it_room.value = room * (1 - 1e-7)
        self.power.value = self._p_k / max(s.p_gd_avg_w, 1e-300)

    def schedule(self) -> np.ndarray:
        """The binary schedule recovered from the relaxed solution (see the class docstring)."""
        a = np.asarray(self.a.value)
        sched = np.where(a.max(axis=0) >= 0.5, np.argmax(a, axis=0), -1)
        rates = np.asarray(self.r_sec.value) / self.scenario.n_slots  # each slot's share of eta_k
        avg = np.array([rates[k, sched == k].sum() for k in range(len(a))])
        for k in np.argsort(avg - self._goal):
            if avg[k] < self._goal[k]:
                sched, avg = self._repair(k, sched, avg, rates)
        return sched

    def _repair(self, k: int, sched: np.ndarray, avg: np.ndarray, rates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Give GD k, short of R_min, the slots that cost the least per bps/Hz gained, from idle slots and
        GDs that stay at or above R_min, until it meets R_min; unchanged if it cannot."""
        before = sched, avg
        sched, avg, goal, slots = sched.copy(), avg.copy(), self._goal, np.arange(len(sched))
        while avg[k] < goal[k]:
            owner = np.maximum(sched, 0)
            loss = np.where(sched >= 0, rates[owner, slots], 0.0)
            free = (sched != k) & (rates[k] > 0) & ((sched < 0) | (avg[owner] - loss >= goal[owner]))
            if not free.any():
                return before
            slot = int(slots[free][np.argmax(rates[k][free] / np.maximum(loss[free], 1e-12))])
            if sched[slot] >= 0:
                avg[sched[slot]] -= loss[slot]
            sched[slot], avg[k] = k, avg[k] + rates[k, slot]
        return sched, avg

    def powers(self, schedule: np.ndarray) -> np.ndarray:
        """The GD power ``P_k[n]`` of each slot under ``schedule`` (zero where no GD is scheduled)."""
        active = schedule >= 0
        return np.where(active, self._p_k[np.maximum(schedule, 0), np.arange(len(schedule))], 0.0)
