"""The searched tour as one compiled program (issue #24): :func:`~uav_secure_env.tour_search.searched_tour_plan`'s
candidates, ranking and fills under one ``jax.jit``, its plan equal to the numpy search's up to float rounding.

The numpy search builds 10-30 candidate plans one after another in Python (14-45 ms a scenario for K = 2-8 on a
2-core AMD EPYC); here every candidate is an array program of fixed shape, vmapped, and a scenario costs 3-8 ms once
compiled (``benchmarks/session18/compiled_search.py``: the same plans on 260 scenarios). What
stays in numpy, before the compiled call, is discrete and cheap: the visiting orders
(:func:`~uav_secure_env.tour_search.tour_orders`, the exact shortest routes over permutations), the GDs of most
:func:`~uav_secure_env.tour_search.hover_value` and J's pursuit speeds (:func:`~uav_secure_env.tour_search.
chase_speeds`). The candidate set keeps numpy's order, so the ranking's ties (the first candidate wins) fall the
same way:

1. the fair tour's own plan (:func:`~uav_secure_env.policies.tour_plan` with ``climb`` and ``fair``);
2. the climbing, fair plans of :func:`~uav_secure_env.tour_search.u_tracks`' tracks (the cruise; the axis order and
   the shortest routes of m = K..1 GDs, a repeated order left out as numpy leaves it out; the tours passing the
   weak GDs by, for each of :data:`~uav_secure_env.tour_search.PASSING_PULLS` and m = K - 1..1), each at the first
   of :data:`~uav_secure_env.tour_search.ROUTE_PULLS` that fits (a tour that fits none is left out), J on the
   first lead's pursuit (or its cruise);
3. the best of them re-flown with J on the other leads' pursuits and the cruise (unless the fair tour won);
4. the best plan, and the same tracks on the SE schedule, water-filled; the better of the two.

The shapes that fix a compilation are K and N (the tours' waypoint counts follow from K), so
:func:`compiled_search` compiles once per (K, N), in 10-20 s (:func:`prepare`); every scenario's numbers are its data
(:class:`~.inputs.SearchInputs`), packed into three flat arrays for the call (:func:`_packed`).
"""

from __future__ import annotations

import time
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from .. import tour_search
from ..plan import Plan
from ..policies import axis_order
from ..scenario import Scenario
from . import plans, tracks
from .inputs import SearchInputs, search_inputs

__all__ = ["tour_specs", "compiled_search", "compiled_searched_tour_plan", "prepare"]

#: J's pursuit speeds are padded to this many (repeats of the slowest change no pursuit: the first that fits wins).
N_CHASE_SPEEDS = len(tour_search.CHASE_SPEEDS) + len(tour_search.CHASE_SPANS)


def tour_specs(scenario: Scenario) -> dict:
    """The numpy part of the search for ``scenario``, as arrays: U's tours in
    :func:`~uav_secure_env.tour_search.u_tracks`' order, grouped by their waypoint count (the static shapes):
    ``full_*`` the K-waypoint tours (the axis order, the shortest route through all K, the passing tours: their
    orders, which GDs U loiters at, their passing pulls, and whether a tour repeats an earlier order, then left out
    as numpy names each order once), ``short_orders`` the shortest routes through the m GDs of most hover value for
    m = K - 1..1 (``short_repeat`` likewise); and J's pursuit ``speeds``, padded to :data:`N_CHASE_SPEEDS`."""
    s = scenario
    k = s.n_gds
    strongest = tour_search.strongest_gds(s)
    axis = axis_order(s)
    _, routes, repeats = zip(*tour_search.route_orders(s, strongest))
    passing = tour_search.passing_tours(s, strongest)
    full_orders = [axis, routes[0]] + [axis] * len(passing)
    full_loiters = [[True] * k, [True] * k] + [[g not in gone for g in axis] for gone, _ in passing]
    full_pulls = [0.0, 0.0] + [share for _, share in passing]
    speeds = tour_search.chase_speeds(s)
    speeds = speeds + [speeds[-1]] * (N_CHASE_SPEEDS - len(speeds))
    return {"full_orders": np.array(full_orders, dtype=np.int32), "full_loiters": np.array(full_loiters, dtype=bool),
            "full_pulls": np.array(full_pulls), "full_repeat": np.array([False, repeats[0]] + [False] * len(passing)),
            "short_orders": tuple(np.array(o, dtype=np.int32) for o in routes[1:]),
            "short_repeat": np.array(repeats[1:], dtype=bool), "speeds": np.array(speeds)}


def _search(a: SearchInputs, specs: dict):
    """The compiled search on one scenario's inputs and tours: the winning plan's arrays (see the module docstring)."""
    share = tour_search.SEARCH_JAMMER_SHARE
    # J: the pursuits of each lead, then the cruise; jammers[0] is the first that exists
    chases, chase_ok = tracks.jammer_chase_tracks(a, specs["speeds"])
    j_cruise = tracks.cruise_track(a, "j")
    jammers = jnp.concatenate([chases, j_cruise[None]])
    j_ok = jnp.concatenate([chase_ok, jnp.ones(1, dtype=bool)])
    first_j = jnp.argmax(j_ok)
    # U: the cruise, the K-waypoint tours, the shorter routes, in u_tracks' order
    u_cruise = tracks.cruise_track(a, "u")
    full, full_ok = tracks.pulled_tour_tracks(a, specs["full_orders"], specs["full_loiters"], specs["full_pulls"])
    full_ok = full_ok & ~specs["full_repeat"]
    shorts = [tracks.pulled_tour_track(a, order, jnp.ones(order.shape[0], dtype=bool), 0.0)
              for order in specs["short_orders"]]
    u_list = [u_cruise[None], full[:2]] + [t[None] for t, _ in shorts] + [full[2:]]
    ok_list = [jnp.ones(1, dtype=bool), full_ok[:2]] + [(ok & ~rep)[None] for (_, ok), rep in
                                                      zip(shorts, specs["short_repeat"])] + [full_ok[2:]]
    u_all, u_ok = jnp.concatenate(u_list), jnp.concatenate(ok_list)
    # 1. the fair tour's own plan: the axis tour at pull 1 (else the cruise), J's cruise, J's share 0.5; and
    # 2. every U track with jammers[0] at J's share of the search: one batch, the fair plan first
    fair_u, fair_ok = tracks.tour_track(a, a.gd_xy[specs["full_orders"][0]], jnp.ones(a.gd_xy.shape[0], dtype=bool))
    n_u = u_all.shape[0]
    firsts = jax.vmap(plans.climbing_plan, in_axes=(None, 0, 0, 0))(
        a, jnp.concatenate([jnp.where(fair_ok, fair_u, u_cruise)[None], u_all]),
        jnp.concatenate([j_cruise[None], jnp.broadcast_to(jammers[first_j], (n_u, *j_cruise.shape))]),
        jnp.concatenate([jnp.full(1, 0.5), jnp.full(n_u, share)]))
    first_ok = jnp.concatenate([jnp.ones(1, dtype=bool), u_ok])
    first_keys = tuple(jnp.where(first_ok, key, jnp.inf)
                       for key in jax.vmap(plans.rank_key, in_axes=(None, 0))(a, firsts))
    best = plans.best_index(first_keys)
    # 3. the best U track with the other jammers, in their order (none where the fair tour won)
    best_u = u_all[jnp.maximum(best - 1, 0)]
    other_j = jnp.arange(j_ok.shape[0] - 1)
    other_j = other_j + (other_j >= first_j)  # every jammer but the first that exists: a fixed count
    others = jax.vmap(plans.climbing_plan, in_axes=(None, None, 0, None))(a, best_u, jammers[other_j], share)
    other_keys = jax.vmap(plans.rank_key, in_axes=(None, 0))(a, others)
    other_keys = tuple(jnp.where(j_ok[other_j] & (best > 0), key, jnp.inf) for key in other_keys)
    all_keys = tuple(jnp.concatenate([fk, ok_]) for fk, ok_ in zip(first_keys, other_keys))
    pool = jax.tree_util.tree_map(lambda f, o: jnp.concatenate([f, o]), firsts, others)
    top = jax.tree_util.tree_map(lambda x: x[plans.best_index(all_keys)], pool)
    # 4. the top plan and the SE schedule on its tracks, water-filled; the better (the first on a tie)
    rated = plans.plan_with_schedule(a, top, plans.rate_schedule(a, top.u, top.j, share), share)
    pair = jax.tree_util.tree_map(lambda x, y: jnp.stack([x, y]), top, rated)
    filled = jax.vmap(plans.fill_powers, in_axes=(None, 0))(a, pair)  # the two fills' loops run side by side
    keys = jax.vmap(plans.rank_key, in_axes=(None, 0))(a, filled)
    better = plans.better(*(tuple(key[i] for key in keys) for i in (1, 0)))
    return jax.tree_util.tree_map(lambda x: x[better.astype(int)], filled)


def _packed(tree) -> tuple[tuple, tuple[np.ndarray, ...]]:
    """``tree``'s leaves as one flat array per dtype of :data:`_DTYPES`, and what :func:`_unpacked` needs to rebuild
    it (the tree's structure, each leaf's dtype and shape): three arguments instead of ~60 cross into the compiled
    call, which costs a few microseconds per argument."""
    leaves, structure = jax.tree_util.tree_flatten(tree)
    kinds, groups = [], ([], [], [])
    for x in leaves:
        x = np.asarray(x)
        kind = _DTYPES.index(x.dtype)
        kinds.append((kind, x.shape))
        groups[kind].append(x.ravel())
    flat = tuple(np.concatenate(group) if group else np.zeros(0, dtype) for group, dtype in zip(groups, _DTYPES))
    return (structure, tuple(kinds)), flat


#: the dtypes of the search's inputs (SearchInputs' and tour_specs' leaves; a Python float is float64)
_DTYPES = (np.dtype(np.float64), np.dtype(np.int32), np.dtype(bool))


def _unpacked(layout: tuple, flat: tuple):
    """:func:`_packed`'s tree from its flat arrays (under ``jit``: slices and reshapes, nothing copied at run time)."""
    structure, kinds = layout
    at = [0] * len(_DTYPES)
    leaves = []
    for kind, shape in kinds:
        size = int(np.prod(shape, dtype=int))
        leaves.append(flat[kind][at[kind]:at[kind] + size].reshape(shape))
        at[kind] += size
    return jax.tree_util.tree_unflatten(structure, leaves)


@lru_cache(maxsize=None)
def compiled_search(layout: tuple):
    """The jitted :func:`_search` of inputs packed as ``layout`` says (:func:`_packed`: one compilation per K and N,
    the shapes that fix the layout), on their flat arrays."""
    return jax.jit(lambda flat: _search(*_unpacked(layout, flat)))


def _call(scenario: Scenario):
    """The compiled search's call on ``scenario`` (float64: JAX's x64 on for it): the winning plan's arrays."""
    if tour_search.FILL_CANDIDATES != 1:  # step 4 fills the best candidate only
        raise ValueError(f"the compiled search fills one candidate, as tour_search.FILL_CANDIDATES = 1 does; it is "
                         f"{tour_search.FILL_CANDIDATES}: use the numpy search (set_search_backend('numpy'))")
    layout, flat = _packed((search_inputs(scenario), tour_specs(scenario)))
    with jax.enable_x64(True):
        return jax.device_get(compiled_search(layout)(flat))


def prepare(scenario: Scenario) -> float:
    """Compile the search for ``scenario``'s K and N, if not yet done in this process, so that the plans timed after
    it are not: the seconds this call took (compiling, then one search)."""
    start = time.perf_counter()
    _call(scenario)
    return time.perf_counter() - start


def compiled_searched_tour_plan(scenario: Scenario) -> Plan:
    """:func:`~uav_secure_env.tour_search.searched_tour_plan`'s plan, from the compiled search (its first call for a K
    and N compiles it: :func:`prepare`)."""
    u, j, p_gd, p_j, schedule = _call(scenario)
    return Plan(u=u, j=j, p_gd=p_gd, p_j=p_j, schedule=schedule.astype(int))
