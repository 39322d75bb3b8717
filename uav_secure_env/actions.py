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
(:func:`project_horizontal`, :func:`project_vertical`, :func:`cap_power`) make the speed, altitude,
endpoint and average-power constraints hold by construction; each is the identity on moves and
powers that already keep the plan feasible.
"""

from __future__ import annotations

import numpy as np

__all__ = ["action_size", "decode_action", "encode_action", "project_horizontal", "project_vertical", "cap_power",
           "IDX_U_VEL", "IDX_J_VEL", "IDX_P_GD", "IDX_P_J", "IDX_SCHEDULE"]

IDX_U_VEL = slice(0, 3)
IDX_J_VEL = slice(3, 6)
IDX_P_GD = 6
IDX_P_J = 7
IDX_SCHEDULE = 8


def action_size(n_gds: int) -> int:
    """Length of the action vector for K GDs: 3 + 3 velocities, 2 powers, K + 1 scores."""
    return 9 + n_gds


def _decode_velocity(a: np.ndarray, v_xy_max: float, v_z_max: float) -> np.ndarray:
    norm = np.hypot(a[..., 0], a[..., 1])
    scale = v_xy_max / np.maximum(norm, 1.0)
    return np.stack([a[..., 0] * scale, a[..., 1] * scale, a[..., 2] * v_z_max], axis=-1)


def decode_action(scenario, action: np.ndarray):
    """Map an action (clipped to [-1, 1]) to ``(v_u, v_j, p_gd, p_j, schedule)``.

    Velocities are ``[..., 3]`` in m/s, powers in W before the average-budget cap, ``schedule`` the
    scheduled GD index or -1. Broadcasts over leading dimensions.
    """
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    v_u = _decode_velocity(a[..., IDX_U_VEL], scenario.v_xy_max_mps, scenario.v_z_max_mps)
    v_j = _decode_velocity(a[..., IDX_J_VEL], scenario.v_xy_max_mps, scenario.v_z_max_mps)
    p_gd = scenario.p_gd_max_w * (a[..., IDX_P_GD] + 1.0) / 2.0
    p_j = scenario.p_j_max_w * (a[..., IDX_P_J] + 1.0) / 2.0
    k = np.argmax(a[..., IDX_SCHEDULE:], axis=-1)
    schedule = np.where(k == scenario.n_gds, -1, k)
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


def project_horizontal(current, proposed, target, max_step: float, intervals_left: int) -> np.ndarray:
    """Keep the endpoint reachable: the next horizontal position given the proposed one.

    ``proposed`` lies within ``max_step`` of ``current`` (the speed disc). After this move,
    ``intervals_left`` flight intervals remain, so the next position must lie within
    ``intervals_left * max_step`` of ``target`` (p01n). If the proposal is outside that disc it is
    moved along the segment towards ``c``, the point reached by flying straight at ``target`` at full
    speed, until it enters the disc; both discs are convex, so the result respects the speed limit
    too. With no interval left the result is ``target`` exactly. Works on ``[..., 2]`` arrays.
    """
    current = np.asarray(current, dtype=float)
    proposed = np.asarray(proposed, dtype=float)
    target = np.asarray(target, dtype=float)
    radius = intervals_left * max_step
    e = proposed - target
    ee = np.sum(e * e, axis=-1)
    outside = ee > radius * radius
    if intervals_left <= 0:
        return np.broadcast_to(target, proposed.shape).copy()
    if not np.any(outside):
        return proposed
    to_target = target - current
    dist = np.sqrt(np.sum(to_target * to_target, axis=-1, keepdims=True))
    c = current + to_target * (np.minimum(max_step, dist) / np.maximum(dist, 1e-300))
    g = c - proposed
    gg = np.sum(g * g, axis=-1)
    eg = np.sum(e * g, axis=-1)
    disc = np.maximum(eg * eg - gg * (ee - radius * radius), 0.0)
    t = np.clip((-eg - np.sqrt(disc)) / np.maximum(gg, 1e-300), 0.0, 1.0)
    moved = proposed + t[..., None] * g
    return np.where(outside[..., None], moved, proposed)


def project_vertical(current, proposed, target, max_step: float, intervals_left: int, h_min: float,
                     h_max: float) -> np.ndarray:
    """Clip the next altitude to the altitude band (p01p) and to what keeps ``target`` reachable (p01o)."""
    if intervals_left <= 0:
        return np.broadcast_to(np.asarray(target, dtype=float), np.shape(proposed)).copy()
    reach = intervals_left * max_step
    lo = np.maximum(h_min, np.asarray(target) - reach)
    hi = np.minimum(h_max, np.asarray(target) + reach)
    return np.clip(proposed, lo, np.maximum(lo, hi))


def cap_power(requested, spent, budget_total):
    """Cap a slot's power so the running sum never exceeds the total budget ``N * P_ave`` (p01b, p01f)."""
    return np.minimum(requested, np.maximum(budget_total - spent, 0.0))
