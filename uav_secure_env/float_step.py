"""The single environment's step on Python floats: the float fast path beside the transition (issue #22).

:mod:`uav_secure_env.transition` is the environment's step, written once on arrays (numpy, JAX). One environment
stepped through it pays numpy's per-call cost on every one-element array: an episode takes 12x the time of this
module's in the default configuration and 14x in the generalist's (``python benchmarks/float_fast_paths.py``: the
float step saves 91 % and 93 % of the episode), so :class:`~uav_secure_env.env.DualUAVSecureEnv` steps with
:func:`step` and :func:`observe` here: the same pipeline (residual, decode, power caps, interference limit,
rates, penalties, move, keep-apart, energy, R_min, reward) and the same formulas (:mod:`~uav_secure_env.physics`,
:mod:`~uav_secure_env.core`, :mod:`~uav_secure_env.budgets`, evaluated on floats through
:data:`uav_secure_env.xp.scalar`), on an explicit :class:`Geometry` and :class:`State`.

Three formulas have a float form of their own here (below :func:`observe`), each checked against the array formula
bit for bit by ``tests/test_float_step.py``, as the whole step is against the transition (the shares are of the
generalist's episode with the general formula in its place, ``benchmarks/float_fast_paths.py``):

* :func:`project_horizontal_energy`, the budget projection's line search with one branch per ``where`` and its
  power evaluations (:func:`horizontal_power`) with the rotor's constant products taken once: 32 %;
* :func:`move`, U's and J's move with the endpoint and band projections' common cases as conditionals: 2-7 %;
* :func:`residual_action`, on a list rather than a 13-entry numpy vector: 15 %.

The last two are under the 20 % that would earn each a place by itself; they are kept because without them the
single environment's episode would be about a fifth slower than before this module existed (valgrind's instruction
counts against commit cd4387e: +2.1 % in the default configuration with them, +6.4 % without ``move``), and the
issue's other rule is no slower than that, within 5 %. Everything else runs the general formulas on floats (their
float shortcuts in ``actions`` and ``budgets`` are gone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import actions, budgets, core, physics
from .config import EnvConfig, gd_order
from .scenario import Scenario

__all__ = ["Geometry", "State", "geometry", "initial_state", "step", "observe", "move", "residual_action",
           "project_horizontal_energy", "horizontal_power"]


@dataclass(frozen=True, slots=True)
class Geometry:
    """A scenario's per-slot and per-GD data as Python floats (numpy scalars cost about 10x more per entry):
    E's track ``e`` (N triples), the GDs ``gd`` and their gains to P ``gain``, P ``pu``, E's channel table
    ``e_channel`` ``[N][K]`` triples, the slot-only observation entries ``slot_obs``, the GDs in the observation's
    order ``order``, under ``residual_to`` the heuristic's ``base`` (its action rows, U's and J's positions) and, under
    ``observe_scenario``, the observation's ``gd_present`` and ``scenario`` entries ``features``."""

    c: core.StepConstants
    e: list
    gd: list
    gain: list
    pu: tuple
    e_channel: list
    slot_obs: list
    order: list
    base: tuple | None
    features: tuple | None = None


@dataclass(slots=True)
class State:
    """Where one environment is: ``slot`` (slots played), U's and J's positions ``u``, ``j`` (lists of 3), the
    propulsion energy spent ``energy`` (U hor, U ver, J hor, J ver, W x intervals), the transmit energy ``spent``
    (GDs, J) and each GD's summed secrecy SE ``gd_sse``."""

    slot: int
    u: list
    j: list
    energy: list
    spent: list
    gd_sse: list


def geometry(s: Scenario, c: core.StepConstants, config: EnvConfig, base: core.ResidualBase | None) -> Geometry:
    """``s``'s :class:`Geometry` under ``config``, with its :class:`~uav_secure_env.core.StepConstants` ``c`` and its
    :func:`~uav_secure_env.core.residual_base` ``base``."""
    e = [tuple(p) for p in s.e_track.tolist()]
    table = physics.eavesdropper_channel_table(c.channel, s.e_track, s.gd_xy)  # [3, N, K]
    n_slots, scale = s.n_slots, config.position_scale_m
    e_obs = [(p[0] / scale, p[1] / scale, (p[2] - c.z_mid) / c.z_half) for p in e]
    slot_obs = [((n_slots - 1 - n) / (n_slots - 1), *e_obs[n], *e_obs[min(n + 1, n_slots - 1)])
                for n in range(n_slots)]
    gd = [tuple(p) for p in s.gd_xy.tolist()]
    floats = None
    if base is not None:
        floats = (base.fixed.tolist(), [tuple(p) for p in base.u.tolist()], [tuple(p) for p in base.j.tolist()])
    return Geometry(c=c, e=e, gd=gd, gain=s.gd_pu_mean_gain.tolist(), pu=tuple(s.pu_xy.tolist()),
                    e_channel=[[tuple(v) for v in per_slot] for per_slot in np.moveaxis(table, 0, -1).tolist()],
                    slot_obs=slot_obs, order=gd_order(gd, config.gd_order), base=floats,
                    features=(tuple([1.0] * s.n_gds + core.scenario_features(s).tolist()) if config.observe_scenario
                              else None))


def initial_state(g: Geometry) -> State:
    c = g.c
    return State(slot=0, u=c.u_start, j=c.j_start, energy=[0.0] * 4, spent=[0.0, 0.0], gd_sse=[0.0] * len(g.gd))


def step(g: Geometry, cfg: EnvConfig, state: State, a: list):
    """Slot ``state.slot + 1``: ``(next state, reward, terminated, info, (p_gd, p_j, k))``; ``a`` is the action as a
    list of floats clipped to [-1, 1] (:func:`~uav_secure_env.env.validated_action`), ``info`` the environment's."""
    c = g.c
    n_slots, n = c.n_slots, state.slot
    if g.base is not None:  # residual_to: a correction to the heuristic's action
        following = min(n + 1, n_slots - 1)
        fixed, base_u, base_j = g.base
        a = residual_action(c, a, fixed[n], state.u, state.j, base_u[following], base_j[following])
    vux, vuy, vuz = actions.decode_velocity(a[0], a[1], a[2], c.v_xy_max, c.v_z_max)
    vjx, vjy, vjz = actions.decode_velocity(a[3], a[4], a[5], c.v_xy_max, c.v_z_max)
    scores = a[actions.IDX_SCHEDULE:]
    best = scores.index(max(scores))  # the first maximum, as np.argmax
    k = -1 if best == len(g.gd) else g.order[best]  # scores follow config.gd_order
    spent = state.spent
    p_gd = actions.cap_power(actions.decode_power(a[actions.IDX_P_GD], c.p_gd_max), spent[0], c.power_totals[0])
    p_gd = p_gd if k >= 0 else 0.0
    p_j = actions.cap_power(actions.decode_power(a[actions.IDX_P_J], c.p_j_max), spent[1], c.power_totals[1])
    u, j, e_now = state.u, state.j, g.e[n]
    w = g.gd[max(k, 0)]
    enforce = cfg.enforce_budgets
    if enforce:
        p_gd, p_j = core.enforce_interference(c, p_gd, p_j, j[0], j[1], j[2], g.pu[0], g.pu[1], g.gain[max(k, 0)])
    rate_u, rate_u_exp, rate_e, sse, sse_exact, interference = physics.slot_kernel(
        c.channel, u[0], u[1], u[2], j[0], j[1], j[2], e_now[0], e_now[1], e_now[2], w[0], w[1],
        g.gain[max(k, 0)], g.pu[0], g.pu[1], p_gd, p_j, k >= 0, g.e_channel[n][max(k, 0)])
    penalty_it = core.penalty_it(c, cfg, interference)
    penalty_dist = core.penalty_distance(c, cfg, u, j, e_now)
    # slot n's outcome, then the move to slot n + 1
    gd_sse = state.gd_sse
    if k >= 0:
        gd_sse = list(gd_sse)
        gd_sse[k] += sse
    powers = (0.0, 0.0, 0.0, 0.0)
    u_next, j_next = u, j
    if n < n_slots - 1:
        left = n_slots - 2 - n
        spent_e = state.energy
        *u_next, p_hor_u, p_ver_u = move(c, c.u_end, c.rotor_u, c.weight_u, c.v_star_u, u, vux, vuy, vuz, left,
                                         core.energy_left(c, spent_e, "u") if enforce else None)
        *j_next, p_hor_j, p_ver_j = move(c, c.j_end, c.rotor_j, c.weight_j, c.v_star_j, j, vjx, vjy, vjz, left,
                                         core.energy_left(c, spent_e, "j") if enforce else None)
        if enforce and c.d_min > 0.0:
            u_next[2], j_next[2] = core.keep_apart(c, u, j, u_next, j_next, g.e[n + 1], left, spent_e)
            p_ver_u = c.weight_u * max((u_next[2] - u[2]) / c.slot_s, 0.0)  # as move_towards computes it
            p_ver_j = c.weight_j * max((j_next[2] - j[2]) / c.slot_s, 0.0)
        powers = (p_hor_u, p_ver_u, p_hor_j, p_ver_j)
    growth = 0.0
    before = state.energy
    energy = [before[0] + powers[0], before[1] + powers[1], before[2] + powers[2], before[3] + powers[3]]
    for i in range(4):
        if energy[i] > c.energy_allowed[i]:  # spending only grows: otherwise no overrun before or after
            growth += core.energy_overrun_growth(before[i], energy[i], c.energy_allowed[i], c.energy_totals[i],
                                                 c.energy_norm[i])
    penalty_energy = cfg.energy_penalty * growth
    terminated = n + 1 >= n_slots
    penalty_rmin = 0.0
    if terminated and c.r_min > 0.0:
        penalty_rmin = cfg.rmin_penalty * sum(core.rmin_shortfall(c, x / n_slots) for x in gd_sse)
    reward_sse = sse / n_slots
    reward = reward_sse - penalty_it - penalty_dist - penalty_energy - penalty_rmin
    info = {"slot": n + 1, "sse": sse, "sse_exact": sse_exact, "rate_u": rate_u, "rate_u_expected": rate_u_exp,
            "rate_e": rate_e, "interference_w": interference, "p_hor_u_w": powers[0], "p_ver_u_w": powers[1],
            "p_hor_j_w": powers[2], "p_ver_j_w": powers[3], "p_gd_w": p_gd, "p_j_w": p_j, "scheduled": k,
            "reward_sse": reward_sse, "penalty_it": penalty_it, "penalty_distance": penalty_dist,
            "penalty_energy": penalty_energy, "penalty_rmin": penalty_rmin}
    new = State(slot=n + 1, u=u_next, j=j_next, energy=energy, spent=[spent[0] + p_gd, spent[1] + p_j],
                gd_sse=gd_sse)
    return new, reward, terminated, info, (p_gd, p_j, k)


def observe(g: Geometry, cfg: EnvConfig, state: State) -> np.ndarray:
    """The observation (float32) of ``state``: :func:`~uav_secure_env.transition.observe`'s entries."""
    c = g.c
    n_slots = c.n_slots
    n = min(state.slot, n_slots - 1)
    scale = cfg.position_scale_m
    z_mid, z_half = c.z_mid, c.z_half
    u, j = state.u, state.j
    time_left, *e_now_next = g.slot_obs[n]
    obs = [time_left, u[0] / scale, u[1] / scale, (u[2] - z_mid) / z_half, j[0] / scale, j[1] / scale,
           (j[2] - z_mid) / z_half, *e_now_next]
    gd = g.gd
    for i in g.order:
        obs += ((u[0] - gd[i][0]) / scale, (u[1] - gd[i][1]) / scale)
    obs += ((j[0] - g.pu[0]) / scale, (j[1] - g.pu[1]) / scale)
    # clipped fractions, with conditionals in place of function calls (this runs every step)
    for e, norm in zip(state.energy, c.energy_norm):
        x = 1.0 - e / norm
        obs.append(-1.0 if x < -1.0 else (1.0 if x > 1.0 else x))
    for p, total in zip(state.spent, c.power_totals):
        x = 1.0 - p / total if total > 0 else 0.0
        obs.append(0.0 if x < 0.0 else (1.0 if x > 1.0 else x))
    target = n_slots * c.r_min
    sse = state.gd_sse
    for i in g.order:
        x = sse[i] / target if target > 0 else 1.0
        obs.append(1.0 if x > 1.0 else x)
    if g.base is not None:  # the heuristic's next move and its powers (residual_to)
        (fixed, base_u, base_j), following = g.base, min(n + 1, n_slots - 1)
        for pos, wp in ((u, base_u[following]), (j, base_j[following])):
            obs += ((wp[0] - pos[0]) / scale, (wp[1] - pos[1]) / scale, (wp[2] - pos[2]) / z_half)
        obs += (fixed[n][actions.IDX_P_GD], fixed[n][actions.IDX_P_J])
    if g.features is not None:  # observe_scenario
        obs += g.features
    return np.array(obs, dtype=np.float32)


# ---------------------------------------------------------------------- the formulas' float forms
def move(c: core.StepConstants, target, rotor, weight, v_star, pos, vx, vy, vz, intervals_left, energy_left=None):
    """:func:`~uav_secure_env.core.move_towards` on floats, ``[x', y', z', P_hor, P_ver]``: the endpoint and band
    projections' common cases (inside the reachable disc, a plain clamp) with conditionals, the rest by the general
    formulas; the same floats."""
    x, y, z = pos
    dt = c.slot_s
    tx, ty, tz = target
    max_step = c.v_xy_max * dt
    nx, ny = x + vx * dt, y + vy * dt
    if intervals_left <= 0:
        nx, ny = tx, ty
    else:
        ex, ey = nx - tx, ny - ty
        radius = intervals_left * max_step
        if ex * ex + ey * ey > radius * radius:
            nx, ny = actions.project_horizontal_xy(x, y, nx, ny, tx, ty, max_step, intervals_left)
    nz = z + vz * dt
    if energy_left is not None:
        hor_left, ver_left = energy_left
        nx, ny = project_horizontal_energy(x, y, nx, ny, tx, ty, hor_left, intervals_left, dt, rotor, v_star)
        low, high = budgets.vertical_energy_interval(z, tz, ver_left, weight, dt)
        nz = high if high < (low if low > nz else nz) else (low if low > nz else nz)
    if intervals_left <= 0:
        nz = tz
    else:
        reach = intervals_left * (c.v_z_max * dt)  # as project_vertical(nz, tz, c.v_z_max * dt, ...)
        lo, hi = tz - reach, tz + reach
        lo, hi = (lo if lo > c.h_min else c.h_min), (hi if hi < c.h_max else c.h_max)
        hi = hi if hi > lo else lo
        nz = lo if nz < lo else (hi if nz > hi else nz)
    dx, dy = nx - x, ny - y
    p_hor = horizontal_power(rotor)(math.sqrt(dx * dx + dy * dy) / dt)
    p_ver = weight * max((nz - z) / dt, 0.0)
    return [nx, ny, nz, p_hor, p_ver]


def residual_action(c: core.StepConstants, action: list, fixed: list, u, j, u_target, j_target) -> list:
    """:func:`~uav_secure_env.core.residual_action` on lists of floats: the same operations in the same order, so
    the same floats."""
    dt = c.slot_s
    scale = (c.v_xy_max * dt, c.v_xy_max * dt, c.v_z_max * dt)
    out = [a + f for a, f in zip(action, fixed)]
    for i in range(3):
        out[i] += (u_target[i] - u[i]) / scale[i]
        out[3 + i] += (j_target[i] - j[i]) / scale[i]
    head = [1.0 if x > 1.0 else (-1.0 if x < -1.0 else x) for x in out[:actions.IDX_SCHEDULE]]
    return head + [x / 1.5 for x in out[actions.IDX_SCHEDULE:]]


@lru_cache(maxsize=64)
def horizontal_power(rotor: tuple[float, ...]):
    """``v -> P_hor(v)`` (:func:`~uav_secure_env.physics.propulsion_power_horizontal`'s formula, operation for
    operation) on floats for rotor constants in ``StepConstants.rotor_u``'s order, with the products of constants
    taken once: :func:`project_horizontal_energy`'s cost evaluations and :func:`move`'s power."""
    p0, p1, tip_speed, induced_velocity, fuselage_drag_ratio, air_density, rotor_solidity, disc_area = rotor
    two_v0_sq = 2.0 * induced_velocity * induced_velocity
    tip_sq = tip_speed * tip_speed
    drag = 0.5 * fuselage_drag_ratio * air_density * rotor_solidity * disc_area
    sqrt = math.sqrt

    def power(v: float) -> float:
        x = v * v / two_v0_sq
        return p0 * (1.0 + 3.0 * v * v / tip_sq) + drag * v * v * v + p1 * sqrt(1.0 / (sqrt(1.0 + x * x) + x))

    return power


def project_horizontal_energy(cx, cy, px, py, tx, ty, energy_left, intervals_left, slot_s, rotor, v_star):
    """:func:`~uav_secure_env.budgets.project_horizontal_energy` on floats: the same operations in the same order,
    with each ``where`` taking only its branch, ``energy_to_go``'s branch chosen once (``intervals_left`` is fixed)
    and the proposal's cost computed once."""
    if intervals_left <= 0:
        return px, py
    power = horizontal_power(rotor)
    sqrt = math.sqrt
    m = intervals_left  # energy_to_go's max(intervals, 1), with intervals_left >= 1 here
    m_dt = m * slot_s
    last_move = intervals_left == 1

    def cost(x, y):
        mx, my = x - cx, y - cy
        gx, gy = tx - x, ty - y
        go = sqrt(gx * gx + gy * gy)
        if last_move:
            to_go = power(go / slot_s)
        else:
            v = go / m_dt
            to_go = m * power(v_star if v_star > v else v)
        return power(sqrt(mx * mx + my * my) / slot_s) + to_go

    f_lo = cost(px, py) - energy_left
    if not f_lo > 0.0:
        return px, py
    sx, sy = budgets.safe_horizontal_step(cx, cy, tx, ty, px, py, intervals_left, slot_s, v_star)
    lo, hi = 0.0 * cx, 1.0 + 0.0 * cx
    f_hi = cost(sx, sy) - energy_left
    side = 0.0 * cx
    for _ in range(budgets.FALSE_POSITION_STEPS):
        gap = f_lo - f_hi
        if gap > 0.0:
            t = lo + (hi - lo) * f_lo / (gap if gap > 1e-300 else 1e-300)
        else:
            t = (lo + hi) / 2.0
        floor, ceiling = lo + (hi - lo) * 1e-3, hi - (hi - lo) * 1e-3
        t = floor if floor > t else t
        t = ceiling if ceiling < t else t
        f = cost(px + t * (sx - px), py + t * (sy - py)) - energy_left
        if f <= 0.0:
            if side < 0.0:
                f_lo = f_lo / 2.0
            f_hi, side, hi = f, -1.0, t
        else:
            if side > 0.0:
                f_hi = f_hi / 2.0
            f_lo, side, lo = f, 1.0, t
    if hi >= 1.0:
        return sx, sy
    return px + hi * (sx - px), py + hi * (sy - py)
