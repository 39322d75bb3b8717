"""The searched tour (issue #24): the best of a few loitering GD tours, J chasing E, water-filled powers; a baseline
and residual base built in a tenth of a second without a solver.

The climbing, fair tour (:func:`~uav_secure_env.policies.tour_plan`) visits every GD in their order along U's
start-end axis. Over the wide distribution that order zigzags, and where many GDs share a short mission the tour
does not fit U's budget at all, so U falls back to the straight cruise (R_min then breaks on the GDs it passes far
from). BCD's tracks with the heuristic's own schedule and powers reach 97.6 % of BCD on ``val-wide`` against the
fair tour's 83.6 % (``benchmarks/session16/headroom.py``): the tracks are most of what the tour loses. This module
searches over U's, flies J after E, and then spends the powers where they buy most:

* **orders** (:func:`tour_orders`): the axis order, and the shortest route (:func:`shortest_order`) through the m
  GDs of most :func:`hover_value`, for m = K down to 1 (the others are served where U passes nearest);
* **passing** (:func:`u_tracks`): the axis order's tours that loiter at the m GDs of most hover value only, for m =
  K - 1 down to 1, the others' waypoints pulled to (or a quarter of the way from) the start-end segment
  (:data:`PASSING_PULLS`, ``tour_track(passing=...)``). In a short mission BCD spends its slots at the GDs worth
  most and serves a GD next to P (its power capped by IT) from afar; an even split of the loiters cannot;
* **pulls** (:data:`ROUTE_PULLS`): a tour that does not fit U's budget or V_xy is tried again with its waypoints
  pulled towards the start-end segment (:func:`~uav_secure_env.policies.tour_track`'s ``pull``); U's straight
  cruise (:func:`~uav_secure_env.policies.cruise_track`) is a candidate too;
* **J** pursues E's estimate where its budgets allow (:func:`jammer_chase_tracks`, as BCD's jammer does): towards
  where E will be a few slots on (:data:`CHASE_LEADS`), at the fastest of :func:`chase_speeds` that fits, else J
  cruises;
* each of U's tracks gets the climbing tour's altitudes, nearest-GD schedule, R_min repair and IT-safe average powers
  (:func:`~uav_secure_env.policies.climbing_plan`, ``fair=True``, J's share of Gamma :data:`SEARCH_JAMMER_SHARE`)
  with J on the first lead's pursuit, and the plans are ranked by the paper's metric
  (:func:`~uav_secure_env.plan.score_plan`): feasible before infeasible, then by ASSE; among infeasible ones, the
  least summed relative excess (the first candidate wins a tie). The fair tour's own plan is the first candidate, so
  the search never ranks below it. The best of U's tracks is then tried with J on the other leads' pursuits and on
  its cruise (:func:`ranked_tours`);
* the best plan's powers are then water-filled on its tracks and schedule, and on the SE schedule
  (:func:`~uav_secure_env.policies.rate_schedule`: each slot the GD of most secrecy SE, then the R_min repair)
  (:func:`~uav_secure_env.power_fill.fill_powers`, each step kept only where the plan ranks better); the better of
  the two is the plan.

``evaluate.py tour-search`` plays it; ``EnvConfig(residual_to="tour-search")`` corrects it. The same search compiled
with JAX (:mod:`uav_secure_env.compiled_search`: every candidate an array program under one ``jit``, the same plan to
float rounding) is the :func:`set_search_backend` ``"jax"`` (``evaluate.py --search-backend jax``): a few
milliseconds a scenario once compiled for its K and N, for a residual policy's decisions. Its figures against BCD
on ``test-wide``, ``test``, the paper's layout and the paper's sweeps are in ``benchmarks/RESULTS.md`` ("The
searched tour"; ``benchmarks/session17/search_ablation.py`` gives each step's share).
"""

from __future__ import annotations

import importlib.util
import itertools
from functools import lru_cache

import numpy as np

from . import physics
from .actions import project_horizontal_xy, project_vertical
from .plan import Plan, score_plan
from .power_fill import fill_powers, rank
from .policies import (IT_MARGIN, _grid_least_power_speed, axis_order, climbing_plan, cruise_track, plan_with_schedule,
                       rate_schedule, toward_chord, tour_plan, tour_track)
from .scenario import Scenario

__all__ = ["hover_value", "strongest_gds", "shortest_order", "tour_orders", "route_orders", "passing_tours",
           "jammer_chase_tracks", "chase_speeds", "u_tracks", "ranked_tours", "searched_tour_plan", "ROUTE_PULLS",
           "PASSING_PULLS", "CHASE_LEADS", "CHASE_SPEEDS", "CHASE_SPANS", "CHASE_CLEARANCE_M", "SEARCH_JAMMER_SHARE",
           "FILL_CANDIDATES", "EXACT_ROUTE_MAX_GDS", "SEARCH_BACKENDS", "set_search_backend",
           "search_backend", "backend_plan", "prepare_backend"]

#: Waypoint pulls tried in turn when a tour does not fit U's budget or V_xy (1 = over the GDs).
ROUTE_PULLS = (1.0, 0.75, 0.5, 0.25)
#: Waypoint pulls of the GDs served in passing (:func:`u_tracks`), as shares of the tour's pull: 0 puts the waypoint
#: on the start-end segment, at the GD's foot. Chosen on ``val-wide`` among (0,), (0.25,), (0.5,) and (0, 0.25) (95.26,
#: 95.32, 95.27, 95.45 % of BCD).
PASSING_PULLS = (0.0, 0.25)
#: J's pursuit leads in slots (:func:`jammer_chase_tracks`): J heads for where E's estimate will be this many slots
#: on. J's least-power speed is below E's on Table III (10.2 against 15 m/s), so J cannot shadow E for long; heading
#: for E's path ahead of it, J lets E pass over it and stays in reach longer. The first lead's J is the one U's tracks
#: are ranked with. Chosen on ``val-wide`` (lead 4 alone 94.52 %, 0: 94.42, 8: 93.78, the three 94.78 %).
CHASE_LEADS = (4, 0, 8)
#: J's pursuit speeds as shares of V_xy (:func:`chase_speeds`).
CHASE_SPEEDS = (1.0, 0.85, 0.7, 0.55, 0.4)
#: J's pursuit speeds as shares of the span from its least-power speed to V_xy (:func:`chase_speeds`).
CHASE_SPANS = (0.8, 0.6, 0.45, 0.3, 0.2, 0.15, 0.1, 0.05, 0.0)
#: J shadows E's estimate this far beyond D_min below it (m).
CHASE_CLEARANCE_M = 1.0
#: The share of Gamma J's interference at P may take in the candidates' IT-safe average powers (the fair tour's
#: 0.5 leaves a GD next to P too little at low Gamma; J's water-filling then takes what the GDs leave). Chosen on
#: ``val-wide`` among 0.5, 0.2 and 0.05 (94.20, 94.26, 94.21 % of BCD, all feasible).
SEARCH_JAMMER_SHARE = 0.2
#: The best-ranked candidates whose powers are filled (each also with :func:`~uav_secure_env.policies.rate_schedule`'s
#: schedule). The ranking is on the average powers; filling the runner-up too (2) gave the same on ``val-wide`` (95.45 %).
FILL_CANDIDATES = 1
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
def _routes(m: int) -> tuple[np.ndarray, np.ndarray]:
    """``[m!, m]``: every permutation of ``range(m)``, in ``itertools.permutations``' order; and ``[m!, m + 1]``
    each one's legs as flat indices into the ``[m + 2, m + 2]`` table of distances between the stops (0 the start,
    1..m the GDs, m + 1 the end)."""
    perms = np.array(list(itertools.permutations(range(m))), dtype=np.int64).reshape(-1, m)
    path = np.concatenate([np.zeros((len(perms), 1), dtype=np.int64), perms + 1,
                           np.full((len(perms), 1), m + 1, dtype=np.int64)], axis=1)
    return perms, path[:, :-1] * (m + 2) + path[:, 1:]


def shortest_order(scenario: Scenario, gds) -> tuple[int, ...]:
    """The order of ``gds`` on the shortest route U's start -> those GDs -> U's end (exact, the first shortest in
    ``itertools.permutations``' order, up to :data:`EXACT_ROUTE_MAX_GDS` GDs; nearest neighbour beyond)."""
    s = scenario
    gds = np.asarray(list(gds), dtype=np.int64)
    start, end = (p[:2] for p in s.endpoints("u"))
    if len(gds) <= EXACT_ROUTE_MAX_GDS:
        perms, legs = _routes(len(gds))
        # each route's legs looked up in the table of the stops' distances (start, the GDs, end): the same floats
        # as measuring every route's legs, in a fraction of the time for 7 GDs' 5,040 routes
        stops = np.vstack([start, s.gd_xy[gds], end])
        table = np.sqrt(((stops[None, :, :] - stops[:, None, :]) ** 2).sum(axis=2))
        lengths = table.ravel()[legs].sum(axis=1)
        return tuple(int(i) for i in gds[perms[int(np.argmin(lengths))]])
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
    named: dict[str, tuple[int, ...]] = {"axis": axis_order(s)}
    for m, order, repeated in route_orders(s, strongest_gds(s)):
        if not repeated:
            named[f"shortest-{m}"] = order
    return named


def strongest_gds(scenario: Scenario) -> np.ndarray:
    """``[K]`` the GDs by :func:`hover_value`, most first (a stable sort: the first of equals first)."""
    return np.argsort(-hover_value(scenario), kind="stable")


def route_orders(scenario: Scenario, strongest: np.ndarray) -> list[tuple[int, tuple[int, ...], bool]]:
    """``(m, order, repeated)`` for m = K..1: the shortest route through the m GDs first in ``strongest``
    (:func:`strongest_gds`), and whether the axis order or a larger m gave that order already (:func:`tour_orders`
    names each order once; the compiled search keeps every m, masked)."""
    s = scenario
    seen, out = [axis_order(s)], []
    for m in range(s.n_gds, 0, -1):
        order = shortest_order(s, np.sort(strongest[:m]))
        out.append((m, order, order in seen))
        seen.append(order)
    return out


def passing_tours(scenario: Scenario, strongest: np.ndarray) -> list[tuple[tuple[int, ...], float]]:
    """:func:`u_tracks`' tours of the axis order that serve GDs in passing, in its order: ``(the GDs served in passing,
    their share of the pull)``, those after the m first in ``strongest`` for m = K - 1..1, for each of
    :data:`PASSING_PULLS`."""
    return [(tuple(int(g) for g in strongest[m:]), share) for share in PASSING_PULLS
            for m in range(scenario.n_gds - 1, 0, -1)]


def jammer_chase_tracks(scenario: Scenario) -> list[np.ndarray]:
    """J's ``[N, 3]`` pursuits of E's estimate, one per lead of :data:`CHASE_LEADS` that has one (in that order;
    empty where none does): each slot J flies towards where E's estimate will be ``lead`` slots on (or, with a pull
    below 1, towards the point that share of the way from its foot on J's start-end segment) at the speed ``v`` (the
    end kept reachable at ``v``, :func:`~uav_secure_env.actions.project_horizontal_xy`), at E's altitude less D_min
    and :data:`CHASE_CLEARANCE_M` (within the altitude band and V_z, the end altitude kept reachable,
    :func:`~uav_secure_env.actions.project_vertical`); for each lead the first pull of :data:`ROUTE_PULLS` and, for
    it, the fastest speed of :func:`chase_speeds` whose horizontal and vertical budgets (p01d, p01e) hold. BCD's
    jammer does the same: it shadows E's estimate from just outside D_min, then leaves for its end point, which jams
    E hardest at the least interference at P. Every (lead, pull, speed) pursuit is flown at once, as arrays."""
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
        return []
    lead, pull, speed = (np.array(c) for c in zip(*itertools.product(CHASE_LEADS, ROUTE_PULLS, chase_speeds(s))))
    ahead = np.minimum(np.arange(n)[None, :] + lead[:, None], n - 1)  # [B, N]: the slot of E's estimate J heads for
    goal = toward_chord(e[ahead, :2], start[:2], end[:2], pull[:, None])
    step = speed * dt
    xy = np.empty((len(lead), n, 2))
    xy[:, 0] = start[:2]
    for i in range(1, n):
        d = goal[:, i] - xy[:, i - 1]
        p = xy[:, i - 1] + d * np.minimum(1.0, step / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12))[:, None]
        xy[:, i, 0], xy[:, i, 1] = project_horizontal_xy(xy[:, i - 1, 0], xy[:, i - 1, 1], p[:, 0], p[:, 1], end[0],
                                                         end[1], step, np.full(len(lead), n - 1 - i))
    speeds = np.hypot(*np.moveaxis(np.diff(xy, axis=1), 2, 0)) / dt
    fits = physics.propulsion_power_horizontal(speeds, **s.rotor("j")).mean(axis=1) <= hor_budget * (1 - 1e-6)
    return [np.column_stack([xy[hits[0]], z]) for a in CHASE_LEADS
            if (hits := np.flatnonzero(fits & (lead == a))).size]


def chase_speeds(scenario: Scenario) -> list[float]:
    """J's pursuit speeds (m/s), fastest first: :data:`CHASE_SPEEDS` times V_xy and J's least-power speed v* plus
    :data:`CHASE_SPANS` times ``V_xy - v*`` (a slow pursuit that J's budget allows where V_xy's shares do not)."""
    s = scenario
    v_least = _grid_least_power_speed(s, "j")
    shares = {share * s.v_xy_max_mps for share in CHASE_SPEEDS}
    return sorted(shares | {v_least + span * (s.v_xy_max_mps - v_least) for span in CHASE_SPANS}, reverse=True)


def u_tracks(scenario: Scenario, passing: bool = True) -> list[np.ndarray]:
    """U's candidate tracks: the cruise; each of :func:`tour_orders`' tours at the first of :data:`ROUTE_PULLS` that
    fits; with ``passing``, the axis order's tours that loiter at the m GDs of most :func:`hover_value` only, for m
    = K - 1 down to 1, the others served in passing at each of :data:`PASSING_PULLS` (``tour_track(passing=...)``)."""
    s = scenario
    tours = [dict(order=order) for order in tour_orders(s).values()]
    if passing:
        tours += [dict(order=axis_order(s), passing=gone, passing_pull=share)
                  for gone, share in passing_tours(s, strongest_gds(s))]
    tracks = [cruise_track(s, "u")]
    for tour in tours:
        u = next((t for t in (tour_track(s, pull=pull, **tour) for pull in ROUTE_PULLS) if t is not None), None)
        if u is not None:
            tracks.append(u)
    return tracks


def ranked_tours(scenario: Scenario, jammers: list[np.ndarray], passing: bool = True) -> list[Plan]:
    """The search's candidate plans before their powers are filled, best first by :func:`~uav_secure_env.power_fill.
    rank`: the fair tour's own plan (so the search never ranks below it) and the climbing, fair plans of
    :func:`u_tracks` with J on ``jammers[0]``; then the best of U's tracks with J on each of the other ``jammers``."""
    s = scenario

    def plan(u: np.ndarray, j: np.ndarray) -> Plan:
        return climbing_plan(s, u, j, fair=True, jammer_share=SEARCH_JAMMER_SHARE)

    candidates = [(tour_plan(s, climb=True, fair=True), None)]
    candidates += [(plan(u, jammers[0]), u) for u in u_tracks(s, passing)]
    keyed = sorted(((rank(score_plan(s, p)), i, p, u) for i, (p, u) in enumerate(candidates)), key=lambda c: c[:2])
    best_u = keyed[0][3]
    if best_u is not None:
        keyed += [(rank(score_plan(s, p)), len(keyed) + i, p, best_u)
                  for i, p in enumerate(plan(best_u, j) for j in jammers[1:])]
        keyed.sort(key=lambda c: c[:2])
    return [p for _, _, p, _ in keyed]


def searched_tour_plan(scenario: Scenario, chase: bool = True, passing: bool = True, fill: bool = True) -> Plan:
    """The searched tour (see the module docstring). The steps can be switched off, for the ablation
    (``benchmarks/session17/search_ablation.py``): ``chase`` (J cruises), ``passing`` (no tours that pass the weak
    GDs by), ``fill`` (the best candidate's average powers, unfilled)."""
    s = scenario
    jammers = (jammer_chase_tracks(s) if chase else []) + [cruise_track(s, "j")]
    ranked = ranked_tours(s, jammers, passing)
    if not fill:
        return ranked[0]
    pool = ranked[:FILL_CANDIDATES]
    pool += [plan_with_schedule(s, p, rate_schedule(s, p.u, p.j, SEARCH_JAMMER_SHARE), SEARCH_JAMMER_SHARE)
             for p in pool]
    return min((fill_powers(s, p) for p in pool), key=lambda p: rank(score_plan(s, p)))


#: The searched tour's implementations: ``"numpy"`` (:func:`searched_tour_plan`, no compilation) and ``"jax"``
#: (:func:`uav_secure_env.compiled_search.compiled_searched_tour_plan`: the same plan to float rounding, compiled
#: once per K and N in a process, then a few milliseconds a scenario; needs the ``jax`` extra).
SEARCH_BACKENDS = ("numpy", "jax")
_backend = ["numpy"]


def set_search_backend(name: str) -> None:
    """Build the ``tour-search`` plans of this process (the baseline, and the base of
    ``EnvConfig(residual_to="tour-search")``) with the implementation ``name`` of :data:`SEARCH_BACKENDS`
    (``evaluate.py``'s ``--search-backend``). An unknown name, or ``"jax"`` without JAX installed, is a ValueError."""
    if name not in SEARCH_BACKENDS:
        raise ValueError(f"search backend: must be one of {list(SEARCH_BACKENDS)}, got {name!r}")
    if name == "jax" and importlib.util.find_spec("jax") is None:
        raise ValueError("search backend 'jax': JAX is not installed (pip install -e \".[jax]\")")
    _backend[0] = name


def search_backend() -> str:
    """The implementation :func:`set_search_backend` chose (``"numpy"`` unless set)."""
    return _backend[0]


def backend_plan(scenario: Scenario) -> Plan:
    """The searched tour's plan from the :func:`search_backend` of this process."""
    if search_backend() == "jax":
        from .compiled_search import compiled_searched_tour_plan

        return compiled_searched_tour_plan(scenario)
    return searched_tour_plan(scenario)


def prepare_backend(scenario: Scenario) -> None:
    """The one-off set-up of :func:`backend_plan` for ``scenario``'s K and N, done before its plan is timed: the
    compiled search's compilation (``compiled_search.prepare``), nothing for numpy."""
    if search_backend() == "jax":
        from .compiled_search import prepare

        prepare(scenario)
