"""The searched tour (issue #24): the best of a few loitering GD tours, J chasing E, water-filled powers; a baseline
and residual base built in tens of milliseconds without a solver.

The climbing, fair tour (:func:`~uav_secure_env.policies.tour_plan`) visits every GD in their order along U's
start-end axis. Over the wide distribution that order zigzags, and where many GDs share a short mission the tour
does not fit U's budget at all, so U falls back to the straight cruise (R_min then breaks on the GDs it passes far
from). BCD's tracks with the heuristic's own schedule and powers reach 97.6 % of BCD on ``val-wide`` against the
fair tour's 83.6 % (``benchmarks/session16/headroom.py``): the tracks are most of what the tour loses. This module
searches over U's, flies J after E, and then spends the powers where they buy most:

* **orders** (:func:`tour_orders`): the axis order, and the shortest route (:func:`shortest_order`) through the m
  GDs of most :func:`hover_value`, for m = K down to 1 (the others are served in passing: the fair schedule gives
  them the slots they need where U passes nearest);
* **pulls** (:data:`ROUTE_PULLS`): a tour that does not fit U's budget or V_xy is tried again with its waypoints
  pulled towards the start-end segment (:func:`~uav_secure_env.policies.tour_track`'s ``pull``); U's straight
  cruise (:func:`~uav_secure_env.policies.cruise_track`) is a candidate too;
* **J** pursues E's estimate (:func:`jammer_chase_track`, as BCD's jammer does) where its budgets allow, else
  cruises;
* each of U's tracks gets the climbing tour's altitudes, nearest-GD schedule, R_min repair and IT-safe average powers
  (:func:`~uav_secure_env.policies.climbing_plan`, ``fair=True``, J's share of Gamma :data:`SEARCH_JAMMER_SHARE`),
  and the plans are ranked by the paper's metric (:func:`~uav_secure_env.plan.score_plan`): feasible before
  infeasible, then by ASSE; among infeasible ones, the least summed relative excess (the first candidate wins a
  tie). The fair tour's own plan is the first candidate, so the search never ranks below it;
* the best plan's powers are then water-filled on its tracks and schedule
  (:func:`~uav_secure_env.power_fill.fill_powers`), each step kept only where the plan ranks better.

``evaluate.py tour-search`` plays it; ``EnvConfig(residual_to="tour-search")`` corrects it. On ``test-wide`` it is
feasible on all 160 scenarios BCD solved, at 94.6 % of BCD (93.9-95.0 % in each K slice), and on the K = 4 ``test``
suite 64/64 at 94.5 % (``benchmarks/RESULTS.md``, "The searched tour").
"""

from __future__ import annotations

import itertools
import math
from functools import lru_cache

import numpy as np

from . import physics
from .actions import project_horizontal_xy, project_vertical
from .plan import Plan, score_plan
from .power_fill import fill_powers, rank
from .policies import IT_MARGIN, axis_order, climbing_plan, cruise_track, toward_chord, tour_plan, tour_track
from .scenario import Scenario

__all__ = ["hover_value", "shortest_order", "tour_orders", "jammer_chase_track", "searched_tour_plan", "best_tour",
           "ROUTE_PULLS", "CHASE_SPEEDS", "CHASE_CLEARANCE_M", "SEARCH_JAMMER_SHARE", "EXACT_ROUTE_MAX_GDS"]

#: Waypoint pulls tried in turn when a tour does not fit U's budget or V_xy (1 = over the GDs).
ROUTE_PULLS = (1.0, 0.75, 0.5, 0.25)
#: J's pursuit speeds (:func:`jammer_chase_track`) as shares of V_xy, tried fastest first until J's budgets hold.
CHASE_SPEEDS = (1.0, 0.85, 0.7, 0.55, 0.4)
#: J shadows E's estimate this far beyond D_min below it (m).
CHASE_CLEARANCE_M = 1.0
#: The share of Gamma J's interference at P may take in the candidates' IT-safe average powers (the fair tour's
#: 0.5 leaves a GD next to P too little at low Gamma; J's water-filling then takes what the GDs leave). Chosen on
#: ``val-wide`` among 0.5, 0.2 and 0.05 (94.20, 94.26, 94.21 % of BCD, all feasible).
SEARCH_JAMMER_SHARE = 0.2
#: Beyond this many GDs the shortest route is the nearest-neighbour one instead of the exact one.
EXACT_ROUTE_MAX_GDS = 7


def hover_value(scenario: Scenario) -> np.ndarray:
    """Each GD's ``[K]`` secrecy SE (bps/Hz) averaged over the mission with U hovering above it at
    H_min, J silent and the GD at P_K^ave or less where the IT constraint needs it: how much time
    spent at the GD is worth. A GD next to P (its power capped by IT) or under E's track is weak."""
    s = scenario
    n, k = s.n_slots, s.n_gds
    u = np.zeros((k, n, 3))
    u[..., :2], u[..., 2] = s.gd_xy[:, None, :], s.h_min_m
    p_gd = np.minimum(s.p_gd_avg_w, s.gamma_w * (1 - IT_MARGIN) / s.gd_pu_mean_gain)[:, None] * np.ones((k, n))
    schedule = np.repeat(np.arange(k)[:, None], n, axis=1)
    out = physics.slot_outcome(s, u, u, np.broadcast_to(s.e_track, (k, n, 3)), p_gd, np.zeros((k, n)), schedule)
    return out.sse.mean(axis=1)


@lru_cache(maxsize=EXACT_ROUTE_MAX_GDS)
def _permutations(m: int) -> np.ndarray:
    """``[m!, m]``: every permutation of ``range(m)``, in ``itertools.permutations``' order."""
    return np.array(list(itertools.permutations(range(m))), dtype=np.int64).reshape(-1, m)


def shortest_order(scenario: Scenario, gds) -> tuple[int, ...]:
    """The order of ``gds`` on the shortest route U's start -> those GDs -> U's end (exact, the first shortest in
    ``itertools.permutations``' order, up to :data:`EXACT_ROUTE_MAX_GDS` GDs; nearest neighbour beyond)."""
    s = scenario
    gds = np.asarray(list(gds), dtype=np.int64)
    start, end = (p[:2] for p in s.endpoints("u"))
    if len(gds) <= EXACT_ROUTE_MAX_GDS:
        orders = gds[_permutations(len(gds))]
        points = np.concatenate([np.broadcast_to(start, (len(orders), 1, 2)), s.gd_xy[orders],
                                 np.broadcast_to(end, (len(orders), 1, 2))], axis=1)
        lengths = np.sqrt((np.diff(points, axis=1) ** 2).sum(axis=2)).sum(axis=1)
        return tuple(int(i) for i in orders[int(np.argmin(lengths))])
    order, here, left = [], start, [int(i) for i in gds]
    while left:
        order.append(min(left, key=lambda i: np.linalg.norm(s.gd_xy[i] - here)))
        here = s.gd_xy[order[-1]]
        left.remove(order[-1])
    return tuple(order)


def tour_orders(scenario: Scenario) -> dict[str, tuple[int, ...]]:
    """The searched visiting orders by name: ``axis`` (:func:`~uav_secure_env.policies.axis_order`) and
    ``shortest-m`` for m = K..1 (the shortest route through the m GDs of most :func:`hover_value`), each order
    once (the first name it gets)."""
    s = scenario
    strongest = np.argsort(-hover_value(s), kind="stable")
    named: dict[str, tuple[int, ...]] = {"axis": axis_order(s)}
    for m in range(s.n_gds, 0, -1):
        order = shortest_order(s, np.sort(strongest[:m]))
        if order not in named.values():
            named[f"shortest-{m}"] = order
    return named


def jammer_chase_track(scenario: Scenario) -> np.ndarray | None:
    """J's ``[N, 3]`` pursuit of E's estimate: each slot J flies towards E's estimated position (or, with a pull
    below 1, towards the point that share of the way from its foot on J's start-end segment) at the speed ``v``
    (the end kept reachable at ``v``, :func:`~uav_secure_env.actions.project_horizontal_xy`), at E's altitude less
    D_min and :data:`CHASE_CLEARANCE_M` (within the altitude band and V_z, the end altitude kept reachable,
    :func:`~uav_secure_env.actions.project_vertical`), with ``v`` the fastest of :data:`CHASE_SPEEDS` times V_xy
    whose horizontal and vertical budgets (p01d, p01e) hold, for the first pull of :data:`ROUTE_PULLS` that has one;
    None where none does. BCD's jammer does the same (it shadows E's estimate from just outside D_min, then leaves
    for its end point), which jams E hardest at the least interference at P."""
    s = scenario
    n, dt = s.n_slots, s.slot_s
    e = s.e_track
    start, end = s.endpoints("j")
    hor_budget, ver_budget = s.budgets("j")
    z_step = s.v_z_max_mps * dt
    z_target = np.clip(e[:, 2] - s.d_min_m - CHASE_CLEARANCE_M, s.h_min_m, s.h_max_m)
    z = np.empty(n)
    z[0] = start[2]
    for i in range(1, n):
        z[i] = project_vertical(z[i - 1] + np.clip(z_target[i] - z[i - 1], -z_step, z_step), end[2], z_step,
                                n - 1 - i, s.h_min_m, s.h_max_m)
    ver = physics.propulsion_power_vertical(np.diff(z) / dt, weight=s.weight("j")).mean()
    if ver > ver_budget * (1 - 1e-6):
        return None
    for pull, share in itertools.product(ROUTE_PULLS, CHASE_SPEEDS):
        goal = toward_chord(e[:, :2], start[:2], end[:2], pull)
        step = share * s.v_xy_max_mps * dt
        xy = np.empty((n, 2))
        xy[0] = start[:2]
        for i in range(1, n):
            d = goal[i] - xy[i - 1]
            p = xy[i - 1] + d * min(1.0, step / max(math.hypot(d[0], d[1]), 1e-12))
            xy[i] = project_horizontal_xy(xy[i - 1, 0], xy[i - 1, 1], p[0], p[1], end[0], end[1], step, n - 1 - i)
        speed = np.hypot(*np.diff(xy, axis=0).T) / dt
        if physics.propulsion_power_horizontal(speed, **s.rotor("j")).mean() <= hor_budget * (1 - 1e-6):
            return np.column_stack([xy, z])
    return None


def searched_tour_plan(scenario: Scenario) -> Plan:
    """The best climbing, fair tour over :func:`tour_orders` and :data:`ROUTE_PULLS`, J chasing E where it can, its
    powers water-filled (see the module docstring)."""
    chase = jammer_chase_track(scenario)
    return fill_powers(scenario, best_tour(scenario, cruise_track(scenario, "j") if chase is None else chase))


def best_tour(scenario: Scenario, j: np.ndarray) -> Plan:
    """The best-ranked of the fair tour's own plan and the climbing, fair plans of U's candidate tracks (the cruise
    and :func:`tour_orders`' tours, each at the first of :data:`ROUTE_PULLS` that fits) with J on ``j``: the search
    before its powers are filled."""
    s = scenario
    tracks = [cruise_track(s, "u")]
    for order in tour_orders(s).values():
        u = next((t for t in (tour_track(s, order, pull) for pull in ROUTE_PULLS) if t is not None), None)
        if u is not None:
            tracks.append(u)
    plans = [tour_plan(s, climb=True, fair=True)]  # the fair tour itself: the search never ranks below it
    plans += [climbing_plan(s, u, j, fair=True, jammer_share=SEARCH_JAMMER_SHARE) for u in tracks]
    return min(plans, key=lambda plan: rank(score_plan(s, plan)))
