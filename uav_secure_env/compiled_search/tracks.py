"""U's and J's candidate tracks of the searched tour as JAX array programs, the scenario traced data
(:class:`~.inputs.SearchInputs`): one compilation per shape (N, and K or a tour's waypoint count) serves every
scenario.

Each function mirrors a numpy one step by step, its values equal up to float rounding and its yes/no answers (a
tour that fits, a pursuit that exists) the same: :func:`tour_track` and :func:`pulled_tour_track`
(:func:`uav_secure_env.policies.tour_track` and the pulls of :func:`uav_secure_env.tour_search.u_tracks`),
:func:`cruise_track` (:func:`uav_secure_env.policies.cruise_track`) and :func:`jammer_chase_tracks`
(:func:`uav_secure_env.tour_search.jammer_chase_tracks`). Where numpy tries candidates in turn and keeps the first
that fits, here every candidate is evaluated at once (``vmap``) and the first that fits is picked (a tour's track is
built only for the loiter totals that pass the checks before it, in turn: a ``while`` that nearly always stops at
the first); numpy's loops of data-dependent length are loops of their longest length whose surplus steps change
nothing. The formulas are
numpy's own, called on JAX arrays: the propulsion powers (:mod:`uav_secure_env.physics`), the kinematic projections
(:mod:`uav_secure_env.actions`), :func:`~uav_secure_env.policies.toward_chord` and
:func:`~uav_secure_env.scenario.constant_speed_track`.

The checks are the paper's constraints as the numpy heuristics keep them: the horizontal propulsion budget (p01d)
and V_xy (p01k) on U's tours and J's pursuits, the vertical budget (p01e) on J's pursuit altitudes, which keep the
altitude band, V_z and the end altitude's reach (p01m, p01o, p01p); the altitude of U's tours is the straight line
from start to end. Call them under ``jax.jit`` (the inputs' leaves then traced) with x64 enabled, as
:mod:`~uav_secure_env.compiled_search.search` does.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .. import physics
from ..actions import project_horizontal_xy, project_vertical
from ..policies import toward_chord
from ..scenario import constant_speed_track
from ..tour_search import CHASE_CLEARANCE_M, CHASE_LEADS, ROUTE_PULLS
from .inputs import SearchInputs

__all__ = ["tour_track", "pulled_tour_track", "pulled_tour_tracks", "cruise_track", "jammer_chase_tracks"]


def _length(v):
    """``[...]`` lengths of ``[..., 2]`` vectors, ``sqrt(v . v)`` as numpy's ``_length`` and ``linalg.norm``."""
    return jnp.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


def _hypot_speeds(xy, dt):
    """``[..., N - 1]`` speeds of ``[..., N, 2]`` positions ``dt`` apart, by ``hypot`` as numpy's checks."""
    step = jnp.diff(xy, axis=-2)
    return jnp.hypot(step[..., 0], step[..., 1]) / dt


def tour_track(a: SearchInputs, waypoints, loiters):
    """U's ``[N, 3]`` loitering tour through ``waypoints`` (``[M, 2]``, already pulled) loitering where ``loiters``
    (``[M]``, one True at least), and whether numpy's has one (else the track is any finite one).

    Mirrors :func:`uav_secure_env.policies.tour_track` after its waypoints: the early return where even the route
    less a half shuttle per waypoint breaks V_xy on average, then the loop over the loiter totals from ``N - M - 2``
    down to 0, the first that passes its checks kept. Every total's legs and slots are planned at once
    (:func:`_loiter_plan`, the checks before the track is built); the tracks of those that pass are then built in
    turn until one passes the track's own check (:func:`_built_tour`), as numpy builds them (nearly always the
    first). numpy's ``travel < len(legs)`` and ``len(xy) != N`` skips never happen (the totals leave every leg a
    slot; the blocks always fill N slots)."""
    n, m = a.e_track.shape[0], waypoints.shape[0]
    n_int = n - 1
    start, end = a.u_start[:2], a.u_end[:2]
    speed_limit, _ = _u_limits(a)
    route = jnp.concatenate([start[None], waypoints, end[None]])
    shortest = _length(jnp.diff(route, axis=0)).sum() - 2.0 * _half_shuttle(a) * m
    short_enough = ~(shortest > n_int * a.slot_s * speed_limit * (1 + 1e-6))
    z = constant_speed_track(a.u_start, a.u_end, n)[:, 2]
    if n_int - m <= 0:  # static: no loiter total to try
        return jnp.column_stack([jnp.broadcast_to(start, (n, 2)), z]), jnp.asarray(False)
    totals = jnp.arange(n_int - m - 1, -1, -1)
    plans, planned = jax.vmap(_loiter_plan, in_axes=(None, None, None, 0))(a, waypoints, loiters, totals)
    xy, ok = _first_built(a, plans, planned)
    return jnp.column_stack([xy, z]), ok & short_enough


def _half_shuttle(a: SearchInputs):
    """Half a loiter's shuttle (m): U's least-power speed times half a slot."""
    return 0.5 * a.u_v_least * a.slot_s


def _u_limits(a: SearchInputs):
    """The speed and power limits of numpy's tour checks: V_xy less 1e-9 of it (p01k), U's horizontal budget less
    1e-6 of it (p01d)."""
    return a.v_xy_max * (1 - 1e-9), a.u_hor_budget * (1 - 1e-6)


def _loiter_plan(a: SearchInputs, waypoints, loiters, loiter_total):
    """One pass of :func:`uav_secure_env.policies.tour_track`'s loop up to the track: ``loiter_total`` loitering
    intervals split evenly over the loitering waypoints (the first ones one more), the legs and their slots, and
    whether they pass the checks before the track is built (the legs' mean speed, then their speeds and the mean
    power, with numpy's 1e-6 of room). The plan: the loiter counts, the legs' slots, the shuttle ends and the legs'
    starts and ends."""
    n_int = a.e_track.shape[0] - 1
    rotor = a.u_rotor
    speed_limit, power_limit = _u_limits(a)
    count = loiters.sum()
    base, extra = loiter_total // count, loiter_total % count
    per_gd = jnp.where(loiters, base + (jnp.cumsum(loiters) - 1 < extra), 0)
    shuttle_a, shuttle_b, leg_from, leg_to = _tour_legs(a.u_start[:2], a.u_end[:2], waypoints, _half_shuttle(a),
                                                        per_gd % 2 == 1)
    lengths = _length(leg_to - leg_from)
    total_length = lengths.sum()
    travel = n_int - loiter_total
    mean_fits = ~(total_length / (travel * a.slot_s) > speed_limit * (1 + 1e-6))
    slots = _leg_slots(lengths, total_length, travel)
    leg_speed = lengths / (slots * a.slot_s)
    p_loiter = physics.propulsion_power_horizontal(a.u_v_least, **rotor)
    mean_power = (loiter_total * p_loiter + (slots * physics.propulsion_power_horizontal(leg_speed, **rotor)).sum()
                  ) / n_int
    legs_fit = ~((leg_speed.max() > speed_limit * (1 + 1e-6)) | (mean_power > power_limit * (1 + 1e-6)))
    return (per_gd, slots, shuttle_a, shuttle_b, leg_from, leg_to), mean_fits & legs_fit


def _first_built(a: SearchInputs, plans, planned):
    """The ``[N, 2]`` tour of the first of ``plans`` (a leading axis of loiter totals) that ``planned`` passes and
    whose track passes its check, and whether there is one: numpy's loop from there, each plan's track built only
    when the ones before it have failed (a ``while`` over the planned ones)."""
    count = planned.shape[0]
    later = jnp.arange(count)

    def next_planned(i):
        ahead = planned & (later >= i)
        return jnp.where(ahead.any(), jnp.argmax(ahead), count)

    def untried(state):
        i, done, _ = state
        return (i < count) & ~done

    def build(state):
        i, _, _ = state
        xy, ok = _built_tour(a, jax.tree_util.tree_map(lambda x: x[i], plans))
        return jnp.where(ok, i, next_planned(i + 1)), ok, xy

    n = a.e_track.shape[0]
    _, done, xy = lax.while_loop(untried, build, (next_planned(0), jnp.asarray(False), jnp.zeros((n, 2))))
    return xy, done


def _built_tour(a: SearchInputs, plan):
    """A plan's ``[N, 2]`` tour (:func:`_tour_points`, its last point U's end) and whether it passes the track's
    check of :func:`uav_secure_env.policies.tour_track`: speeds within V_xy (p01k), mean power within U's
    horizontal budget (p01d)."""
    xy = _tour_points(a.e_track.shape[0], a.u_start[:2], *plan).at[-1].set(a.u_end[:2])
    speed = _hypot_speeds(xy, a.slot_s)
    power = physics.propulsion_power_horizontal(speed, **a.u_rotor).mean()
    speed_limit, power_limit = _u_limits(a)
    return xy, (speed.max() <= speed_limit) & (power <= power_limit)


def _tour_legs(start, end, waypoints, half, odd):
    """:func:`uav_secure_env.policies._tour_legs` for the loiter counts whose parities are ``odd`` (``[M]``): the
    shuttle ends ``a``, ``b`` (``[M, 2]`` each) and the ``[M + 1, 2]`` travel legs' starts and ends."""
    following = jnp.concatenate([waypoints[1:], end[None]])

    def leg(prev, stop):
        w, nxt, leaves_from_b = stop
        heading = (nxt - prev) / jnp.maximum(_length(nxt - prev), 1e-12)
        a_pt, b_pt = w - half * heading, w + half * heading
        return jnp.where(leaves_from_b, b_pt, a_pt), (a_pt, b_pt, prev)

    last, (a_pts, b_pts, froms) = lax.scan(leg, start, (waypoints, following, odd))
    return a_pts, b_pts, jnp.concatenate([froms, last[None]]), jnp.concatenate([a_pts, end[None]])


def _leg_slots(lengths, total_length, travel):
    """The ``[M + 1]`` slots of the travel legs, as :func:`uav_secure_env.policies.tour_track` shares them: each leg
    its share of ``travel`` rounded down (one at least), then the spare intervals to the fastest legs, or the excess
    from the slowest of those with more than one (numpy's two ``while`` loops: at most one of them runs, for less
    than one interval per leg; here M + 1 passes, the surplus ones changing nothing)."""
    slots = jnp.maximum(1, jnp.floor(lengths / total_length * travel)).astype(int)
    legs = jnp.arange(lengths.shape[0])

    def share(_, s):  # one-hot steps: XLA's CPU scatter (``.at[i].add``) costs several times more under vmap
        spare = s.sum() - travel
        grown = legs == jnp.argmax(lengths / s)
        shrunk = legs == jnp.argmin(jnp.where(s > 1, lengths / s, jnp.inf))
        return s + jnp.where(spare < 0, grown, 0) - jnp.where(spare > 0, shrunk, 0)

    return lax.fori_loop(0, lengths.shape[0], share, slots)


def _tour_points(n, start, per_gd, slots, shuttle_a, shuttle_b, leg_from, leg_to):
    """The ``[N, 2]`` positions of :func:`uav_secure_env.policies.tour_track`'s blocks: the start, then for each
    waypoint its leg (``from + (to - from) i / slots``, i = 1..slots) and its shuttle (b, a, b, ...: ``per_gd``
    points), then the last leg; slot t's block is the first whose cumulated size reaches t."""
    m = per_gd.shape[0]
    sizes = jnp.zeros(2 * m + 1, dtype=slots.dtype).at[0::2].set(slots).at[1::2].set(per_gd)
    ends = jnp.cumsum(sizes)
    t = jnp.arange(n)
    block = jnp.searchsorted(ends, t, side="left", method="compare_all")
    i = (t - ends[block] + sizes[block])[:, None]  # 1-based within the block
    k = block // 2
    leg = leg_from[k] + (leg_to[k] - leg_from[k]) * i / slots[k][:, None]
    shuttle = jnp.where(i % 2 == 1, shuttle_b[jnp.minimum(k, m - 1)], shuttle_a[jnp.minimum(k, m - 1)])
    return jnp.where((t == 0)[:, None], start, jnp.where((block % 2 == 0)[:, None], leg, shuttle))


def pulled_tour_track(a: SearchInputs, order, loiters, passing_pull):
    """U's ``[N, 3]`` tour of the GDs in ``order`` (``[M]``) loitering where ``loiters`` (``[M]``), at the first
    pull of :data:`~uav_secure_env.tour_search.ROUTE_PULLS` that fits, and whether one does
    (:func:`pulled_tour_tracks` of one tour)."""
    tracks, ok = pulled_tour_tracks(a, order[None], loiters[None], jnp.asarray(passing_pull)[None])
    return tracks[0], ok[0]


def pulled_tour_tracks(a: SearchInputs, orders, loiters, passing_pulls):
    """``[T, N, 3]`` U's tours of the GDs in each of ``orders`` (``[T, M]``) loitering where ``loiters`` (``[T, M]``),
    each at the first pull of :data:`~uav_secure_env.tour_search.ROUTE_PULLS` that fits, and ``[T]`` whether one
    does: the loop of :func:`uav_secure_env.tour_search.u_tracks` over :func:`uav_secure_env.policies.tour_track`'s
    ``pull``, the GDs served in passing pulled by ``pull * passing_pull`` (the waypoints are the GDs themselves where
    every pull is 1, as numpy's). The pulls are tried in turn for all T tours at once (a ``while`` that stops when
    every tour fits: at the first pull on most scenarios)."""
    start, end = a.u_start[:2], a.u_end[:2]

    def at(order, loiter, passing_pull, pull):
        gds = a.gd_xy[order]
        pulls = jnp.where(loiter, pull, pull * passing_pull)
        waypoints = jnp.where(jnp.any(pulls != 1.0), toward_chord(gds, start, end, pulls), gds)
        return tour_track(a, waypoints, loiter)

    route_pulls = jnp.asarray(ROUTE_PULLS)

    def untried(state):
        i, _, ok = state
        return (i < route_pulls.shape[0]) & ~ok.all()

    def next_pull(state):
        i, tracks, ok = state
        tried, fits = jax.vmap(at, in_axes=(0, 0, 0, None))(orders, loiters, passing_pulls, route_pulls[i])
        new = fits & ~ok
        return i + 1, jnp.where(new[:, None, None], tried, tracks), ok | fits

    n = a.e_track.shape[0]
    state = (0, jnp.zeros((orders.shape[0], n, 3)), jnp.zeros(orders.shape[0], dtype=bool))
    _, tracks, ok = lax.while_loop(untried, next_pull, state)
    return tracks, ok


def cruise_track(a: SearchInputs, uav: str):
    """``uav``'s (``"u"`` or ``"j"``, static) ``[N, 3]`` straight flight within its horizontal budget (p01d): as
    :func:`uav_secure_env.policies.cruise_track`, at constant speed where that fits, else shuttling along its course
    at its least-power speed v* for ``N - 1 - travel`` intervals, then ``travel`` intervals to its end."""
    start, end = getattr(a, f"{uav}_start"), getattr(a, f"{uav}_end")
    rotor, v_star = getattr(a, f"{uav}_rotor"), getattr(a, f"{uav}_v_least")
    n = a.e_track.shape[0]
    n_int = n - 1
    straight = constant_speed_track(start, end, n)
    dist = _length(end[:2] - start[:2])
    cheap = (physics.propulsion_power_horizontal(dist / (n_int * a.slot_s), **rotor)
             <= getattr(a, f"{uav}_hor_budget") * (1 - 1e-6))
    step = v_star * a.slot_s
    heading = (end[:2] - start[:2]) / jnp.maximum(dist, 1e-12)
    travel = jnp.clip(jnp.floor(dist / step), 1, n_int).astype(int)
    shuttle = n_int - travel
    t = jnp.arange(n)
    shuttling = start[:2] + heading * step * (t % 2)[:, None]
    turn = start[:2] + heading * step * (shuttle % 2)  # where the shuttle ends
    flight = turn + (end[:2] - turn) * (t - shuttle)[:, None] / travel
    xy = jnp.where((t <= shuttle)[:, None], shuttling, flight)
    return jnp.where(cheap, straight, jnp.column_stack([xy, straight[:, 2]]).at[-1].set(end))


def jammer_chase_tracks(a: SearchInputs, speeds):
    """J's ``[L, N, 3]`` pursuits of E's estimate, one per lead of :data:`~uav_secure_env.tour_search.CHASE_LEADS`,
    and ``[L]`` whether numpy's list has it (all False where J's vertical budget, p01e, rules the pursuit out): as
    :func:`uav_secure_env.tour_search.jammer_chase_tracks`, every (lead, pull, speed) pursuit flown at once and each
    lead's first whose horizontal budget (p01d) holds, in ``itertools.product`` order. ``speeds`` (``[S]``) is
    :func:`~uav_secure_env.tour_search.chase_speeds`' list; repeats of its last speed appended change nothing."""
    n, dt = a.e_track.shape[0], a.slot_s
    z = _chase_altitudes(a)
    climbing = physics.propulsion_power_vertical(jnp.diff(z) / dt, weight=a.j_weight).mean()
    vertical_fits = ~(climbing > a.j_ver_budget * (1 - 1e-6))
    n_leads, n_pulls, n_speeds = len(CHASE_LEADS), len(ROUTE_PULLS), speeds.shape[0]
    lead = np.repeat(CHASE_LEADS, n_pulls * n_speeds)
    pull = np.tile(np.repeat(ROUTE_PULLS, n_speeds), n_leads)
    ahead = np.minimum(np.arange(n)[None, :] + lead[:, None], n - 1)  # [B, N]: the slot of E's estimate J heads for
    goal = toward_chord(a.e_track[ahead, :2], a.j_start[:2], a.j_end[:2], pull[:, None])
    xy = _chase_flights(a, goal, jnp.tile(speeds, n_leads * n_pulls) * dt)
    power = physics.propulsion_power_horizontal(_hypot_speeds(xy, dt), **a.j_rotor).mean(axis=1)
    fits = (power <= a.j_hor_budget * (1 - 1e-6)).reshape(n_leads, -1)
    first = jnp.argmax(fits, axis=1)
    chosen = xy.reshape(n_leads, n_pulls * n_speeds, n, 2)[jnp.arange(n_leads), first]
    tracks = jnp.concatenate([chosen, jnp.broadcast_to(z[None, :, None], (n_leads, n, 1))], axis=2)
    return tracks, fits.any(axis=1) & vertical_fits


def _chase_altitudes(a: SearchInputs):
    """J's ``[N]`` pursuit altitudes: each slot towards E's estimate's altitude less D_min and the clearance, within
    V_z, the altitude band and the end altitude's reach (p01m, p01p, p01o; numpy's loop over slots)."""
    n = a.e_track.shape[0]
    z_step = a.v_z_max * a.slot_s
    z_target = jnp.clip(a.e_track[:, 2] - a.d_min - CHASE_CLEARANCE_M, a.h_min, a.h_max)

    def climb(prev, slot):
        target, left = slot
        z = project_vertical(prev + jnp.clip(target - prev, -z_step, z_step), a.j_end[2], z_step, left, a.h_min,
                             a.h_max)
        return z, z

    _, z = lax.scan(climb, a.j_start[2], (z_target[1:], n - 1 - jnp.arange(1, n)))
    return jnp.concatenate([a.j_start[2][None], z])


def _chase_flights(a: SearchInputs, goal, step):
    """``[B, N, 2]`` pursuits of the ``[B, N, 2]`` goals, each slot at most ``step`` (``[B]``) towards its goal, the
    end kept reachable (p01n, :func:`~uav_secure_env.actions.project_horizontal_xy`; numpy's loop over slots)."""
    n, batch = goal.shape[1], goal.shape[0]
    begin = jnp.broadcast_to(a.j_start[:2], (batch, 2))

    def fly(prev, slot):
        g, left = slot
        d = g - prev
        p = prev + d * jnp.minimum(1.0, step / jnp.maximum(jnp.hypot(d[:, 0], d[:, 1]), 1e-12))[:, None]
        x, y = project_horizontal_xy(prev[:, 0], prev[:, 1], p[:, 0], p[:, 1], a.j_end[0], a.j_end[1], step,
                                     jnp.full(batch, left))
        nxt = jnp.stack([x, y], axis=1)
        return nxt, nxt

    _, xy = lax.scan(fly, begin, (jnp.moveaxis(goal[:, 1:], 1, 0), n - 1 - jnp.arange(1, n)))
    return jnp.concatenate([begin[:, None], jnp.moveaxis(xy, 0, 1)], axis=1)
