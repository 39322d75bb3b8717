"""The opt-in budget projection (``EnvConfig.enforce_budgets``): propulsion budgets and interference by construction.

The speed, altitude, endpoint and average-power constraints always hold by projection
(:mod:`uav_secure_env.actions`). With ``enforce_budgets`` the environment also projects onto the
four propulsion budgets (p01d, p01e) and the interference limit at P (IT). Each projection is the
identity on decisions that keep the plan feasible, so a policy only loses options it could not use.

**Horizontal budget (p01d).** Let ``P(v)`` be the horizontal propulsion power at speed ``v``
(:func:`~uav_secure_env.physics.propulsion_power_horizontal`) and ``v*`` its minimiser on
``[0, V_xy]``. The least energy (a sum of per-interval powers, the unit of the budget's
``(N - 1) P_ave``) that takes a UAV a straight distance ``D`` to its final position in ``m`` more
intervals of ``dt`` is :func:`energy_to_go`::

    E(D, 0) = 0                                   (then D = 0)
    E(D, 1) = P(D / dt)                           (the last move is fixed)
    E(D, m) = m P(max(D / (m dt), v*))            (m >= 2)

For ``m >= 2`` the UAV flies straight at ``D / (m dt)`` when that is at least ``v*``, else at ``v*``
along a detour of length ``m v* dt >= D``. Because ``P`` is convex on ``[v*, V_xy]``
(:func:`horizontal_power_is_convex_above_minimum`), no flight costs less, and this one exists, so a
state that has ``E`` left can always be completed within the budget. The projection keeps that
invariant: a proposed next position ``q'`` (already within the speed and endpoint discs) stands if
``P(|q' - q| / dt) + E(|q^F - q'|, m)`` fits in what is left; otherwise it moves along the segment
towards the safe point of :func:`safe_horizontal_step` (the least-energy move, which fits whenever
the invariant held) to the first point found that fits, by :data:`FALSE_POSITION_STEPS` steps of
regula falsi that always keep a point that fits. Both discs are convex, so the result keeps the
speed and endpoint constraints. Where even the safe point
does not fit (a scenario whose budget admits no flight, or a state reached without the projection),
the safe point is taken: it spends the least.

**Vertical budget (p01e).** Only climbing costs (``W max(v_z, 0)``), so a next altitude ``z'`` can
still be completed iff ``z' in [z^F - B dt / W, z + B dt / W]`` with ``B`` the energy left
(:func:`vertical_energy_interval`); the altitude is clipped to it before the altitude band and the
endpoint clamp, which win if they disagree.

**Interference (IT).** Where a slot's interference at P would exceed Gamma, both transmit powers
(the scheduled GD's and J's) are scaled by the same factor to bring it to Gamma
(:func:`interference_scale`): the policy's split between them is kept.

**Minimum distances (p01q), best effort.** Where U and J, or either and E's estimate, would come
closer than D_min in the next slot, they are moved apart vertically within what every other
constraint allows (:func:`separate_vertically`): the upper one climbs and the lower one descends.
Unlike the budgets this is not guaranteed (the ranges may have no room, and a move now does not
look ahead), so the distance penalty stays, and fires less often.

**Limits.** The projections keep the budgets and Gamma themselves, not the scorer's allowance
(:func:`~uav_secure_env.plan.tolerance`), so a plan is feasible up to the last digit of rounding, as
for the speed and average-power limits, under any independent re-scoring; they are the identity on
plans within the limits.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from . import physics
from .xp import any_true, namespace, repeat

__all__ = ["FALSE_POSITION_STEPS", "minimum_power_speed", "horizontal_power_is_convex_above_minimum", "energy_to_go",
           "safe_horizontal_step", "project_horizontal_energy", "vertical_energy_interval", "interference_scale",
           "vertical_interval", "separate_vertically"]

#: Regula-falsi steps (Illinois variant) on the segment from a proposal to the safe point: the kept end fits the
#: budget after any number of steps; 12 put it within about 1e-9 of the segment's length (50 m at most by default)
#: of the boundary on the power curves of this model (tests/test_budgets.py measures it).
FALSE_POSITION_STEPS = 12


@lru_cache(maxsize=256)
def minimum_power_speed(rotor: tuple[float, ...], max_speed: float) -> float:
    """``v*``: the speed in ``[0, max_speed]`` of least horizontal power, for rotor constants in
    :data:`uav_secure_env.core` ``StepConstants.rotor_u``'s order (a grid of 2001 points, then a
    golden-section search on the bracket around the grid's best, to 1e-12 m/s)."""
    grid = np.linspace(0.0, max_speed, 2001)
    i = int(np.argmin(physics._propulsion_horizontal(np, grid, *rotor)))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    power = lambda v: physics._propulsion_horizontal(math, v, *rotor)  # noqa: E731
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    while hi - lo > 1e-12:
        a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
        if power(a) <= power(b):
            hi = b
        else:
            lo = a
    return float((lo + hi) / 2.0)


@lru_cache(maxsize=256)
def horizontal_power_is_convex_above_minimum(rotor: tuple[float, ...], max_speed: float) -> bool:
    """Whether ``P`` is convex on ``[v*, max_speed]`` (second differences on 2001 points), which makes
    :func:`energy_to_go` a lower bound of every flight. True for the paper's rotor, whose induced
    power is convex beyond ~4 m/s and whose minimum lies at ~10 m/s."""
    v_star = minimum_power_speed(rotor, max_speed)
    if max_speed - v_star < 1e-9:
        return True
    v = np.linspace(v_star, max_speed, 2001)
    p = physics._propulsion_horizontal(np, v, *rotor)
    second = p[2:] - 2.0 * p[1:-1] + p[:-2]
    return bool((second >= -1e-9 * np.abs(p[1:-1])).all())


def _power(xp, speed, rotor):
    return physics._propulsion_horizontal(xp, speed, *rotor)


def energy_to_go(distance, intervals, slot_s: float, rotor, v_star):
    """``E(D, m)``: the least horizontal energy (W x intervals) to fly ``distance`` in ``intervals`` more
    intervals (see the module docstring). Floats or arrays of one shape."""
    xp = namespace(distance)
    m = xp.maximum(intervals, 1)
    constant = m * _power(xp, xp.maximum(distance / (m * slot_s), v_star), rotor)
    last = _power(xp, distance / slot_s, rotor)
    return xp.where(intervals <= 0, 0.0, xp.where(intervals == 1, last, constant))


def safe_horizontal_step(cx, cy, tx, ty, px, py, intervals_left, slot_s: float, v_star):
    """The least-energy next position from ``(cx, cy)`` towards the final ``(tx, ty)`` with
    ``intervals_left`` intervals after this move; it costs exactly ``E(D, intervals_left + 1)``.

    With ``D / (M dt) >= v*`` (``M = intervals_left + 1``) it is the constant-speed step ``(q^F - q) / M``;
    else a step of ``v* dt`` towards ``q^F`` (two or more intervals left), or, with one interval left, the
    point ``v* dt`` from both ``q`` and ``q^F`` on the side of the proposal ``(px, py)``.
    """
    xp = namespace(cx)
    dx, dy = tx - cx, ty - cy
    dist = xp.sqrt(dx * dx + dy * dy)
    total = intervals_left + 1
    step = v_star * slot_s
    # unit vector towards q^F; at q^F itself, towards the proposal (or +x)
    ox, oy = px - cx, py - cy
    od = xp.sqrt(ox * ox + oy * oy)
    far = dist > 1e-12
    ux = xp.where(far, dx / xp.maximum(dist, 1e-300), xp.where(od > 1e-12, ox / xp.maximum(od, 1e-300), 1.0))
    uy = xp.where(far, dy / xp.maximum(dist, 1e-300), xp.where(od > 1e-12, oy / xp.maximum(od, 1e-300), 0.0))
    constant = dist / total >= step
    # one interval after this one: the apex of the isosceles triangle with base q -> q^F and legs v* dt
    half = xp.minimum(dist / 2.0, step)
    h = xp.sqrt(xp.maximum(step * step - half * half, 0.0))
    side = xp.where(ux * oy - uy * ox >= 0.0, 1.0, -1.0)  # the proposal's side of the line q -> q^F
    apex_x, apex_y = cx + ux * half - side * uy * h, cy + uy * half + side * ux * h
    sx = xp.where(constant, cx + dx / total, xp.where(intervals_left == 1, apex_x, cx + ux * step))
    sy = xp.where(constant, cy + dy / total, xp.where(intervals_left == 1, apex_y, cy + uy * step))
    last = intervals_left <= 0
    return xp.where(last, tx, sx), xp.where(last, ty, sy)


def project_horizontal_energy(cx, cy, px, py, tx, ty, energy_left, intervals_left, slot_s: float, rotor, v_star):
    """The next horizontal position: the proposal ``(px, py)`` if the move and :func:`energy_to_go` from it fit
    in ``energy_left``, else the first point found on the segment to :func:`safe_horizontal_step` that does
    (the safe point itself where nothing fits). Floats or arrays of one shape; ``rotor`` a tuple of
    floats or of arrays, ``v_star`` a float or an array. The single environment's step uses its float form,
    :func:`uav_secure_env.float_step.project_horizontal_energy` (the same floats)."""
    xp = namespace(cx)

    def cost(x, y):
        mx, my = x - cx, y - cy
        gx, gy = tx - x, ty - y
        return (_power(xp, xp.sqrt(mx * mx + my * my) / slot_s, rotor)
                + energy_to_go(xp.sqrt(gx * gx + gy * gy), intervals_left, slot_s, rotor, v_star))

    over = (cost(px, py) > energy_left) & (intervals_left > 0)
    if not any_true(xp, over):
        return px, py
    sx, sy = safe_horizontal_step(cx, cy, tx, ty, px, py, intervals_left, slot_s, v_star)
    # the excess f(t) = cost - energy_left along the segment, t = 0 at the proposal (f > 0) and 1 at the safe
    # point; regula falsi with the Illinois step keeps a bracket [lo: f > 0, hi: f <= 0] and returns hi
    lo, hi = 0.0 * cx, 1.0 + 0.0 * cx
    f_lo = cost(px, py) - energy_left
    f_hi = cost(sx, sy) - energy_left
    side = 0.0 * cx  # which end the last steps kept: -1 lo, +1 hi (Illinois halves the kept end's value)

    def false_position(bracket):
        lo, hi, f_lo, f_hi, side = bracket
        t = xp.where(f_lo - f_hi > 0.0, lo + (hi - lo) * f_lo / xp.maximum(f_lo - f_hi, 1e-300), (lo + hi) / 2.0)
        t = xp.minimum(xp.maximum(t, lo + (hi - lo) * 1e-3), hi - (hi - lo) * 1e-3)  # strictly inside
        f = cost(px + t * (sx - px), py + t * (sy - py)) - energy_left
        fits = f <= 0.0
        return (xp.where(fits, lo, t), xp.where(fits, t, hi), xp.where(fits, xp.where(side < 0.0, f_lo / 2.0, f_lo), f),
                xp.where(fits, f, xp.where(side > 0.0, f_hi / 2.0, f_hi)), xp.where(fits, -1.0, 1.0))

    lo, hi, *_ = repeat(xp, FALSE_POSITION_STEPS, false_position, (lo, hi, f_lo, f_hi, side))
    x, y = px + hi * (sx - px), py + hi * (sy - py)
    # hi = 1 (the safe point) where nothing on the segment fits; exactly sx there (no rounding of p + (s - p))
    x, y = xp.where(hi >= 1.0, sx, x), xp.where(hi >= 1.0, sy, y)
    return xp.where(over, x, px), xp.where(over, y, py)


def vertical_energy_interval(z, target_z, energy_left, weight: float, slot_s: float):
    """``(low, high)``: the next altitudes from which U or J can still reach ``target_z`` within the vertical
    ``energy_left`` (only climbing costs, ``W max(dz, 0) / dt`` per interval): ``[z^F - B dt / W, z + B dt / W]``."""
    xp = namespace(z)
    climb = xp.maximum(energy_left, 0.0) * slot_s / xp.maximum(weight, 1e-300)
    return target_z - climb, z + climb


def interference_scale(interference, gamma: float):
    """The factor (at most 1) that scales both transmit powers so the interference stays at Gamma, where it
    exceeds Gamma; 1 elsewhere."""
    xp = namespace(interference)
    return xp.where(interference > gamma, gamma / xp.maximum(interference, 1e-300), 1.0)


def vertical_interval(z, target_z, energy_left, weight, slot_s: float, v_z_max: float, intervals_left, h_min: float,
                      h_max: float):
    """``(low, high)``: every next altitude that the speed limit, the altitude band, the endpoint and the vertical
    budget allow from altitude ``z`` (the target itself when no interval is left); low > high never happens
    while the vertical budget admits the endpoint, and the kinematic limits win where it does not."""
    xp = namespace(z)
    step = v_z_max * slot_s
    reach = intervals_left * step
    e_low, e_high = vertical_energy_interval(z, target_z, energy_left, weight, slot_s)
    k_low = xp.maximum(xp.maximum(h_min, target_z - reach), z - step)
    k_high = xp.maximum(xp.minimum(xp.minimum(h_max, target_z + reach), z + step), k_low)
    low = xp.minimum(xp.maximum(e_low, k_low), k_high)
    high = xp.maximum(xp.minimum(e_high, k_high), low)
    done = intervals_left <= 0
    return xp.where(done, target_z, low), xp.where(done, target_z, high)


def separate_vertically(za, zb, horizontal_distance, d_min: float, a_range, b_range):
    """Next altitudes of two UAVs (or of a UAV and E's estimate, with ``b_range = (zb, zb)``) moved apart
    vertically so that they are at least ``d_min`` apart (p01q), each within its ``(low, high)`` range.

    Where the pair is closer than ``d_min``, the upper one climbs and the lower one descends, by half the
    missing vertical gap each; a UAV that has no room for its half passes the rest to the other. Where
    both together have too little room the pair ends as far apart as the ranges allow (the penalty then
    charges the breach). Floats or arrays of one shape.
    """
    xp = namespace(za)
    gap_needed = xp.sqrt(xp.maximum(d_min * d_min - horizontal_distance * horizontal_distance, 0.0))
    a_above = za >= zb
    gap = xp.where(a_above, za - zb, zb - za)
    deficit = xp.maximum(gap_needed - gap, 0.0)
    if not any_true(xp, deficit > 0.0):  # (the moves below are zero there)
        return za, zb
    a_low, a_high = a_range
    b_low, b_high = b_range
    room_a = xp.maximum(xp.where(a_above, a_high - za, za - a_low), 0.0)  # away from the other one
    room_b = xp.maximum(xp.where(a_above, zb - b_low, b_high - zb), 0.0)
    move_a = xp.minimum(room_a, xp.maximum(deficit / 2.0, deficit - room_b))
    move_b = xp.minimum(room_b, deficit - move_a)
    sign = xp.where(a_above, 1.0, -1.0)
    return za + sign * move_a, zb - sign * move_b
