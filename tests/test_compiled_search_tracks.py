"""The compiled search's tracks (``compiled_search.tracks``) against the numpy heuristics they mirror, under ``jit``.

U's tours at every pull (the axis order, the shortest routes' orders, the GDs served in passing, and the tours numpy
finds none of, by its early return and by its loop), the pulls' loop of ``u_tracks``, both cruises (both branches)
and J's pursuits (the lead without one, the vertical budget's early return, the padded speeds), on scenarios of every
K of ``val-wide`` and ``test-wide`` and the paper's. The tracks must equal numpy's to 1e-9 m and find a track exactly
where numpy does.
"""

from __future__ import annotations

import numpy as np
import pytest

jax = pytest.importorskip("jax")

from uav_secure_env import tour_search  # noqa: E402
from uav_secure_env.compiled_search import tracks  # noqa: E402
from uav_secure_env.compiled_search.inputs import search_inputs  # noqa: E402
from uav_secure_env.policies import axis_order, cruise_track, toward_chord, tour_track  # noqa: E402
from uav_secure_env.scenario import Scenario  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402

PAPER = Scenario()
_VAL = load_suite("val-wide").scenarios
_TEST = load_suite("test-wide").scenarios
#: a val-wide and a test-wide scenario of each K, the test-wide ones where numpy's axis tour finds none at some pulls
#: (test_wide_138, K = 7: the early return at pull 1; test_wide_041, K = 8: the loop), and the paper's
SCENARIOS = ([next(v for v in suite.values() if v.n_gds == k) for suite in (_VAL, _TEST) for k in range(2, 9)]
             + [_TEST["test_wide_138"], _TEST["test_wide_041"], PAPER])

_tour = jax.jit(tracks.tour_track)
_pulled = jax.jit(tracks.pulled_tour_track)
_cruise = jax.jit(tracks.cruise_track, static_argnums=1)
_chase = jax.jit(tracks.jammer_chase_tracks)


def _without_gds(s: Scenario):
    """``s``'s inputs less the GDs' fields (K's shapes), which the tours on given waypoints, the cruises and the
    chases do not read: one compilation serves every K."""
    return search_inputs(s)._replace(gd_xy=None, gd_gain=None)


def _tours(s: Scenario) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """``u_tracks``' tours of ``s``: (order, loiters, passing pull), the orders of ``tour_orders`` then the axis
    order's tours that pass the GDs of least hover value by."""
    axis = axis_order(s)
    tours = [(np.array(o), np.ones(len(o), dtype=bool), 0.0) for o in tour_search.tour_orders(s).values()]
    return tours + [(np.array(axis), np.array([g not in gone for g in axis]), share)
                    for gone, share in tour_search.passing_tours(s, tour_search.strongest_gds(s))]


def _numpy_tour(s: Scenario, order, loiters, passing_pull: float, pull: float):
    """numpy's tour of these arguments and the waypoints it flies through (as ``tour_track`` pulls them)."""
    passing = tuple(int(g) for g, keep in zip(order, loiters) if not keep)
    track = tour_track(s, order=tuple(int(g) for g in order), pull=pull, passing=passing, passing_pull=passing_pull)
    pulls = np.where(loiters, pull, pull * passing_pull)
    start, end = s.endpoints("u")
    waypoints = s.gd_xy[order]
    if np.any(pulls != 1.0):
        waypoints = toward_chord(waypoints, start[:2], end[:2], pulls)
    return track, waypoints


def _assert_same(track, ok, expected):
    """The compiled ``(track, ok)`` is numpy's ``expected`` (None: no track)."""
    assert bool(ok) == (expected is not None)
    if expected is not None:
        np.testing.assert_allclose(np.asarray(track), expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("m", range(1, 9))
def test_a_tour_through_m_waypoints_is_numpys_at_every_pull(m):
    """Every tour of ``u_tracks`` through m waypoints (passing tours and the shortest routes included), at each of
    ROUTE_PULLS, on the scenarios of every K; K = 7 and 8 include tours numpy finds none of."""
    missing = 0
    with jax.enable_x64(True):
        for s in SCENARIOS:
            a = _without_gds(s)
            for order, loiters, share in (t for t in _tours(s) if len(t[0]) == m):
                for pull in tour_search.ROUTE_PULLS:
                    expected, waypoints = _numpy_tour(s, order, loiters, share, pull)
                    _assert_same(*_tour(a, waypoints, loiters), expected)
                    missing += expected is None
    assert missing > 0 or m < 7


def test_no_tour_by_numpys_early_return_nor_by_its_loop():
    """test_wide_138's axis tour at pull 1 is longer than V_xy can fly even less its shuttles (numpy's early
    return), and at 0.75 fails every loiter total (numpy's loop), as test_wide_041's does at pulls 1 and 0.75; both
    fit from pull 0.5."""
    with jax.enable_x64(True):
        for sid, pulls in (("test_wide_138", (1.0, 0.75)), ("test_wide_041", (1.0, 0.75))):
            s = _TEST[sid]
            order = np.array(axis_order(s))
            loiters = np.ones(s.n_gds, dtype=bool)
            for pull in tour_search.ROUTE_PULLS:
                expected, waypoints = _numpy_tour(s, order, loiters, 0.0, pull)
                assert (expected is None) == (pull in pulls)
                _assert_same(*_tour(_without_gds(s), waypoints, loiters), expected)


def _first_fitting(s: Scenario, order, loiters, share: float):
    """``u_tracks``' tour: the first of ROUTE_PULLS that fits, or None."""
    return next((t for t in (_numpy_tour(s, order, loiters, share, p)[0] for p in tour_search.ROUTE_PULLS)
                 if t is not None), None)


@pytest.mark.parametrize("sid", ["val_wide_006", "paper"])
def test_the_pulled_tour_is_the_first_pull_that_fits(sid):
    """``pulled_tour_track`` on every tour of ``u_tracks`` with as many waypoints as GDs (K = 8: the axis tour fits
    from pull 0.5 only; the paper's K = 4)."""
    s = PAPER if sid == "paper" else _VAL[sid]
    a = search_inputs(s)
    with jax.enable_x64(True):
        for order, loiters, share in _tours(s):
            if len(order) == s.n_gds:
                _assert_same(*_pulled(a, order, loiters, share), _first_fitting(s, order, loiters, share))


def test_no_pull_fits_a_budget_the_straight_flight_just_meets():
    """U's horizontal budget at the straight flight's least: no tour fits at any pull, as numpy finds."""
    s = PAPER.replace(u_hor_budget_w=PAPER.minimum_budgets("u")[0] * 1.0001)
    order = np.array(axis_order(s))
    loiters = np.ones(s.n_gds, dtype=bool)
    assert _first_fitting(s, order, loiters, 0.0) is None
    with jax.enable_x64(True):
        _, ok = _pulled(search_inputs(s), order, loiters, 0.0)
    assert not ok


def _short_missions():
    """The paper's scenario with U's and J's ends ``d`` m from their starts (U's budget below hovering): their
    cruises shuttle (``d`` below one step at v*: a single travel interval)."""
    p = PAPER
    return [p.replace(u_hor_budget_w=130.0, u_end_m=(p.u_start_m[0] + d, p.u_start_m[1], p.u_end_m[2]),
                      j_end_m=(p.j_start_m[0], p.j_start_m[1] + d, p.j_end_m[2])) for d in (5.0, 100.0, 215.0)]


def test_the_cruises_are_numpys_at_constant_speed_and_shuttling():
    """Both cruises on the scenarios of every K (at constant speed) and on short missions (shuttling first), each
    compiled once for every scenario (their numbers are data)."""
    with jax.enable_x64(True):
        for s in SCENARIOS + _short_missions():
            a = _without_gds(s)
            for uav in "uj":
                np.testing.assert_allclose(np.asarray(_cruise(a, uav)), cruise_track(s, uav), rtol=1e-9, atol=1e-9)
    assert _cruise._cache_size() == 2


def _padded_speeds(s: Scenario, count: int | None = None) -> np.ndarray:
    """``chase_speeds(s)`` (its first ``count``) padded with its last to 14, as the compiled search passes them."""
    speeds = tour_search.chase_speeds(s)[:count]
    return np.array(speeds + [speeds[-1]] * (14 - len(speeds)))


def _assert_chases(a, speeds, expected):
    """The compiled pursuits are numpy's list ``expected``, the leads without one marked so."""
    chases, ok = _chase(a, speeds)
    assert int(np.sum(ok)) == len(expected)
    for track, want in zip(np.asarray(chases)[np.asarray(ok)], expected):
        np.testing.assert_allclose(track, want, rtol=1e-9, atol=1e-9)


def test_the_jammers_pursuits_are_numpys():
    """J's pursuits on the scenarios of every K, with J's budget to spare (every lead), with none (no lead), with
    no vertical budget (numpy's early return); one compilation for all."""
    p = PAPER
    cases = SCENARIOS + [p.replace(j_hor_budget_w=160.0), p.replace(j_hor_budget_w=p.minimum_budgets("j")[0] * 1.0001),
                         p.replace(j_ver_budget_w=1e-3)]
    with jax.enable_x64(True):
        for s in cases:
            _assert_chases(_without_gds(s), _padded_speeds(s), tour_search.jammer_chase_tracks(s))
    assert tour_search.jammer_chase_tracks(cases[-1]) == [] and _chase._cache_size() == 1


@pytest.mark.parametrize("budget, leads", [(140.0, 2), (150.0, 3)])
def test_repeats_of_the_slowest_speed_change_no_pursuit(monkeypatch, budget, leads):
    """Where numpy's speeds are fewer (its set drops equal shares), the padded list gives numpy's pursuits: here its
    first 6 speeds only, padded with the sixth (at 140 W one lead has no pursuit; at 150 W one flies the sixth)."""
    s = PAPER.replace(j_hor_budget_w=budget)
    monkeypatch.setattr(tour_search, "chase_speeds", lambda s, full=tour_search.chase_speeds: full(s)[:6])
    expected = tour_search.jammer_chase_tracks(s)
    monkeypatch.undo()
    assert len(expected) == leads
    with jax.enable_x64(True):
        _assert_chases(_without_gds(s), _padded_speeds(s, 6), expected)
