"""Policies that play a plan in the environment, and the straight-line heuristic plan."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from . import actions, physics
from .config import GD_ORDERS
from .config import gd_order as order_of_gds
from .plan import Plan
from .scenario import Rotor, Scenario, constant_speed_track
from .xp import namespace, scalar

__all__ = ["PlanPolicy", "straight_line_plan", "tour_plan", "climb_altitudes", "tour_track", "cruise_track",
           "axis_order", "toward_chord", "plan_on_tracks", "climbing_plan", "nearest_gd_schedule", "rate_schedule",
           "plan_with_schedule", "it_safe_powers", "rmin_schedule", "RMIN_MARGIN", "IT_MARGIN"]


class PlanPolicy:
    """Replays a :class:`Plan` in ``DualUAVSecure-v0`` with SB3's ``predict`` interface.

    The slot is read from the observation's ``time_left`` entry, so the policy is stateless and
    works with any rollout loop (SB3's ``evaluate_policy`` included). Its actions are the exact
    inverse of the environment's action mapping (:func:`~uav_secure_env.actions.encode_action`),
    returned in float64 so that replaying a feasible plan reproduces its positions and powers to
    floating-point rounding and the episode return equals ``score_plan(...).asse``. ``gd_order`` is
    the environment's ``config.gd_order``, which orders the action's scheduling scores.
    """

    def __init__(self, scenario: Scenario, plan: Plan, gd_order: str = "scenario"):
        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario: expected a Scenario, got {type(scenario).__name__}")
        if not isinstance(plan, Plan):
            raise ValueError(f"plan: expected a Plan, got {type(plan).__name__}")
        plan.check_against(scenario)
        if gd_order not in GD_ORDERS:
            raise ValueError(f"gd_order: must be one of {list(GD_ORDERS)}, got {gd_order!r}")
        position = {k: i for i, k in enumerate(order_of_gds(scenario.gd_xy, gd_order))}
        position[-1] = -1
        self.scenario = scenario
        self.plan = plan
        dt = scenario.slot_s
        n = scenario.n_slots
        v_u = np.vstack([np.diff(plan.u, axis=0) / dt, np.zeros((1, 3))])
        v_j = np.vstack([np.diff(plan.j, axis=0) / dt, np.zeros((1, 3))])
        self._actions = np.stack([actions.encode_action(scenario, v_u[i], v_j[i], plan.p_gd[i], plan.p_j[i],
                                                        position[int(plan.schedule[i])]) for i in range(n)])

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
    return plan_on_tracks(s, u, j)


def plan_on_tracks(scenario: Scenario, u: np.ndarray, j: np.ndarray) -> Plan:
    """The heuristic plans' powers and schedule on given tracks of U and J: each slot the GD nearest to U,
    at ``P_K^ave`` and J at ``P_J^ave``, each reduced where the IT constraint needs it (:func:`it_safe_powers`)."""
    return Plan(u=u, j=j, **_schedule_and_powers(scenario, u, j))


def _schedule_and_powers(s: Scenario, u: np.ndarray, j: np.ndarray, jammer_share: float = 0.5
                         ) -> dict[str, np.ndarray]:
    """:func:`plan_on_tracks`' ``schedule``, ``p_gd`` and ``p_j`` (a Plan's keyword arguments)."""
    schedule = nearest_gd_schedule(s, u)
    return {**_average_powers(s, j, schedule, jammer_share), "schedule": schedule}


def _average_powers(s: Scenario, j: np.ndarray, schedule: np.ndarray, jammer_share: float = 0.5
                    ) -> dict[str, np.ndarray]:
    """:func:`it_safe_powers` at the average powers P_K^ave and P_J^ave (capped by their peaks): ``p_gd``, ``p_j``."""
    return average_powers_of(j, schedule, jammer_share, p_gd_avg=s.p_gd_avg_w, p_gd_max=s.p_gd_max_w,
                             p_j_avg=s.p_j_avg_w, p_j_max=s.p_j_max_w, **_it_numbers(s))


def average_powers_of(j, schedule, jammer_share: float, *, p_gd_avg, p_gd_max, p_j_avg, p_j_max, **it_numbers
                      ) -> dict:
    """:func:`_average_powers` on the scenario's power limits and :func:`it_safe_powers_of`'s ``it_numbers``: numpy,
    or JAX for JAX arrays (the compiled search, :mod:`uav_secure_env.compiled_search.plans`)."""
    xp = namespace(p_gd_avg, p_gd_max, p_j_avg, p_j_max)
    p_gd, p_j = it_safe_powers_of(j, schedule, xp.minimum(p_gd_avg, p_gd_max), xp.minimum(p_j_avg, p_j_max),
                                  jammer_share, **it_numbers)
    return {"p_gd": p_gd, "p_j": p_j}


def plan_with_schedule(scenario: Scenario, plan: Plan, schedule: np.ndarray, jammer_share: float = 0.5) -> Plan:
    """``plan``'s tracks with ``schedule`` and the IT-safe average powers on it (:func:`it_safe_powers`, J's
    interference at P within ``jammer_share`` Gamma)."""
    return Plan(u=plan.u, j=plan.j, schedule=schedule, **_average_powers(scenario, plan.j, schedule, jammer_share))


def nearest_gd_schedule(scenario: Scenario, u: np.ndarray) -> np.ndarray:
    """``[N]`` index of the GD nearest to U horizontally in each slot (:func:`nearest_gds`)."""
    return nearest_gds(scenario.gd_xy, u)


def nearest_gds(gd_xy, u):
    """``[N]`` index of the GD of ``gd_xy`` (``[K, 2]``) nearest to ``u`` (``[N, 3]``) horizontally in each slot: numpy,
    or JAX for JAX arrays (the compiled search)."""
    xp = namespace(u, gd_xy)
    return xp.argmin(xp.hypot(u[:, None, 0] - gd_xy[None, :, 0], u[:, None, 1] - gd_xy[None, :, 1]), axis=1)


#: The heuristics keep the interference at P within (1 - this) Gamma: strictly feasible plans (:func:`it_safe_powers`).
IT_MARGIN = 1e-6


def it_safe_powers(scenario: Scenario, j: np.ndarray, schedule: np.ndarray, p_gd: float, p_j: float,
                   jammer_share: float = 0.5, margin: float = IT_MARGIN) -> tuple[np.ndarray, np.ndarray]:
    """Powers ``p_gd``, ``p_j`` per slot, each reduced only where needed to keep the IT constraint.

    J's own interference at P is kept within ``jammer_share * Gamma``; the scheduled GD then gets
    at most what is left of ``(1 - margin) Gamma`` (IT), so the plan is strictly feasible, as the
    solver's subproblems need at their expansion point. Idle slots carry no GD power.
    """
    return it_safe_powers_of(j, schedule, p_gd, p_j, jammer_share, margin, **_it_numbers(scenario))


def _it_numbers(s: Scenario) -> dict:
    """The scenario's numbers that :func:`it_safe_powers_of` reads, as its keyword arguments."""
    return dict(pu_xy=s.pu_xy, gamma_w=s.gamma_w, gd_gain=s.gd_pu_mean_gain, channel=physics.channel_constants(s))


def it_safe_powers_of(j, schedule, p_gd, p_j, jammer_share: float = 0.5, margin: float = IT_MARGIN, *, pu_xy, gamma_w,
                      gd_gain, channel: dict):
    """:func:`it_safe_powers` on P's position ``pu_xy``, Gamma, the GDs' mean gains to P ``gd_gain`` (``[K]``) and the
    channel constants (:func:`~uav_secure_env.physics.channel_constants`): numpy, or JAX for JAX arrays (the
    compiled search)."""
    xp = namespace(j, schedule)
    jam_gain = physics.jammer_interference_at_pu(1.0, xp.hypot(j[:, 0] - pu_xy[0], j[:, 1] - pu_xy[1]), j[:, 2],
                                                 **channel)
    pj = xp.minimum(p_j, jammer_share * gamma_w / jam_gain)
    headroom = gamma_w * (1.0 - margin) - pj * jam_gain
    active = xp.asarray(schedule) >= 0
    gd = xp.minimum(p_gd, headroom / gd_gain[xp.maximum(schedule, 0)])
    return xp.where(active, gd, 0.0), pj


def axis_order(scenario: Scenario) -> tuple[int, ...]:
    """The GDs' indices in their order along U's start-end direction (the tour's default order)."""
    s = scenario
    begin, end = s.endpoints("u")
    axis = end[:2] - begin[:2]
    return tuple(int(i) for i in np.argsort((s.gd_xy - begin[:2]) @ (axis / max(np.linalg.norm(axis), 1e-12))))


def _grid_least_power_speed(scenario: Scenario, uav: str) -> float:
    """The least-power horizontal speed of ``uav`` on a grid of 2001 speeds over [0, V_xy] (the heuristics' v*;
    :func:`uav_secure_env.budgets.minimum_power_speed` refines it for the projections)."""
    return _grid_minimum(getattr(scenario, f"{uav}_rotor"), float(scenario.air_density_kg_m3),
                         float(scenario.v_xy_max_mps))


@lru_cache(maxsize=256)
def _grid_minimum(rotor: Rotor, air_density: float, v_max: float) -> float:
    """:func:`_grid_least_power_speed` of a rotor (the hashable record), the air and V_xy, computed once per rotor:
    the scenario distribution keeps the paper's rotors, and a tour needs it at every new scenario."""
    v = np.linspace(0.0, v_max, 2001)
    return float(v[np.argmin(physics.propulsion_power_horizontal(v, **rotor.power_kwargs(air_density)))])


def tour_track(scenario: Scenario, order: tuple[int, ...] | None = None, pull: float = 1.0,
               passing: tuple[int, ...] = (), passing_pull: float = 0.0) -> np.ndarray | None:
    """U's ``[N, 3]`` GD tour with loitering: start -> every GD -> end, at a budget-feasible speed.

    GDs are visited in ``order`` (default: their order along the start-end direction). With ``pull`` below 1 each
    waypoint is the GD's foot on the start-end segment moved the share ``pull`` of the way to the GD (a shorter
    tour that passes near the GDs, :mod:`uav_secure_env.tour_search`). The GDs in ``passing`` are served in passing:
    their waypoints are pulled by ``pull * passing_pull`` instead, and U does not loiter at them (the searched
    tour's way of spending a short mission on the GDs worth most, as BCD does). At each other waypoint, U loiters by
    shuttling across it at the minimum-power speed (about 10.2 m/s for the default rotor, 126 W,
    against 168.5 W to hover), and flies the legs between GDs at constant speed. The number of
    loitering intervals is the largest that keeps the tour within V_xy and U's horizontal budget
    (p01d); the altitude goes linearly from start to end. Returns None if not even a plain tour fits.
    """
    s = scenario
    start, end = s.endpoints("u")
    n_int = s.n_slots - 1
    order = tuple(axis_order(s) if order is None else order)
    loiters = np.array([g not in passing for g in order])
    if not loiters.any():
        raise ValueError(f"passing: at least one GD of the order must loiter, got passing={passing} for {order}")
    gds = s.gd_xy[list(order)]
    pulls = np.where(loiters, pull, pull * passing_pull)
    if np.any(pulls != 1.0):
        gds = toward_chord(gds, start[:2], end[:2], pulls)
    rotor = s.rotor("u")
    v_loiter = _grid_least_power_speed(s, "u")
    half = 0.5 * v_loiter * s.slot_s
    p_loiter = float(physics.propulsion_power_horizontal(v_loiter, **rotor))
    speed_limit, power_limit = s.v_xy_max_mps * (1 - 1e-9), s.u_hor_budget_w * (1 - 1e-6)
    # every tour passes within `half` of each waypoint in turn, so it is at most 2 half K shorter than start ->
    # waypoints -> end: where even that shorter length breaks V_xy on average, no loiter count fits (the check below)
    route = np.vstack([start[:2], gds, end[:2]])
    shortest = np.sqrt((np.diff(route, axis=0) ** 2).sum(axis=1)).sum() - 2.0 * half * len(gds)
    if shortest > n_int * s.slot_s * speed_limit * (1 + 1e-6):
        return None
    z = constant_speed_track(start, end, s.n_slots)[:, 2]
    geometry: dict[tuple[int, ...], tuple] = {}  # the legs depend on the loiter counts only through their parities
    for loiter_total in range(n_int - len(gds) - 1, -1, -1):
        base, extra = divmod(loiter_total, int(loiters.sum()))  # an even split over the GDs U loiters at
        per_gd = np.zeros(len(gds), dtype=int)
        per_gd[loiters] = [base + 1] * extra + [base] * (int(loiters.sum()) - extra)
        per_gd = per_gd.tolist()
        parity = tuple(c % 2 for c in per_gd)
        if parity not in geometry:
            geometry[parity] = _tour_legs(start[:2], end[:2], gds, half, parity)
        shuttle_ends, legs, lengths, total_length = geometry[parity]
        travel = n_int - loiter_total
        if travel < len(legs):
            continue
        # the fastest leg is at least as fast as the legs' mean speed: a tour whose mean already breaks V_xy (by more
        # than the check below allows) would fail it, so it is skipped before its slots are counted
        if total_length / (travel * s.slot_s) > speed_limit * (1 + 1e-6):
            continue
        slots = np.maximum(1, np.floor(lengths / total_length * travel)).astype(int)
        while slots.sum() < travel:  # give the spare intervals to the fastest legs
            slots[np.argmax(lengths / slots)] += 1
        while slots.sum() > travel:
            slots[np.argmin(np.where(slots > 1, lengths / slots, np.inf))] -= 1
        # the check below on the speeds and powers of the legs and loiters, without building the track:
        # skip a tour that fails it by more than 1e-6 relative (rounding is ~1e-13), which it would fail too
        leg_speed = lengths / (slots * s.slot_s)
        mean_power = (loiter_total * p_loiter + (slots * physics.propulsion_power_horizontal(leg_speed, **rotor)).sum()
                      ) / n_int
        if leg_speed.max() > speed_limit * (1 + 1e-6) or mean_power > power_limit * (1 + 1e-6):
            continue
        blocks = [start[None, :2]]
        for leg, ((a, b), m) in enumerate(zip(legs, slots)):
            blocks.append(a + (b - a) * np.arange(1, m + 1)[:, None] / m)  # a + (b - a) i / m, i = 1..m
            if leg < len(shuttle_ends):  # the shuttle across this GD: b, a, b, ... (it arrived at a)
                a_pt, b_pt = shuttle_ends[leg]
                shuttle = [a_pt if i % 2 == 0 else b_pt for i in range(1, per_gd[leg] + 1)]
                blocks.append(np.array(shuttle).reshape(-1, 2))
        xy = np.concatenate(blocks)
        if len(xy) != s.n_slots:
            continue
        xy[-1] = end[:2]
        speed = np.hypot(*np.diff(xy, axis=0).T) / s.slot_s
        power = physics.propulsion_power_horizontal(speed, **rotor).mean()
        if speed.max() <= speed_limit and power <= power_limit:
            return np.column_stack([xy, z])
    return None


def toward_chord(points: np.ndarray, start: np.ndarray, end: np.ndarray, pull) -> np.ndarray:
    """``[..., 2]`` ``points`` each moved to the share ``pull`` (a float, or one per point: ``[...]``) of the way from
    its foot on the segment ``start``-``end`` (its nearest point there) to itself: a tour's pulled waypoints
    (:func:`tour_track`), a pulled chase's goals. numpy, or JAX for JAX arrays (the compiled search's tours and
    chases, :mod:`uav_secure_env.compiled_search.tracks`)."""
    xp = namespace(points, start, end, pull)
    xp = np if xp is scalar else xp
    chord = end - start
    along = xp.clip((points - start) @ chord / xp.maximum(chord @ chord, 1e-12), 0.0, 1.0)
    foot = start + along[..., None] * chord
    return foot + xp.asarray(pull, dtype=float)[..., None] * (points - foot)


def _tour_legs(start: np.ndarray, end: np.ndarray, gds: np.ndarray, half: float, parity: tuple[int, ...]):
    """The tour's geometry for loiter counts of the given parities: each GD's shuttle ends ``(a, b)`` (U arrives
    at a, shuttles a-b-a-..., and leaves from a after an even count, from b after an odd one), the travel legs
    ``(from, to)`` between them, their lengths and the lengths' sum."""
    prev, ends, legs = start, [], []
    for k, w in enumerate(gds):
        nxt = gds[k + 1] if k + 1 < len(gds) else end
        heading = (nxt - prev) / max(_length(nxt - prev), 1e-12)
        a_pt, b_pt = w - half * heading, w + half * heading
        ends.append((a_pt, b_pt))
        legs.append((prev, a_pt))
        prev = b_pt if parity[k] else a_pt
    legs.append((prev, end))
    lengths = np.array([_length(b - a) for a, b in legs])
    return ends, legs, lengths, float(lengths.sum())


def _length(v: np.ndarray) -> float:
    """``np.linalg.norm(v)`` of a real vector by its own formula, ``sqrt(v . v)`` (so the same float), without its
    argument checks: the tour search measures a few hundred legs per plan."""
    return math.sqrt(v.dot(v))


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
    v_star = _grid_least_power_speed(s, uav)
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


#: :func:`rmin_schedule` aims this far above each GD's R_min (a share of N R_min), room for the SE's rounding
RMIN_MARGIN = 0.02


def rmin_schedule(scenario: Scenario, u: np.ndarray, j: np.ndarray, schedule: np.ndarray,
                  jammer_share: float = 0.5) -> np.ndarray:
    """``schedule`` (``[N]``, -1 idle) with slots moved to the GDs short of R_min (p01r), on the tracks ``u``, ``j``
    and the heuristics' IT-safe average powers (:func:`it_safe_powers` with ``jammer_share``).

    Each GD's secrecy SE in each slot is tabulated (``[N, K]``, keda1 with the r_E bounds, the objective's). While a
    GD's total falls short of ``(1 + RMIN_MARGIN) N R_min``, the one furthest short takes the slot where it costs
    least: the smallest ratio of the SE lost by the slot's present GD (0 for an idle slot) to the SE it gains, among
    slots whose present GD stays above its own target. It stops when no GD is short, or none can take a slot (the
    tracks do not pass close enough: a trajectory's problem, not a schedule's). A schedule that meets R_min is
    returned as it is.
    """
    return _repair_r_min(scenario, _sse_table(scenario, u, j, jammer_share), schedule)


def rate_schedule(scenario: Scenario, u: np.ndarray, j: np.ndarray, jammer_share: float = 0.5) -> np.ndarray:
    """``[N]`` schedule on the tracks ``u``, ``j``: each slot the GD of most secrecy SE there at the heuristics'
    IT-safe average powers (not the nearest: a GD next to P, its power capped by IT, is worth less than a farther
    one; BCD's schedule block does the same), then slots moved to the GDs short of R_min as :func:`rmin_schedule`
    does."""
    table = _sse_table(scenario, u, j, jammer_share)
    return _repair_r_min(scenario, table, np.argmax(table, axis=1))


def _sse_table(s: Scenario, u: np.ndarray, j: np.ndarray, jammer_share: float) -> np.ndarray:
    """``[N, K]``: each GD's secrecy SE in each slot were it scheduled there at the IT-safe average powers."""
    every = np.repeat(np.arange(s.n_gds)[:, None], s.n_slots, axis=1)  # [K, N]: GD k in every slot
    powers = _average_powers(s, j, every, jammer_share)
    return physics.slot_outcome(s, u, j, s.e_track, powers["p_gd"], powers["p_j"], every).sse.T


def _repair_r_min(s: Scenario, table: np.ndarray, schedule: np.ndarray) -> np.ndarray:
    """:func:`rmin_schedule`'s repair of ``schedule`` on the SE table ``table`` (:func:`_sse_table`)."""
    n, k = s.n_slots, s.n_gds
    target = n * s.r_min_bps_hz * (1.0 + RMIN_MARGIN)
    sched = np.array(schedule, dtype=int)
    rows = np.arange(n)
    for _ in range(n * k):
        present = np.where(sched >= 0, table[rows, np.maximum(sched, 0)], 0.0)
        totals = np.bincount(np.maximum(sched, 0), weights=np.where(sched >= 0, present, 0.0), minlength=k)
        short = np.flatnonzero(totals < target)
        if short.size == 0:
            break
        g = short[np.argmin(totals[short] - target)]
        keeps = (sched < 0) | (totals[np.maximum(sched, 0)] - present >= target)  # the slot's GD stays above
        ok = keeps & (sched != g) & (table[:, g] > 0)
        if not ok.any():
            break
        cost = np.where(ok, present / np.where(ok, table[:, g], 1.0), np.inf)
        sched[int(np.argmin(cost))] = g
    return sched


def tour_plan(scenario: Scenario, climb: bool = False, fair: bool = False) -> Plan:
    """The loitering GD tour heuristic, a plan built in milliseconds without a solver (``evaluate.py tour``).

    U flies :func:`tour_track` (every GD in :func:`axis_order`, loitering at each; :func:`cruise_track`
    if even a plain tour breaks its budget), J flies :func:`cruise_track`, each slot schedules the GD
    nearest to U, and the powers are P_K^ave and P_J^ave reduced where the IT constraint needs it
    (:func:`it_safe_powers`). It is the "tour" start of the BCD solver (``solvers.initial``) before
    any optimisation, and the base plan of ``EnvConfig.residual_to="tour"``.

    With ``climb`` (``evaluate.py tour-climb``, the base of ``residual_to="tour-climb"``) U's altitude is
    :func:`climb_altitudes` instead of the straight line from start to end: it climbs where it is far from
    the scheduled GD, for the LoS probability of a steeper elevation, and flies low above it; the
    horizontal track, the schedule and the powers are the same.

    With ``fair`` as well (``evaluate.py tour-fair``, issue #24) the schedule then moves slots to the GDs short of
    R_min (:func:`rmin_schedule`), the powers following it: where the nearest-GD schedule meets every R_min it is
    the climbing tour's plan.
    """
    s = scenario
    u = tour_track(s)
    if u is None:
        u = cruise_track(s, "u")
    j = cruise_track(s, "j")
    if not climb:
        return plan_on_tracks(s, u, j)
    return climbing_plan(s, u, j, fair)


def climbing_plan(scenario: Scenario, u: np.ndarray, j: np.ndarray, fair: bool = False,
                  jammer_share: float = 0.5) -> Plan:
    """The climbing tour's plan on U's horizontal track ``u`` and J's track ``j`` (:func:`tour_plan` with ``climb``,
    and ``fair``): the nearest-GD schedule, U's altitudes from :func:`climb_altitudes`, the IT-safe average powers
    (J's interference at P within ``jammer_share`` Gamma, :func:`it_safe_powers`), and with ``fair`` the slots moved
    to the GDs short of R_min (:func:`rmin_schedule`)."""
    s = scenario
    # the schedule is U's nearest GD horizontally: the same after the climb
    decisions = _schedule_and_powers(s, u, j, jammer_share)
    u = u.copy()
    u[:, 2] = climb_altitudes(s, u, j, decisions["schedule"], decisions["p_gd"])
    if fair:
        schedule = rmin_schedule(s, u, j, decisions["schedule"], jammer_share)
        decisions = {**_average_powers(s, j, schedule, jammer_share), "schedule": schedule}
    return Plan(u=u, j=j, **decisions)


#: :func:`climb_altitudes`' grid of candidate altitudes over [H_min, H_max] (1 m apart on the default band).
CLIMB_GRID = 121
#: :func:`climb_altitudes` keeps U this far beyond D_min from J and from E's estimate (3D), room for a residual
#: agent's corrections: policies trained on a clearance of 0.5 m came within 12-14 m of J (D_min 15 m) where
#: the tour descends to q^F beside J.
CLIMB_CLEARANCE_M = 5.0
#: The pulls of :func:`climb_altitudes`' targets towards the straight line, tried in turn (the line itself last).
CLIMB_PULLS = (1.0, 0.75, 0.5, 0.25)


def climb_limits(u, others, h_min, h_max, d_min, step, clearance_m: float = CLIMB_CLEARANCE_M) -> tuple:
    """:func:`climb_altitudes`' ``[N]`` ceilings and floors over U's track ``u`` (``[N, 3]``, its altitudes the
    straight line): below each of ``others`` (``[N, 3]`` tracks: J, E's estimate) by the vertical gap that
    ``d_min + clearance_m`` needs where U is horizontally that close (p01q), and above what keeps U's start and end
    altitudes reachable at ``step`` a slot (p01m) and H_min. numpy, or JAX for JAX arrays (the compiled search,
    :mod:`uav_secure_env.compiled_search.plans`)."""
    xp = namespace(u)
    n = u.shape[0]
    line = u[:, 2]
    ceiling = xp.full(n, h_max)
    need_sq = (d_min + clearance_m) ** 2
    for other in others:
        h_sq = (u[:, 0] - other[:, 0]) ** 2 + (u[:, 1] - other[:, 1]) ** 2
        ceiling = xp.where(h_sq < need_sq, xp.minimum(ceiling, other[:, 2] - xp.sqrt(xp.maximum(need_sq - h_sq, 0.0))),
                           ceiling)
    slots = xp.arange(n)
    floor = xp.maximum(xp.maximum(xp.full(n, h_min), line[0] - step * slots), line[-1] - step * (n - 1 - slots))
    return ceiling, floor


def climb_altitudes(scenario: Scenario, u: np.ndarray, j: np.ndarray, schedule: np.ndarray, p_gd: np.ndarray,
                    grid: int = CLIMB_GRID, clearance_m: float = CLIMB_CLEARANCE_M) -> np.ndarray:
    """U's ``[N]`` altitudes over its horizontal track ``u[:, :2]``, slot by slot the best for its rate, as far as
    the constraints allow (``tour_plan(climb=True)``).

    1. Target: in each slot the altitude, on a grid of ``grid`` (:data:`CLIMB_GRID`) over [H_min, H_max], with the
       largest LoS lower bound of the scheduled GD's rate at U (keda1,
       :func:`~uav_secure_env.physics.rate_gd_to_u_lower_bound` at its power ``p_gd``): directly above the GD that
       is the lowest altitude; ``P^L`` rises with the elevation, so away from it a higher one (idle slots keep the
       straight line's altitude).
    2. Ceilings (p01q): where U is horizontally within ``D_min + clearance_m`` (:data:`CLIMB_CLEARANCE_M`) of J or
       of E's estimate it stays below them, by the vertical gap that this distance needs.
    3. Kinematics (p01m, p01o, p01p): the targets, floored by what the start and end altitudes must be
       reachable from, go through the lower envelope ``z_n = min_k (T_k + V_z dt |n - k|)`` (two passes), the
       highest profile below them whose climb and descent rates are within V_z; it starts and ends exactly at
       U's start and end altitudes.
    4. Vertical budget (p01e): while the profile's climbing power exceeds U's budget, the targets are pulled
       towards the straight line, by quarters (the straight line itself last).

    Where the floors of step 3 rise above a ceiling (no profile keeps D_min there), or the budget admits no
    pull, the tour's straight line is kept.
    """
    s = scenario
    n = s.n_slots
    line = u[:, 2]  # the tour's own altitudes: the straight line from start to end
    z0, z1 = float(line[0]), float(line[-1])
    channel = physics.channel_constants(s)
    altitudes = np.linspace(s.h_min_m, s.h_max_m, grid)
    active = schedule >= 0
    k = np.maximum(schedule, 0)
    d = np.hypot(u[:, 0] - s.gd_xy[k, 0], u[:, 1] - s.gd_xy[k, 1])
    rate = physics.rate_gd_to_u_lower_bound(p_gd[:, None], d[:, None], altitudes[None, :], rho0=channel["rho0"],
                                            alpha_los=channel["alpha_los"], plos_a=channel["plos_a"],
                                            plos_b=channel["plos_b"], noise_power=s.noise_power_w)
    target = np.where(active & (p_gd > 0), altitudes[np.argmax(rate, axis=1)], line)
    step = s.v_z_max_mps * s.slot_s
    ceiling, floor = climb_limits(u, (j, s.e_track), s.h_min_m, s.h_max_m, s.d_min_m, step, clearance_m)
    budget = s.u_ver_budget_w * (1.0 - 1e-6) * (n - 1)
    for pull in CLIMB_PULLS:
        wanted = np.maximum(np.minimum(line + pull * (target - line), ceiling), floor).tolist()
        wanted[0], wanted[-1] = z0, z1
        for i in range(1, n):  # the lower envelope of the cones T_k + step |n - k|: forward, then backward
            wanted[i] = min(wanted[i], wanted[i - 1] + step)
        for i in range(n - 2, -1, -1):
            wanted[i] = min(wanted[i], wanted[i + 1] + step)
        z = np.array(wanted)
        if np.any(z > ceiling + 1e-9):  # the floors won somewhere: no profile keeps D_min there
            break
        if physics.propulsion_power_vertical(np.diff(z) / s.slot_s, weight=s.weight("u")).sum() <= budget:
            return z
    return line.copy()
