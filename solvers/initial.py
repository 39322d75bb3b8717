"""Feasible starting plans for Algorithm 1 and its benchmark schemes."""

from __future__ import annotations

import numpy as np

from uav_secure_env import Plan
from uav_secure_env.policies import axis_order, cruise_track, plan_on_tracks, tour_track
from uav_secure_env.scenario import Scenario
from uav_secure_env.tour_search import hover_value, shortest_order

__all__ = ["initial_plan", "tour_track", "tour_order", "cruise_track", "check_start", "hover_value", "SCHEMES",
           "STARTS"]

#: The paper's proposed scheme and its three benchmarks (Numerical Results).
SCHEMES = ("proposed", "fuoj", "ujnp", "uj2d")
#: Named starting trajectories for U (:func:`tour_order`): straight from start to end, the loitering GD
#: tour in the GDs' order along the start-end axis, in the order of the shortest route, and the
#: shortest tour of every GD but the weakest one or two (:func:`hover_value`), which U serves in passing.
#: ``"tour:2-0-1"`` names any other order, of all GDs or some (indices from 0).
STARTS = ("straight", "tour", "tour-shortest", "tour-skip-weakest", "tour-skip-2-weakest")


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


def tour_order(scenario: Scenario, start: str = "tour") -> tuple[int, ...]:
    """The GD visiting order of a tour start: ``"tour"`` sorts the GDs along the start-end axis,
    ``"tour-shortest"`` takes the shortest route start -> every GD -> end, ``"tour-skip-weakest"``
    (``"tour-skip-2-weakest"``) the shortest route through every GD but the one (two) of least
    :func:`hover_value`, keeping at least one GD, ``"tour:i-j-..."`` the order given."""
    s = scenario
    check_start(start, s.n_gds)
    begin, end = s.endpoints("u")
    if start == "tour":
        return axis_order(s)
    if start == "tour-shortest":
        return shortest_order(s, range(s.n_gds))
    if start in ("tour-skip-weakest", "tour-skip-2-weakest"):
        skip = min(1 if start == "tour-skip-weakest" else 2, s.n_gds - 1)
        kept = np.sort(np.argsort(hover_value(s))[skip:])
        return shortest_order(s, [int(i) for i in kept])
    return tuple(int(i) for i in start.removeprefix("tour:").split("-"))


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
    return plan_on_tracks(s, u, j)
