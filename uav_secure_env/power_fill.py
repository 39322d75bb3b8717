"""Water-filling of a plan's powers on its fixed tracks and schedule (the searched tour's last step, issue #24).

The heuristics give every scheduled slot the average powers P_K^ave and P_J^ave (reduced for the IT constraint).
BCD's power block P2.2b spends them where they buy most secrecy SE; on the fair tour's tracks that block adds 3.6
points of BCD's ASSE on ``val-wide`` (``benchmarks/session16/headroom.py``). This module does the same without a
solver, one power at a time:

* the GD power: in each slot the secrecy SE of the paper's objective (keda1 with the r_E bounds,
  :func:`~uav_secure_env.physics.slot_outcome`) on a grid of :data:`FILL_GRID` powers over ``[0, cap_n]``, where
  ``cap_n`` is P_K^max reduced to what the IT constraint leaves beside J's interference (idle slots 0); each slot
  takes the grid power maximising ``SE_n(p) - lambda p``, with the price ``lambda >= 0`` found by bisection so that
  the average meets P_K^ave (p01b); with the price 0 if that already does;
* J's power the same way, its cap what IT leaves beside the scheduled GD's interference (p01f, p01g);
* GD, J, GD, J in turn, each step kept only if the plan then ranks better by the paper's metric (feasible first,
  then ASSE: a step that breaks R_min is dropped).

The price is a Lagrange multiplier of the average-power budget: the allocation is exact on the grid for a concave
SE and a good heuristic otherwise (the secrecy SE is not concave in the jamming power).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from . import physics
from .plan import Plan, score_plan
from .policies import IT_MARGIN
from .scenario import Scenario
from .xp import namespace

__all__ = ["fill_powers", "fill_one_power", "power_grid", "rank", "FILL_GRID", "FILL_ROUNDS"]

#: Grid points per slot over [0, cap_n] (the allocation's resolution is cap_n / (FILL_GRID - 1)).
FILL_GRID = 64
#: The powers filled in turn; each step is kept only where the plan ranks better.
FILL_ROUNDS = ("gd", "j", "gd", "j")
#: Bisection steps on the price (a relative precision of 2^-40 on its bracket).
_BISECTION = 40


def rank(score) -> tuple:
    """Sort key of a scored plan, best first: feasible, then the highest ASSE; else the least summed excess."""
    return (0, -score.asse) if score.feasible else (1, sum(score.violations.values()), -score.asse)


def power_grid(which: str, active, p_gd, p_j, jam_gain, gd_gain, gamma_w, p_max):
    """``[FILL_GRID, N]``: each slot's grid of the powers that :func:`fill_one_power` tries for ``which`` (``"gd"`` or
    ``"j"``), evenly from 0 to its cap: the peak ``p_max`` or what leaves the other power's interference at P within
    ``(1 - IT_MARGIN) Gamma`` (the GD powers 0 in idle slots); ``jam_gain`` and ``gd_gain`` (``[N]``) J's and the
    scheduled GD's gains to P. numpy, or JAX for JAX arrays (the compiled search's fill,
    :mod:`uav_secure_env.compiled_search.plans`)."""
    xp = namespace(p_gd, p_j, jam_gain)
    room = gamma_w * (1.0 - IT_MARGIN)
    if which == "gd":
        cap = xp.where(active, xp.clip((room - p_j * jam_gain) / gd_gain, 0.0, p_max), 0.0)
    else:
        cap = xp.clip((room - xp.where(active, p_gd, 0.0) * gd_gain) / jam_gain, 0.0, p_max)
    return np.linspace(0.0, 1.0, FILL_GRID)[:, None] * cap[None, :]


def fill_one_power(scenario: Scenario, plan: Plan, which: str) -> Plan:
    """``plan`` with the GD powers (``which="gd"``) or J's (``"j"``) water-filled on its tracks and schedule (see the
    module docstring); the other power is kept."""
    if which not in ("gd", "j"):
        raise ValueError(f"which: must be 'gd' or 'j', got {which!r}")
    s = scenario
    n = s.n_slots
    active = plan.schedule >= 0
    jam_gain = physics.jammer_interference_at_pu(1.0, np.hypot(plan.j[:, 0] - s.pu_xy[0], plan.j[:, 1] - s.pu_xy[1]),
                                                 plan.j[:, 2], **physics.channel_constants(s))
    gd_gain = s.gd_pu_mean_gain[np.maximum(plan.schedule, 0)]
    grid = power_grid(which, active, plan.p_gd, plan.p_j, jam_gain, gd_gain, s.gamma_w,
                      s.p_gd_max_w if which == "gd" else s.p_j_max_w)
    if which == "gd":
        sse = physics.slot_outcome(s, plan.u[None], plan.j[None], s.e_track[None], grid, plan.p_j[None],
                                   plan.schedule[None]).sse
        budget = n * s.p_gd_avg_w
    else:
        sse = physics.slot_outcome(s, plan.u[None], plan.j[None], s.e_track[None], plan.p_gd[None], grid,
                                   plan.schedule[None]).sse
        budget = n * s.p_j_avg_w
    budget *= 1.0 - 1e-9
    slots = np.arange(n)

    def allocation(price: float) -> np.ndarray:
        return grid[np.argmax(sse - price * grid, axis=0), slots]

    power = allocation(0.0)
    if power.sum() > budget:  # the budget binds: bisect the price between 0 and one high enough
        low, high = 0.0, 1.0
        while allocation(high).sum() > budget:
            high *= 4.0
        for _ in range(_BISECTION):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if allocation(mid).sum() > budget else (low, mid)
        power = allocation(high)
    return dataclasses.replace(plan, **{"p_gd" if which == "gd" else "p_j": power})


def fill_powers(scenario: Scenario, plan: Plan) -> Plan:
    """``plan`` after :data:`FILL_ROUNDS` of :func:`fill_one_power`, each kept only where the plan ranks better by
    :func:`~uav_secure_env.plan.score_plan` (so never worse than ``plan``)."""
    best, best_key = plan, rank(score_plan(scenario, plan))
    for which in FILL_ROUNDS:
        candidate = fill_one_power(scenario, best, which)
        key = rank(score_plan(scenario, candidate))
        if key < best_key:
            best, best_key = candidate, key
    return best
