"""Feasible starting plans for Algorithm 1 and its benchmark schemes."""

from __future__ import annotations

import itertools

import numpy as np

from uav_secure_env import Plan, physics
from uav_secure_env.policies import it_safe_powers, nearest_gd_schedule
from uav_secure_env.scenario import Scenario, constant_speed_track

__all__ = ["initial_plan", "tour_track", "tour_order", "cruise_track", "check_start", "hover_value", "SCHEMES",
           "STARTS"]

#: The paper's proposed scheme and its three benchmarks (Numerical Results).
SCHEMES = ("proposed", "fuoj", "ujnp", "uj2d")
#: Named starting trajectories for U (:func:`tour_order`): straight from start to end, the loitering GD
#: tour in the GDs' order along the start-end axis, in the order of the shortest route, and the
#: shortest tour of every GD but the weakest one or two (:func:`hover_value`), which U serves in passing.
#: ``"tour:2-0-1"`` names any other order, of all GDs or some (indices from 0).
STARTS = ("straight", "tour", "tour-shortest", "tour-skip-weakest", "tour-skip-2-weakest")
#: Beyond this many GDs the shortest route is the nearest-neighbour one instead of the exact one.
EXACT_ROUTE_MAX_GDS = 7


def check_start(start: str, n_gds: int | None = None) -> None:
    """Raise ValueError unless ``start`` names a start (:data:`STARTS` or ``"tour:<order>"``); with
    ``n_gds``, the order must be a permutation of ``0..n_gds-1``."""
    if start in STARTS:
        return
    order = start.removeprefix("tour:").split("-") if start.startswith("tour:") else None
    if not order or not all(i.isdigit() for i in order) or len(set(order)) != len(order):
        raise ValueError(f"start: must be one of {list(STARTS)} or 'tour:<GD order>' such as 'tour:1-0-2', "
                         f"got {start!r}")
    if n_gds is not None and max(int(i) for i in order) >= n_gds:
        raise ValueError(f"start {start!r}: GD indices must be in 0..{n_gds - 1}")


def _route_length(scenario: Scenario, order) -> float:
    start, end = scenario.endpoints("u")
    points = np.vstack([start[:2], scenario.gd_xy[list(order)], end[:2]])
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def hover_value(scenario: Scenario) -> np.ndarray:
    """Each GD's ``[K]`` secrecy SE (bps/Hz) averaged over the mission with U hovering above it at
    H_min, J silent and the GD at P_K^ave or less where the IT constraint needs it: how much time
    spent at the GD is worth. A GD next to P (its power capped by IT) or under E's track is weak."""
    s = scenario
    n, k = s.n_slots, s.n_gds
    u = np.zeros((k, n, 3))
    u[..., :2], u[..., 2] = s.gd_xy[:, None, :], s.h_min_m
    p_gd = np.minimum(s.p_gd_avg_w, s.gamma_w * (1 - 1e-6) / s.gd_pu_mean_gain)[:, None] * np.ones((k, n))
    schedule = np.repeat(np.arange(k)[:, None], n, axis=1)
    out = physics.slot_outcome(s, u, u, np.broadcast_to(s.e_track, (k, n, 3)), p_gd, np.zeros((k, n)), schedule)
    return out.sse.mean(axis=1)


def _shortest_order(scenario: Scenario, gds) -> tuple[int, ...]:
    """The order of ``gds`` on the shortest route start -> those GDs -> end (exact up to
    :data:`EXACT_ROUTE_MAX_GDS` GDs, nearest neighbour beyond)."""
    gds = list(gds)
    if len(gds) <= EXACT_ROUTE_MAX_GDS:
        return tuple(min(itertools.permutations(gds), key=lambda o: _route_length(scenario, o)))
    order, here, left = [], scenario.endpoints("u")[0][:2], set(gds)
    while left:
        order.append(min(left, key=lambda i: np.linalg.norm(scenario.gd_xy[i] - here)))
        here = scenario.gd_xy[order[-1]]
        left.remove(order[-1])
    return tuple(order)


def tour_order(scenario: Scenario, start: str = "tour") -> tuple[int, ...]:
    """The GD visiting order of a tour start: ``"tour"`` sorts the GDs along the start-end axis,
    ``"tour-shortest"`` takes the shortest route start -> every GD -> end, ``"tour-skip-weakest"``
    (``"tour-skip-2-weakest"``) the shortest route through every GD but the one (two) of least
    :func:`hover_value`, keeping at least one GD, ``"tour:i-j-..."`` the order given."""
    s = scenario
    check_start(start, s.n_gds)
    begin, end = s.endpoints("u")
    if start == "tour":
        axis = end[:2] - begin[:2]
        return tuple(int(i) for i in np.argsort((s.gd_xy - begin[:2]) @ (axis / max(np.linalg.norm(axis), 1e-12))))
    if start == "tour-shortest":
        return _shortest_order(s, range(s.n_gds))
    if start in ("tour-skip-weakest", "tour-skip-2-weakest"):
        skip = min(1 if start == "tour-skip-weakest" else 2, s.n_gds - 1)
        kept = np.sort(np.argsort(hover_value(s))[skip:])
        return _shortest_order(s, [int(i) for i in kept])
    return tuple(int(i) for i in start.removeprefix("tour:").split("-"))


def tour_track(scenario: Scenario, order: tuple[int, ...] | None = None) -> np.ndarray | None:
    """U's ``[N, 3]`` GD tour with loitering: start -> every GD -> end, at a budget-feasible speed.

    GDs are visited in ``order`` (default: their order along the start-end direction). At each GD, U loiters by
    shuttling across it at the minimum-power speed (about 10.2 m/s for the default rotor, 126 W,
    against 168.5 W to hover), and flies the legs between GDs at constant speed. The number of
    loitering intervals is the largest that keeps the tour within V_xy and U's horizontal budget
    (p01d); the altitude goes linearly from start to end. Returns None if not even a plain tour fits.
    """
    s = scenario
    start, end = s.endpoints("u")
    n_int = s.n_slots - 1
    gds = s.gd_xy[list(tour_order(s) if order is None else order)]
    rotor = s.rotor("u")
    v = np.linspace(0.0, s.v_xy_max_mps, 2001)
    v_loiter = float(v[np.argmin(physics.propulsion_power_horizontal(v, **rotor))])
    half = 0.5 * v_loiter * s.slot_s
    z = constant_speed_track(start, end, s.n_slots)[:, 2]
    for loiter_total in range(n_int - len(gds) - 1, -1, -1):
        per_gd = np.full(len(gds), loiter_total // len(gds))
        per_gd[: loiter_total % len(gds)] += 1
        points = [start[:2]]
        legs = []  # (from, to) of the travel legs, in order, with the loiter points between them
        loiter_paths = []
        for k, w in enumerate(gds):
            nxt = gds[k + 1] if k + 1 < len(gds) else end[:2]
            prev = points[-1]
            heading = (nxt - prev) / max(np.linalg.norm(nxt - prev), 1e-12)
            a_pt, b_pt = w - half * heading, w + half * heading
            shuttle = [a_pt if i % 2 == 0 else b_pt for i in range(per_gd[k] + 1)]
            legs.append((prev, shuttle[0]))
            loiter_paths.append(shuttle)
            points.append(shuttle[-1])
        legs.append((points[-1], end[:2]))
        lengths = np.array([np.linalg.norm(b - a) for a, b in legs])
        travel = n_int - loiter_total
        if travel < len(legs):
            continue
        slots = np.maximum(1, np.floor(lengths / lengths.sum() * travel)).astype(int)
        while slots.sum() < travel:  # give the spare intervals to the fastest legs
            slots[np.argmax(lengths / slots)] += 1
        while slots.sum() > travel:
            slots[np.argmin(np.where(slots > 1, lengths / slots, np.inf))] -= 1
        track = [start[:2]]
        for leg, ((a, b), m) in enumerate(zip(legs, slots)):
            for i in range(1, m + 1):
                track.append(a + (b - a) * i / m)
            if leg < len(loiter_paths):
                track.extend(loiter_paths[leg][1:])
        xy = np.array(track)
        if len(xy) != s.n_slots:
            continue
        xy[-1] = end[:2]
        speed = np.hypot(*np.diff(xy, axis=0).T) / s.slot_s
        power = physics.propulsion_power_horizontal(speed, **rotor).mean()
        if speed.max() <= s.v_xy_max_mps * (1 - 1e-9) and power <= s.u_hor_budget_w * (1 - 1e-6):
            return np.column_stack([xy, z])
    return None


def cruise_track(scenario: Scenario, uav: str) -> np.ndarray:
    """``uav``'s ``[N, 3]`` straight flight from start to end that its horizontal budget allows.

    At constant speed when that costs no more than the budget. When the mission is so long that
    the constant speed falls below the minimum-power speed v* (about 10.2 m/s by default) and its
    cost exceeds the budget, the UAV first shuttles back and forth along its course at v* and then
    flies the rest at just over v*, the cheapest way to spend the spare time.
    """
    s = scenario
    start, end = s.endpoints(uav)
    n_int = s.n_slots - 1
    straight = constant_speed_track(start, end, s.n_slots)
    rotor = s.rotor(uav)
    dist = float(np.linalg.norm(end[:2] - start[:2]))
    budget = s.budgets(uav)[0]
    if physics.propulsion_power_horizontal(dist / (n_int * s.slot_s), **rotor) <= budget * (1 - 1e-6):
        return straight
    v = np.linspace(0.0, s.v_xy_max_mps, 2001)
    v_star = float(v[np.argmin(physics.propulsion_power_horizontal(v, **rotor))])
    step = v_star * s.slot_s
    heading = (end[:2] - start[:2]) / max(dist, 1e-12)
    travel = int(np.clip(np.floor(dist / step), 1, n_int))
    shuttle = n_int - travel
    xy = [start[:2] + heading * step * (i % 2) for i in range(shuttle + 1)]
    a = xy[-1]
    xy += [a + (end[:2] - a) * i / travel for i in range(1, travel + 1)]
    out = np.column_stack([np.array(xy), straight[:, 2]])
    out[-1] = end
    return out


def _at_fixed_altitude(scenario: Scenario, track: np.ndarray, uav: str, floor: float) -> np.ndarray:
    """``track`` flown at altitude ``floor``, leaving the start and reaching the end altitude at V_z."""
    s = scenario
    start, end = s.endpoints(uav)
    n = s.n_slots
    step = s.v_z_max_mps * s.slot_s
    t = np.arange(n)
    from_start = np.clip(floor, start[2] - step * t, start[2] + step * t)
    to_end = np.clip(floor, end[2] - step * (n - 1 - t), end[2] + step * (n - 1 - t))
    out = track.copy()
    out[:, 2] = np.where(t <= n // 2, from_start, to_end)
    return out


def initial_plan(scenario: Scenario, scheme: str = "proposed", start: str = "straight") -> Plan:
    """A documented starting plan of Algorithm 1 for ``scheme`` (feasible but for R_min, which phase 1
    repairs, see :mod:`solvers.phase1`).

    * U flies straight from start to end (:func:`cruise_track`: at constant speed unless the
      mission is so long that shuttling at the minimum-power speed is needed; ``start="straight"``, the default)
      or :func:`tour_track` in the order of ``start`` (:func:`tour_order`; straight if the tour does not
      fit U's budget). J flies :func:`cruise_track` too. FUOJ always flies the tour in the axis order:
      its U route is fixed for good, and a straight line that passes 50-60 m from every GD would make it
      a straw man.
    * Each slot schedules the GD nearest to U.
    * GD and J powers are their averages P_K^ave and P_J^ave, each reduced only where the IT
      constraint needs it (:func:`~uav_secure_env.policies.it_safe_powers`). UJNP keeps these fixed
      powers throughout; this is its one departure from "the average values", which the default
      scenario forces: D1 alone at P_K^ave interferes ``0.05 W * 1e-9 = 5e-11 W > Gamma``.
    * UJ2D holds the altitudes fixed: U at H_min and J just over D_min above it (H_min + 1.01 D_min,
      45 m by default); each leaves its start and reaches its end altitude at V_z. (The paper flies
      "all UAVs at the minimum altitude"; both at H_min, U and J would violate D_min at their shared
      start and end points.)

    The caller checks the plan with ``score_plan`` before iterating.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"scheme: must be one of {list(SCHEMES)}, got {scheme!r}")
    s = scenario
    check_start(start, s.n_gds)
    if scheme == "fuoj":
        u = tour_track(s)
    else:
        u = None if start == "straight" else tour_track(s, tour_order(s, start))
    if u is None:
        u = cruise_track(s, "u")
    j = cruise_track(s, "j")
    if scheme == "uj2d":
        u = _at_fixed_altitude(s, u, "u", s.h_min_m)
        j = _at_fixed_altitude(s, j, "j", min(s.h_min_m + 1.01 * s.d_min_m, s.h_max_m))
    schedule = nearest_gd_schedule(s, u)
    p_gd, p_j = it_safe_powers(s, j, schedule, min(s.p_gd_avg_w, s.p_gd_max_w), min(s.p_j_avg_w, s.p_j_max_w))
    return Plan(u=u, j=j, p_gd=p_gd, p_j=p_j, schedule=schedule)
