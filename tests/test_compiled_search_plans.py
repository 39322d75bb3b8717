"""The compiled search's plans (uav_secure_env.compiled_search.plans) against the numpy functions they mirror.

On the searched tour's own candidates (``tour_search.u_tracks``, J on the first pursuit or its cruise, J's share of
Gamma ``SEARCH_JAMMER_SHARE``) of val-wide's scenarios with 2 and 8 GDs (the paper's four: ``test_compiled_search.py``
end to end): the same schedules and feasibility, the same ranking, floats to 1e-9 relative, in float64
(``jax.enable_x64``). One compilation per K: each scenario's candidates are padded to 3K (``u_tracks``' most) by
repeating the last.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

jax = pytest.importorskip("jax", reason="the JAX extra (pip install -e '.[jax]'; dev includes it)")

import jax.numpy as jnp  # noqa: E402

from uav_secure_env import Scenario, physics, policies, power_fill, tour_search  # noqa: E402
from uav_secure_env.compiled_search import plans  # noqa: E402
from uav_secure_env.compiled_search.inputs import search_inputs  # noqa: E402
from uav_secure_env.plan import Plan, score_plan  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402

SHARE = tour_search.SEARCH_JAMMER_SHARE
TRACES = []


def _candidate(a, u, j, share):
    """One candidate's compiled steps: its plan, the SE schedule's plan, the filled plan and their rank keys."""
    TRACES.append(a.gd_xy.shape[0])
    plan = plans.climbing_plan(a, u, j, share)
    rate = plans.plan_with_schedule(a, plan, plans.rate_schedule(a, plan.u, plan.j, share), share)
    filled = plans.fill_powers(a, plan)
    return (plan, rate, filled), tuple(plans.rank_key(a, p) for p in (plan, rate, filled))


_CANDIDATES = jax.jit(jax.vmap(_candidate, in_axes=(None, 0, None, None)))


def _scenarios(k: int) -> list[Scenario]:
    """val-wide's first two scenarios with ``k`` GDs."""
    return [s for s in load_suite("val-wide").scenarios.values() if s.n_gds == k][:2]


def _jammer(s: Scenario) -> np.ndarray:
    chase = tour_search.jammer_chase_tracks(s)
    return chase[0] if chase else policies.cruise_track(s, "j")


def _key(s: Scenario, plan: Plan) -> tuple:
    """power_fill.rank as rank_key's triple (a feasible plan's excess 0)."""
    r = power_fill.rank(score_plan(s, plan))
    return (0, 0.0, r[1]) if r[0] == 0 else r


def _assert_same_plan(got, ref: Plan):
    np.testing.assert_array_equal(np.asarray(got.schedule), ref.schedule)
    for field in ("u", "j", "p_gd", "p_j"):
        np.testing.assert_allclose(np.asarray(getattr(got, field)), getattr(ref, field), rtol=1e-9, atol=1e-12)


def _assert_same_key(got, ref: tuple):
    assert int(got[0]) == ref[0]
    np.testing.assert_allclose([float(got[1]), float(got[2])], ref[1:], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("k", [2, 8])
def test_candidates_plans_keys_and_fills_match_numpy(k):
    for s in _scenarios(k):
        j, us = _jammer(s), tour_search.u_tracks(s)
        with jax.enable_x64(True):
            padded = jnp.asarray(np.stack(us + [us[-1]] * (3 * k - len(us))))
            (plan, rate, filled), keys = jax.device_get(_CANDIDATES(search_inputs(s), padded, j, SHARE))
        ref_keys = []
        for c, u in enumerate(us):
            ref = policies.climbing_plan(s, u, j, fair=True, jammer_share=SHARE)
            ref_rate = policies.plan_with_schedule(s, ref, policies.rate_schedule(s, ref.u, ref.j, SHARE), SHARE)
            refs = (ref, ref_rate, power_fill.fill_powers(s, ref))
            for got, got_key, r in zip((plan, rate, filled), keys, refs):
                _assert_same_plan(jax.tree.map(lambda x: x[c], got), r)
                _assert_same_key(jax.tree.map(lambda x: x[c], got_key), _key(s, r))
            ref_keys.append(_key(s, ref))
        # the search's ranking: the same order, and best_index picks numpy's first
        assert (sorted(range(len(us)), key=lambda i: (keys[0][0][i], keys[0][1][i], keys[0][2][i], i))
                == sorted(range(len(us)), key=lambda i: (ref_keys[i], i)))
        assert int(plans.best_index(keys[0])) == min(range(len(us)), key=lambda i: (ref_keys[i], i))
    assert TRACES.count(k) == 1  # one compilation serves both scenarios


def test_rank_key_of_plans_breaking_several_constraints():
    s = Scenario()
    base = policies.straight_line_plan(s)
    shifted = base.u + np.array([0.0, 0.0, 3.0])  # off the start and end points, lower and higher
    broken = [Plan(u=shifted, j=base.j, p_gd=base.p_gd * 3.0, p_j=base.p_j, schedule=base.schedule),
              Plan(u=base.u, j=base.j, p_gd=base.p_gd, p_j=base.p_j * 5.0, schedule=np.full(s.n_slots, -1)),
              base]
    with jax.enable_x64(True):
        rank_key = jax.jit(plans.rank_key)
        a = search_inputs(s)
        for plan in broken:
            got = rank_key(a, plans.PlanArrays(*(jnp.asarray(getattr(plan, f)) for f in plans.PlanArrays._fields)))
            _assert_same_key(got, _key(s, plan))
    assert [_key(s, p)[0] for p in broken] == [1, 1, 0]


def test_better_and_best_index_follow_pythons_order():
    rng = np.random.default_rng(0)
    keys = [(int(rng.integers(2)), float(rng.choice([0.0, 0.5, 1.0])), float(rng.choice([-2.0, -1.0])))
            for _ in range(40)]
    keys = [(0, 0.0, x) if i == 0 else (i, e, x) for i, e, x in keys]
    stacked = tuple(jnp.asarray(column) for column in zip(*keys))
    assert int(plans.best_index(stacked)) == min(range(len(keys)), key=lambda i: (keys[i], i))
    for ka in keys[:8]:
        for kb in keys[:8]:
            assert bool(plans.better(ka, kb)) == (ka < kb)


_PEAKS = jax.jit(plans.climb_peaks)


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-4, 1.0), st.floats(0.0, 600.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_the_climbs_bisection_finds_the_first_maximum_of_the_full_grid(power, distance, low, high):
    # the climb's grid over bands 10-200 m wide between 10 and 250 m, powers 0.1 mW-1 W, GDs up to 600 m away: wider
    # than the wide distribution's (the paper's band, 30-150 m, and peak power, 0.2 W)
    s = Scenario()
    h_min = 10.0 + 40.0 * low
    altitudes = np.linspace(h_min, h_min + 10.0 + 190.0 * high, policies.CLIMB_GRID)
    # 40 slots: the given GD and 39 nearer ones, at powers from the given one down
    d = distance * np.linspace(1.0, 0.0, 40)
    p = power * np.geomspace(1.0, 1e-2, 40)
    c = physics.channel_constants(s)
    rate = physics.rate_gd_to_u_lower_bound(p[:, None], d[:, None], altitudes[None, :], rho0=c["rho0"],
                                            alpha_los=c["alpha_los"], plos_a=c["plos_a"], plos_b=c["plos_b"],
                                            noise_power=s.noise_power_w)
    with jax.enable_x64(True):
        got = np.asarray(_PEAKS(search_inputs(s), jnp.asarray(p), jnp.asarray(d), jnp.asarray(altitudes)))
    np.testing.assert_array_equal(got, np.argmax(rate, axis=1))
