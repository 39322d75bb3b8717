"""The environment's action mapping, its exact inverse, and the kinematic projections.

An action is a float vector in ``[-1, 1]^(9 + K)``:

=====  ===========================================================================================
index  meaning
=====  ===========================================================================================
0, 1   U's horizontal velocity for the move to the next slot, ``V_xy * (a0, a1)`` radially clipped
       to the disc of radius V_xy (p01k)
2      U's vertical velocity ``V_z * a2`` (p01m)
3-5    the same for J
6      GD transmit power ``P_K^max * (a6 + 1) / 2`` (p01c)
7      jamming power ``P_J^max * (a7 + 1) / 2`` (p01g)
8..    K + 1 scheduling scores, for D_1..D_K and "no GD"; the argmax is scheduled (diaodu1, diaodu2)
=====  ===========================================================================================

:func:`encode_action` is the exact inverse: it returns the action that :func:`decode_action` maps
back to a given velocity, power pair and schedule (up to floating-point rounding), which is how
:class:`~uav_secure_env.policies.PlanPolicy` replays a plan. The projections
(:func:`project_horizontal_xy`, :func:`project_vertical`, :func:`cap_power`) make the speed, altitude,
endpoint and average-power constraints hold by construction; each is the identity on moves and
powers that already keep the plan feasible.
"""

from __future__ import annotations

import numpy as np

from .xp import any_true, namespace, traced

__all__ = ["action_size", "decode_velocity", "decode_power", "decode_action", "decode_action_values", "encode_action",
           "project_horizontal_xy", "project_vertical", "cap_power", "IDX_U_VEL", "IDX_J_VEL", "IDX_P_GD", "IDX_P_J",
           "IDX_SCHEDULE"]

IDX_U_VEL = slice(0, 3)
IDX_J_VEL = slice(3, 6)
IDX_P_GD = 6
IDX_P_J = 7
IDX_SCHEDULE = 8


def action_size(n_gds: int) -> int:
    """Length of the action vector for K GDs: 3 + 3 velocities, 2 powers, K + 1 scores."""
    return 9 + n_gds


def decode_velocity(a0, a1, a2, v_xy_max: float, v_z_max: float):
    """Velocity ``(vx, vy, vz)`` in m/s of action entries in [-1, 1]: ``V_xy (a0, a1)`` radially
    clipped to the disc of radius V_xy (p01k) and ``V_z a2`` (p01m). Floats or arrays."""
    xp = namespace(a0)
    scale = v_xy_max / xp.maximum(xp.sqrt(a0 * a0 + a1 * a1), 1.0)
    return a0 * scale, a1 * scale, a2 * v_z_max


def decode_power(a, p_max: float):
    """Power in W of an action entry in [-1, 1]: ``p_max (a + 1) / 2`` (p01c, p01g)."""
    return p_max * (a + 1.0) / 2.0


def decode_action(scenario, action: np.ndarray):
    """Map an action (clipped to [-1, 1]) to ``(v_u, v_j, p_gd, p_j, schedule)``.

    Velocities are ``[..., 3]`` in m/s, powers in W before the average-budget cap, ``schedule`` the
    scheduled GD index or -1. Broadcasts over leading dimensions: the vector environment decodes its
    ``[B, 9 + K]`` batch with it; the single environment decodes its floats entry by entry with
    :func:`decode_velocity` and :func:`decode_power`.
    """
    s = scenario
    return decode_action_values(action, s.v_xy_max_mps, s.v_z_max_mps, s.p_gd_max_w, s.p_j_max_w)


def decode_action_values(action, v_xy_max: float, v_z_max: float, p_gd_max: float, p_j_max: float, gd_mask=None):
    """:func:`decode_action` with the scenario's limits given as numbers (the transition's constants); K is the
    action's length less 9. ``gd_mask`` (``[..., K]``, default all) marks the real GDs: the others are never
    scheduled (a padded batch, :func:`~uav_secure_env.transition.scenario_params`)."""
    xp = namespace(action)
    a = action if traced(xp) else np.asarray(action, dtype=float)
    a = xp.minimum(xp.maximum(a, -1.0), 1.0)  # np.clip, at half the cost
    # both UAVs at once: entries (0, 1, 2) and (3, 4, 5) as [..., 2] arrays, stacked to [..., 2, 3]
    v = xp.stack(decode_velocity(a[..., 0:6:3], a[..., 1:6:3], a[..., 2:6:3], v_xy_max, v_z_max), axis=-1)
    v_u, v_j = v[..., 0, :], v[..., 1, :]
    p_gd = decode_power(a[..., IDX_P_GD], p_gd_max)
    p_j = decode_power(a[..., IDX_P_J], p_j_max)
    scores = a[..., IDX_SCHEDULE:]
    if gd_mask is not None:
        scores = xp.concatenate((xp.where(gd_mask, scores[..., :-1], -xp.inf), scores[..., -1:]), axis=-1)
    k = xp.argmax(scores, axis=-1)
    schedule = xp.where(k == a.shape[-1] - 1 - IDX_SCHEDULE, -1, k)
    return v_u, v_j, p_gd, p_j, schedule


def encode_action(scenario, v_u, v_j, p_gd: float, p_j: float, schedule: int) -> np.ndarray:
    """The action that :func:`decode_action` maps to these decisions (float64, for exact replay)."""
    a = np.full(action_size(scenario.n_gds), -1.0)
    scale = np.array([scenario.v_xy_max_mps, scenario.v_xy_max_mps, scenario.v_z_max_mps])
    a[IDX_U_VEL] = np.asarray(v_u, dtype=float) / scale
    a[IDX_J_VEL] = np.asarray(v_j, dtype=float) / scale
    a[IDX_P_GD] = 2.0 * float(p_gd) / scenario.p_gd_max_w - 1.0
    a[IDX_P_J] = 2.0 * float(p_j) / scenario.p_j_max_w - 1.0
    a[IDX_SCHEDULE + (scenario.n_gds if schedule < 0 else int(schedule))] = 1.0
    return np.clip(a, -1.0, 1.0)


def project_horizontal_xy(cx, cy, px, py, tx, ty, max_step: float, intervals_left):
    """Keep the endpoint reachable: the next horizontal position ``(x, y)`` given the proposed one.

    ``(px, py)`` lies within ``max_step`` of the current position ``(cx, cy)`` (the speed disc).
    After this move ``intervals_left`` flight intervals remain, so the next position must lie within
    ``intervals_left * max_step`` of the target ``(tx, ty)`` (p01n). If the proposal is outside that
    disc it is moved along the segment towards ``c``, the point reached by flying straight at the
    target at full speed, until it enters the disc; both discs are convex, so the result respects
    the speed limit too. With no interval left the result is the target exactly. Coordinates are
    floats or arrays of one shape (``intervals_left`` too).
    """
    xp = namespace(cx)
    radius = intervals_left * max_step
    ex, ey = px - tx, py - ty
    ee = ex * ex + ey * ey
    outside = ee > radius * radius
    done = intervals_left <= 0
    if not any_true(xp, outside):  # the common cases, without the general formula
        if not any_true(xp, done):
            return px, py
        return xp.where(done, tx, px), xp.where(done, ty, py)
    dx, dy = tx - cx, ty - cy
    dist = xp.sqrt(dx * dx + dy * dy)
    frac = xp.minimum(max_step, dist) / xp.maximum(dist, 1e-300)
    gx, gy = cx + dx * frac - px, cy + dy * frac - py  # from the proposal to c
    gg = gx * gx + gy * gy
    eg = ex * gx + ey * gy
    disc = xp.maximum(eg * eg - gg * (ee - radius * radius), 0.0)
    t = xp.clip((-eg - xp.sqrt(disc)) / xp.maximum(gg, 1e-300), 0.0, 1.0)
    x = xp.where(done, tx, xp.where(outside, px + t * gx, px))
    y = xp.where(done, ty, xp.where(outside, py + t * gy, py))
    return x, y


def project_vertical(proposed, target, max_step: float, intervals_left, h_min: float, h_max: float):
    """Clip the next altitude to the altitude band (p01p) and to what keeps ``target`` reachable (p01o).

    With no interval left the result is ``target``. Floats or arrays of one shape.
    """
    xp = namespace(proposed)
    reach = intervals_left * max_step
    lo = xp.maximum(h_min, target - reach)
    hi = xp.minimum(h_max, target + reach)
    clipped = xp.minimum(xp.maximum(proposed, lo), xp.maximum(lo, hi))  # np.clip costs twice as much
    return xp.where(intervals_left <= 0, target, clipped)


def cap_power(requested, spent, budget_total):
    """Cap a slot's power so the running sum never exceeds the total budget ``N * P_ave`` (p01b, p01f)."""
    xp = namespace(requested)
    return xp.minimum(requested, xp.maximum(budget_total - spent, 0.0))
