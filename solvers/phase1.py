"""Phase 1 of Algorithm 1: the per-GD R_min targets and objective weights that every subproblem takes.

Each subproblem bounds each GD's average (surrogate) SSE by ``eta_k``, states p01r as ``eta_k >=
r_req_k`` and maximises ``sum_k w_k eta_k`` with ``eta_k <= cap_k``, with ``r_req``, ``w`` and
``cap`` cvxpy parameters, so one built problem serves both phases:

* phase 2 (Algorithm 1 proper, :meth:`Targets.normal`): ``r_req_k = R_min (1 + margin)``,
  ``w_k = 1`` and no cap (``NO_CAP``): the paper's problem, whose objective is the ASSE;
* phase 1 (:func:`phase1_targets`, a start that misses R_min): the GDs below R_min get the weight
  ``W`` (the penalty) and a cap at R_min, the others weight 1 and no cap, so the objective is the
  ASSE minus ``W`` times the R_min shortfall, up to a constant (an exact penalty: beyond R_min a GD
  short of it gains nothing more than its plain weight, below it each bps/Hz counts ``W`` times).
  ``r_req_k = min(R_min (1 + margin), SSE_k - PHASE1_SLACK)``, so the current plan stays feasible
  for the subproblem (every bound is tight there) and no GD can fall by more than the slack. A
  block's candidate is kept when every other constraint of P1 holds, the total shortfall
  :func:`r_min_shortfall` does not grow and the merit ``ASSE - W shortfall`` (the true value of
  what the subproblems maximise) does not fall, one of the two strictly better
  (:func:`phase1_better`): a rounded schedule that buys a little R_min with much ASSE is refused
  until ``W`` says it is worth it. ``W`` starts at
  ``PHASE1_PENALTY[0]`` and grows tenfold, up to ``PHASE1_PENALTY[1]``, after an iteration that cuts
  the shortfall by less than ``PHASE1_SLOW``: a small ``W`` keeps the ASSE that phase 2 starts
  from, a large one gets R_min where it is expensive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_secure_env import PlanScore, Scenario

__all__ = ["Targets", "phase1_targets", "r_min_shortfall", "phase1_better", "other_violations", "R_MIN_MARGIN",
           "PHASE1_SLACK", "PHASE1_PENALTY", "PHASE1_SLOW", "NO_CAP"]

#: Relative margin of p01r in the subproblems, so that solver round-off keeps new plans above R_min.
R_MIN_MARGIN = 1e-6
#: How far below its current SSE (bps/Hz) a GD short of R_min may go in a phase-1 subproblem.
PHASE1_SLACK = 1e-7
#: First and largest penalty weight ``W`` of the GDs short of R_min in phase 1 (1 for the others).
PHASE1_PENALTY = (10.0, 1e4)
#: A phase-1 iteration that cuts the shortfall by less than this fraction multiplies ``W`` by ten.
PHASE1_SLOW = 0.1
#: ``cap_k`` of a GD without a cap, bps/Hz (far above any secrecy SE).
NO_CAP = 1e3


@dataclass(frozen=True)
class Targets:
    """Per-GD R_min requirement ``r_req`` (p01r), objective weight ``weight`` and the cap ``cap`` on
    what a GD's SSE counts in the objective (bps/Hz), for the subproblems."""

    r_req: np.ndarray
    weight: np.ndarray
    cap: np.ndarray

    @classmethod
    def normal(cls, scenario: Scenario) -> "Targets":
        """Phase 2: ``r_req_k = R_min (1 + R_MIN_MARGIN)``, ``w_k = 1``, no cap (the paper's subproblems)."""
        k = scenario.n_gds
        return cls(np.full(k, scenario.r_min_bps_hz * (1 + R_MIN_MARGIN)), np.ones(k), np.full(k, NO_CAP))


def phase1_targets(scenario: Scenario, gd_sse: np.ndarray, penalty: float) -> Targets:
    """Phase-1 targets at a plan whose GDs have the average SSEs ``gd_sse``, with the penalty weight
    ``penalty`` (``W`` in the module docstring)."""
    normal = Targets.normal(scenario)
    short = gd_sse < normal.r_req
    return Targets(np.minimum(normal.r_req, gd_sse - PHASE1_SLACK), np.where(short, penalty, 1.0),
                   np.where(short, normal.r_req, NO_CAP))


def r_min_shortfall(scenario: Scenario, score: PlanScore) -> float:
    """Total R_min shortfall ``sum_k max(0, R_min - SSE_k)`` in bps/Hz; zero when p01r holds (within
    score_plan's tolerance)."""
    if score.constraints["r_min"].satisfied:
        return 0.0
    return float(np.maximum(scenario.r_min_bps_hz - score.gd_sse, 0.0).sum())


def other_violations(score: PlanScore) -> dict[str, float]:
    """The violated constraints of P1 other than R_min (p01r), which phase 1 does not repair."""
    return {name: amount for name, amount in score.violations.items() if name != "r_min"}


def phase1_better(scenario: Scenario, cand: PlanScore, current: PlanScore, penalty: float) -> bool:
    """Whether phase 1 keeps ``cand`` over ``current`` with the penalty weight ``penalty``: every
    constraint but R_min holds, the shortfall does not grow, the merit ``ASSE - penalty * shortfall``
    does not fall, and the shortfall falls or the ASSE rises."""
    if other_violations(cand) or not np.isfinite(cand.asse):
        return False
    new, old = r_min_shortfall(scenario, cand), r_min_shortfall(scenario, current)
    merit_ok = cand.asse - penalty * new >= current.asse - penalty * old
    return new <= old and merit_ok and (new < old or cand.asse > current.asse)
