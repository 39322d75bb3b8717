"""A candidate's plan on given tracks, its rank, the SE schedule and the power fill, as JAX array programs.

The searched tour (:mod:`uav_secure_env.tour_search`) turns each of U's candidate tracks into a plan and keeps the
best; this module holds those steps for :func:`jax.jit` and :func:`jax.vmap` over the candidates, the scenario's
numbers traced (:class:`~uav_secure_env.compiled_search.inputs.SearchInputs`):

* :func:`climbing_plan`: :func:`uav_secure_env.policies.climbing_plan` with ``fair=True``: the nearest-GD schedule,
  the IT-safe average powers (GD power within P_K^ave and P_K^max, p01b/p01c; J's within P_J^ave and P_J^max,
  p01f/p01g; the interference at P within Gamma, IT), U's altitudes from :func:`climb_altitudes` (the keda1 rate
  bound's best altitude per slot, found by :func:`climb_peaks`' bisection) and the slots moved to the GDs short of
  R_min (p01r, :func:`rmin_schedule`);
* :func:`rate_schedule` and :func:`plan_with_schedule`: the SE schedule and the average powers on a schedule;
* :func:`rank_key`: :func:`uav_secure_env.power_fill.rank` of :func:`uav_secure_env.plan.score_plan`, as a triple
  that compares lexicographically (:func:`better`, :func:`best_index`);
* :func:`fill_powers`: :func:`uav_secure_env.power_fill.fill_powers`, the powers water-filled on the tracks.

The branch-free formulas are the numpy functions' own, made array-generic (:mod:`uav_secure_env.xp`):
:func:`~uav_secure_env.policies.nearest_gds`, :func:`~uav_secure_env.policies.average_powers_of`,
:func:`~uav_secure_env.plan.propulsion_profile_of`, :func:`~uav_secure_env.plan.tolerance` and the physics
(:func:`~uav_secure_env.physics.slot_kernel` for :func:`~uav_secure_env.physics.slot_outcome`). The functions with
data-dependent loops or branches are mirrored here step by step, each naming its numpy original; their Python
loops become ``lax`` loops and their branches ``where``. One step is searched differently: the climb's best altitude,
by bisection (:func:`climb_peaks`), which finds numpy's full grid's where the rate is unimodal along it. Schedules and
feasibility agree with numpy; floats to rounding (XLA's ``exp`` and ``log1p`` and its fused multiply-adds differ
from numpy's in the last bits), so a decision on a near tie may differ (``tests/test_compiled_search_plans.py``).
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import physics
from ..plan import propulsion_profile_of, tolerance
from ..policies import CLIMB_GRID, CLIMB_PULLS, RMIN_MARGIN, average_powers_of, climb_limits, nearest_gds
from ..power_fill import _BISECTION, FILL_ROUNDS, power_grid
from .inputs import SearchInputs, channel

__all__ = ["PlanArrays", "climbing_plan", "climb_altitudes", "climb_peaks", "CLIMB_HALVINGS", "rmin_schedule",
           "rate_schedule", "plan_with_schedule", "rank_key", "better", "best_index", "fill_one_power", "fill_powers"]



class PlanArrays(NamedTuple):
    """A :class:`~uav_secure_env.plan.Plan` as JAX arrays: ``u``, ``j`` ``[N, 3]``, ``p_gd``, ``p_j`` ``[N]``,
    ``schedule`` ``[N]`` (int, -1 idle)."""

    u: jax.Array
    j: jax.Array
    p_gd: jax.Array
    p_j: jax.Array
    schedule: jax.Array


def _link(a: SearchInputs) -> dict:
    """:func:`~uav_secure_env.physics.channel_constants` of the scenario (read from ``a.channel``, which holds them)."""
    return physics.channel_constants(SimpleNamespace(**a.channel))


def _average_powers(a: SearchInputs, j, schedule, jammer_share) -> dict:
    """:func:`uav_secure_env.policies._average_powers`: ``p_gd``, ``p_j``."""
    return average_powers_of(jnp.asarray(j), jnp.asarray(schedule), jammer_share, p_gd_avg=a.p_gd_avg,
                             p_gd_max=a.p_gd_max, p_j_avg=a.p_j_avg, p_j_max=a.p_j_max, pu_xy=a.pu_xy,
                             gamma_w=a.gamma_w, gd_gain=a.gd_gain, channel=_link(a))


def _slots(a: SearchInputs, u, j, p_gd, p_j, schedule) -> tuple:
    """:func:`uav_secure_env.physics.slot_outcome`'s fields (a tuple, :func:`~uav_secure_env.physics.slot_kernel`'s)
    of slots broadcast over leading dimensions, E at its estimate."""
    u, j, k = jnp.asarray(u), jnp.asarray(j), jnp.maximum(schedule, 0)
    w, e = a.gd_xy[k], a.e_track
    return physics.slot_kernel(channel(a), u[..., 0], u[..., 1], u[..., 2], j[..., 0], j[..., 1], j[..., 2],
                               e[..., 0], e[..., 1], e[..., 2], w[..., 0], w[..., 1], a.gd_gain[k], a.pu_xy[0],
                               a.pu_xy[1], p_gd, p_j, schedule >= 0)


def _at_first_max(x, increasing, axis: int):
    """``increasing`` (broadcast to ``x``, increasing along ``axis``) at the first maximum of ``x`` along ``axis``:
    the least of its values at the maxima, ``take_along_axis(increasing, argmax(x))``, which XLA's CPU backend
    computes several times slower. ``x`` is computed once (``optimization_barrier``): recomputed in each
    reduction's fusion, a multiply-add contracted in one of them only would round differently there."""
    x = jax.lax.optimization_barrier(x)
    return jnp.where(x == x.max(axis=axis, keepdims=True), increasing, jnp.inf).min(axis=axis)


def plan_with_schedule(a: SearchInputs, plan: PlanArrays, schedule, jammer_share) -> PlanArrays:
    """:func:`uav_secure_env.policies.plan_with_schedule`: ``plan``'s tracks with ``schedule`` and the IT-safe average
    powers on it."""
    return _on_tracks(a, plan.u, plan.j, schedule, jammer_share)


def _on_tracks(a: SearchInputs, u, j, schedule, jammer_share) -> PlanArrays:
    """The plan of the tracks ``u``, ``j``, ``schedule`` and the IT-safe average powers on it."""
    powers = _average_powers(a, j, schedule, jammer_share)
    return PlanArrays(u, j, powers["p_gd"], powers["p_j"], schedule)


def climbing_plan(a: SearchInputs, u, j, jammer_share) -> PlanArrays:
    """:func:`uav_secure_env.policies.climbing_plan` with ``fair=True`` on U's horizontal track ``u`` and J's ``j``
    (``[N, 3]``): the nearest-GD schedule, U's altitudes from :func:`climb_altitudes`, then :func:`rmin_schedule` and
    the IT-safe average powers on it."""
    u, j = jnp.asarray(u), jnp.asarray(j)
    schedule = nearest_gds(a.gd_xy, u)
    u = u.at[:, 2].set(climb_altitudes(a, u, j, schedule, _average_powers(a, j, schedule, jammer_share)["p_gd"]))
    return _on_tracks(a, u, j, rmin_schedule(a, u, j, schedule, jammer_share), jammer_share)


def climb_altitudes(a: SearchInputs, u, j, schedule, p_gd):
    """:func:`uav_secure_env.policies.climb_altitudes` (its default grid and clearance): U's ``[N]`` altitudes.

    The four pulls' profiles are computed at once; the first pull whose floors stay below the ceilings and whose
    climb fits the vertical budget (p01e) gives the altitudes, unless an earlier one's floors broke a ceiling (then,
    as where none fits, the straight line ``u[:, 2]``)."""
    line = u[:, 2]
    target, ceiling, floor = _climb_bounds(a, u, j, schedule, p_gd)
    pulls = jnp.asarray(CLIMB_PULLS)[:, None]
    wanted = jnp.maximum(jnp.minimum(line + pulls * (target - line), ceiling), floor)
    z = _lower_envelope(wanted.at[:, 0].set(line[0]).at[:, -1].set(line[-1]), a.v_z_max * a.slot_s)
    broken = jnp.any(z > ceiling + 1e-9, axis=1)
    climb = physics.propulsion_power_vertical(jnp.diff(z, axis=1) / a.slot_s, weight=a.u_weight).sum(axis=1)
    fits = climb <= a.u_ver_budget * (1.0 - 1e-6) * (len(line) - 1)
    first = jnp.argmax(broken | fits)
    return jnp.where(fits[first] & ~broken[first], z[first], line)


def _climb_bounds(a: SearchInputs, u, j, schedule, p_gd) -> tuple:
    """:func:`~uav_secure_env.policies.climb_altitudes`' targets (the keda1 bound's best altitude on the grid),
    ceilings (near J and E's estimate, p01q) and floors (the start and end altitudes reachable, p01m), ``[N]``."""
    line = u[:, 2]
    k = jnp.maximum(schedule, 0)
    d = jnp.hypot(u[:, 0] - a.gd_xy[k, 0], u[:, 1] - a.gd_xy[k, 1])
    altitudes = jnp.linspace(a.h_min, a.h_max, CLIMB_GRID)
    target = jnp.where((schedule >= 0) & (p_gd > 0), altitudes[climb_peaks(a, p_gd, d, altitudes)], line)
    return (target, *climb_limits(u, (j, a.e_track), a.h_min, a.h_max, a.d_min, a.v_z_max * a.slot_s))


#: :func:`climb_peaks`' halvings: enough to close a bracket of :data:`~uav_secure_env.policies.CLIMB_GRID` points.
CLIMB_HALVINGS = int(np.ceil(np.log2(CLIMB_GRID)))


def climb_peaks(a: SearchInputs, p_gd, d, altitudes):
    """``[N]`` each slot's index into ``altitudes`` (the climb's grid, rising) of the first maximum of the keda1 rate
    bound at the GD's power ``p_gd`` and horizontal distance ``d`` (``[N]``): numpy's ``argmax`` over the grid, found
    by bisection on the sign of the rate's next difference (:data:`CLIMB_HALVINGS` halvings of every slot's bracket,
    two rates a slot each; the full grid's 121 rates a slot were a sixth to a fifth of the whole search,
    ``benchmarks/session20/search_floor.py``).

    The two agree where the rate is unimodal along the grid, rising then falling (``P^L`` rises with the elevation,
    the LoS gain falls with the distance): ``tests/test_compiled_search_plans.py`` checks it over ranges wider than
    the wide distribution's, and ``benchmarks/session19/climb_unimodal.py`` on every slot the numpy search climbs on
    561 scenarios (400,840 slots, unimodal on all)."""
    c = a.channel

    def rate(index):
        return physics.rate_gd_to_u_lower_bound(p_gd, d, altitudes[index], rho0=c["rho0"], alpha_los=c["alpha_los"],
                                                plos_a=c["plos_a"], plos_b=c["plos_b"], noise_power=c["noise_power"])

    last = altitudes.shape[0] - 1

    def halve(_, bracket):
        low, high = bracket
        mid = (low + high) // 2
        rising = rate(mid) < rate(jnp.minimum(mid + 1, last))  # the first maximum lies beyond mid
        return jnp.where(rising, mid + 1, low), jnp.where(rising, high, mid)

    start = (jnp.zeros(d.shape, int), jnp.full(d.shape, last))
    return jax.lax.fori_loop(0, CLIMB_HALVINGS, halve, start)[0]


def _lower_envelope(wanted, step):
    """``[..., N]``: :func:`~uav_secure_env.policies.climb_altitudes`' two passes over ``wanted`` (``z_i = min(z_i,
    z_{i-1} + step)`` forward, then ``min(z_i, z_{i+1} + step)`` backward), as ``lax.scan`` s: the same floats."""
    def down(previous, w):
        z = jnp.minimum(w, previous + step)
        return z, z

    columns = jnp.moveaxis(wanted, -1, 0)
    _, forward = jax.lax.scan(down, columns[0], columns[1:])
    forward = jnp.concatenate([columns[:1], forward])
    _, backward = jax.lax.scan(down, forward[-1], forward[:-1], reverse=True)
    return jnp.moveaxis(jnp.concatenate([backward, forward[-1:]]), 0, -1)


def _sse_table(a: SearchInputs, u, j, jammer_share):
    """:func:`uav_secure_env.policies._sse_table`: ``[N, K]`` each GD's secrecy SE in each slot were it scheduled
    there at the IT-safe average powers."""
    every = jnp.broadcast_to(jnp.arange(a.gd_xy.shape[0])[:, None], (a.gd_xy.shape[0], len(u)))  # [K, N]
    powers = _average_powers(a, j, every, jammer_share)
    return _slots(a, u, j, powers["p_gd"], powers["p_j"], every)[3].T


def rmin_schedule(a: SearchInputs, u, j, schedule, jammer_share):
    """:func:`uav_secure_env.policies.rmin_schedule`: ``schedule`` with slots moved to the GDs short of R_min."""
    return _repair_r_min(a, _sse_table(a, u, j, jammer_share), schedule)


def rate_schedule(a: SearchInputs, u, j, jammer_share):
    """:func:`uav_secure_env.policies.rate_schedule`: each slot the GD of most secrecy SE, then the R_min repair."""
    table = _sse_table(a, u, j, jammer_share)
    return _repair_r_min(a, table, jnp.argmax(table, axis=1))


def _repair_r_min(a: SearchInputs, table, schedule):
    """:func:`uav_secure_env.policies._repair_r_min` on the SE table: its at most N K moves as a ``lax.while_loop``
    that stops where numpy's loop breaks (no GD short, or none can take a slot)."""
    n, k = table.shape
    target = n * a.r_min * (1.0 + RMIN_MARGIN)
    rows = jnp.arange(n)

    def move(state):
        count, sched, _ = state
        gd = jnp.maximum(sched, 0)
        present = jnp.where(sched >= 0, table[rows, gd], 0.0)
        totals = jnp.zeros(k, table.dtype).at[gd].add(jnp.where(sched >= 0, present, 0.0))  # np.bincount's
        short = totals < target
        g = jnp.argmin(jnp.where(short, totals - target, jnp.inf))
        keeps = (sched < 0) | (totals[gd] - present >= target)  # the slot's GD stays above
        ok = keeps & (sched != g) & (table[:, g] > 0)
        cost = jnp.where(ok, present / jnp.where(ok, table[:, g], 1.0), jnp.inf)
        go = jnp.any(short) & jnp.any(ok)
        return count + 1, jnp.where(go & (rows == jnp.argmin(cost)), g, sched), go

    state = (0, jnp.asarray(schedule), jnp.asarray(True))
    return jax.lax.while_loop(lambda s: (s[0] < n * k) & s[2], move, state)[1]


def rank_key(a: SearchInputs, plan: PlanArrays) -> tuple:
    """:func:`uav_secure_env.power_fill.rank` of :func:`uav_secure_env.plan.score_plan` as ``(infeasible, excess,
    -ASSE)`` JAX scalars: ``infeasible`` 1 where a constraint of P1 is broken beyond :func:`~uav_secure_env.plan.
    tolerance`, ``excess`` the broken ones' violations summed in ``score_plan``'s order (0 for a feasible plan), so
    that the triples compare as numpy's keys do (:func:`better`)."""
    out = _slots(a, plan.u, plan.j, plan.p_gd, plan.p_j, plan.schedule)
    excess, infeasible = 0.0, False
    for sense, value, limit, kind in _constraints(a, plan, out[3], out[5]):
        slack = limit - value if sense == "<=" else value - limit
        broken = slack < -tolerance(limit, kind)
        excess, infeasible = excess + jnp.where(broken, -slack, 0.0), infeasible | broken
    return jnp.asarray(infeasible).astype(int), excess, -out[3].mean()


def _constraints(a: SearchInputs, plan: PlanArrays, sse, interference) -> list:
    """:func:`uav_secure_env.plan.score_plan`'s constraints, in its order, as ``(sense, value, limit, kind)``."""
    c = []
    for pos, start, end, rotor, weight, budgets in (
            (plan.u, a.u_start, a.u_end, a.u_rotor, a.u_weight, (a.u_hor_budget, a.u_ver_budget)),
            (plan.j, a.j_start, a.j_end, a.j_rotor, a.j_weight, (a.j_hor_budget, a.j_ver_budget))):
        step = jnp.diff(pos, axis=0)
        hor, ver = propulsion_profile_of(pos, a.slot_s, rotor, weight)
        c += [("<=", jnp.hypot(step[:, 0], step[:, 1]).max() / a.slot_s, a.v_xy_max, "speed"),
              ("<=", jnp.abs(step[:, 2]).max() / a.slot_s, a.v_z_max, "speed"),
              (">=", pos[:, 2].min(), a.h_min, "length"), ("<=", pos[:, 2].max(), a.h_max, "length"),
              ("<=", jnp.linalg.norm(pos[0] - start), 0.0, "length"),
              ("<=", jnp.linalg.norm(pos[-1] - end), 0.0, "length"),
              ("<=", hor.mean(), budgets[0], "propulsion"), ("<=", ver.mean(), budgets[1], "propulsion")]
    for pa, pb in ((plan.u, plan.j), (plan.u, a.e_track), (plan.j, a.e_track)):
        c.append((">=", jnp.linalg.norm(pa - pb, axis=1).min(), a.d_min, "length"))
    p_gd = jnp.where(plan.schedule >= 0, plan.p_gd, 0.0)
    onehot = plan.schedule[:, None] == jnp.arange(a.gd_xy.shape[0])[None, :]
    gd_sse = (onehot * sse[:, None]).sum(axis=0) / len(sse)
    return c + [("<=", p_gd.mean(), a.p_gd_avg, "power"), ("<=", p_gd.max(), a.p_gd_max, "power"),
                (">=", p_gd.min(), 0.0, "power"), ("<=", plan.p_j.mean(), a.p_j_avg, "power"),
                ("<=", plan.p_j.max(), a.p_j_max, "power"), (">=", plan.p_j.min(), 0.0, "power"),
                ("<=", interference.max(), a.gamma_w, "interference"), (">=", gd_sse.min(), a.r_min, "rate")]


def better(key_a: tuple, key_b: tuple):
    """Whether the :func:`rank_key` ``key_a`` ranks strictly before ``key_b`` (Python's ``key_a < key_b``)."""
    (ia, ea, na), (ib, eb, nb) = key_a, key_b
    return (ia < ib) | ((ia == ib) & ((ea < eb) | ((ea == eb) & (na < nb))))


def best_index(keys: tuple):
    """The index of the best of ``[C]`` :func:`rank_key` s (``keys``, a triple of ``[C]`` arrays, as :func:`jax.vmap`
    gives them): the lexicographic least, the first of equals (a stable sort on the rank, then the index)."""
    infeasible, excess, neg_asse = jax.lax.optimization_barrier(keys)  # each compared with its own minimum
    tied = infeasible == infeasible.min()
    excess = jnp.where(tied, excess, jnp.inf)
    tied &= excess == excess.min()
    return jnp.argmin(jnp.where(tied, neg_asse, jnp.inf))


def fill_one_power(a: SearchInputs, plan: PlanArrays, which: str) -> PlanArrays:
    """:func:`uav_secure_env.power_fill.fill_one_power`: ``plan`` with the GD powers (``which="gd"``) or J's
    (``"j"``) water-filled on its tracks and schedule, the other kept."""
    n = len(plan.schedule)
    active = plan.schedule >= 0
    j = plan.j
    jam_gain = physics.jammer_interference_at_pu(1.0, jnp.hypot(j[:, 0] - a.pu_xy[0], j[:, 1] - a.pu_xy[1]), j[:, 2],
                                                 **_link(a))
    gd_gain = a.gd_gain[jnp.maximum(plan.schedule, 0)]
    grid = power_grid(which, active, plan.p_gd, plan.p_j, jam_gain, gd_gain, a.gamma_w,
                      a.p_gd_max if which == "gd" else a.p_j_max)
    if which == "gd":
        sse = _slots(a, plan.u, j, grid, plan.p_j, plan.schedule)[3]
        budget = n * a.p_gd_avg
    else:
        sse = _slots(a, plan.u, j, plan.p_gd, grid, plan.schedule)[3]
        budget = n * a.p_j_avg
    power = _water_fill(grid, sse, budget * (1.0 - 1e-9))
    return plan._replace(**{"p_gd" if which == "gd" else "p_j": power})


def _water_fill(grid, sse, budget):
    """:func:`~uav_secure_env.power_fill.fill_one_power`'s allocation on the ``[FILL_GRID, N]`` ``grid`` of powers and
    their SE ``sse``: the price 0's where it keeps the ``budget``; else the price bracket grown by fours from 1 until
    it does (a ``lax.while_loop``), bisected :data:`~uav_secure_env.power_fill._BISECTION` times, at its high end."""
    def allocation(price):
        return _at_first_max(sse - price * grid, grid, axis=0)  # the grid rises along axis 0

    def over(price):
        return allocation(price).sum() > budget

    def bisect(_, bracket):
        low, high = bracket
        mid = 0.5 * (low + high)
        above = over(mid)
        return jnp.where(above, mid, low), jnp.where(above, high, mid)

    binds = over(0.0)
    high = jax.lax.while_loop(lambda h: binds & over(h), lambda h: h * 4.0, jnp.asarray(1.0, grid.dtype))
    _, high = jax.lax.fori_loop(0, _BISECTION, bisect, (jnp.zeros_like(high), high))
    return jnp.where(binds, allocation(high), allocation(0.0))


def fill_powers(a: SearchInputs, plan: PlanArrays) -> PlanArrays:
    """:func:`uav_secure_env.power_fill.fill_powers`: ``plan`` after :data:`~uav_secure_env.power_fill.FILL_ROUNDS`
    of :func:`fill_one_power`, each kept only where :func:`rank_key` is strictly better. The rounds are a
    ``lax.scan`` whose step fills the round's power (a ``lax.cond`` on it): each fill compiled once."""
    def step(carry, fills_j):
        best, best_key = carry
        candidate = jax.lax.cond(fills_j, lambda p: fill_one_power(a, p, "j"), lambda p: fill_one_power(a, p, "gd"),
                                 best)
        key = rank_key(a, candidate)
        keep = better(key, best_key)
        return jax.tree.map(lambda c, b: jnp.where(keep, c, b), (candidate, key), carry), None

    rounds = jnp.asarray([which == "j" for which in FILL_ROUNDS])
    return jax.lax.scan(step, (plan, rank_key(a, plan)), rounds)[0][0]
