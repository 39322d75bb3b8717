"""The searched tour (``tour_search.searched_tour_plan``, ``evaluate.py tour-search``): routes, pulls and ranking.

The shortest route against brute force, the pulled waypoints and the GDs served in passing by hand, J's leads, the
SE schedule, the ranking key, and the search never ranked below the fair tour it extends, over the wide distribution.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer, baselines, score_plan
from uav_secure_env.policies import axis_order, cruise_track, tour_plan, tour_track
from uav_secure_env.power_fill import rank as _rank
from uav_secure_env.plan import propulsion_profile
from uav_secure_env.tour_search import (CHASE_LEADS, chase_speeds, hover_value, jammer_chase_tracks, ranked_tours,
                                       searched_tour_plan, shortest_order, tour_orders)

PAPER = Scenario.paper_default()
WIDE = ScenarioRandomizer.wide()


class _Layout:
    """What the route needs of a scenario: U's endpoints (the paper's) and the GDs (any points)."""

    def __init__(self, points):
        self.gd_xy = np.asarray(points, dtype=float)
        self.n_gds = len(self.gd_xy)
        self.endpoints = PAPER.endpoints


#: Half a loiter's shuttle at the default rotor's least-power speed (10.2 m/s), per second of slot, with room.
_HALF_SHUTTLE_PER_S = 0.5 * 10.3


def _foot(s, points: np.ndarray) -> np.ndarray:
    """``points``' nearest points on U's start-end segment, by hand (``[2]`` or ``[M, 2]``)."""
    start, end = (p[:2] for p in s.endpoints("u"))
    chord = end - start
    return start + np.clip((points - start) @ chord / (chord @ chord), 0, 1)[..., None] * chord


def _route(s, order) -> float:
    start, end = s.endpoints("u")
    points = [start[:2], *s.gd_xy[list(order)], end[:2]]
    return sum(math.dist(a, b) for a, b in zip(points, points[1:]))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 400), st.floats(0, 400)), min_size=1, max_size=5, unique=True))
def test_the_shortest_order_is_the_shortest_of_all_orders(points):
    s = _Layout(points)
    order = shortest_order(s, range(s.n_gds))
    assert sorted(order) == list(range(s.n_gds))
    assert _route(s, order) <= min(_route(s, o) for o in itertools.permutations(range(s.n_gds))) + 1e-9


def test_beyond_the_exact_limit_the_route_is_the_nearest_neighbours():
    """Eight GDs on a line, numbered out of order: nearest neighbour from U's start visits them along the line."""
    start = PAPER.endpoints("u")[0][:2]
    xs = np.array([5, 1, 7, 3, 0, 6, 2, 4])
    s = _Layout(np.column_stack([start[0] + 20.0 * (xs + 1), np.full(8, start[1])]))
    assert shortest_order(s, range(8)) == tuple(int(i) for i in np.argsort(xs))


def test_tour_orders_cover_every_count_of_the_strongest_gds_once():
    s = PAPER
    named = tour_orders(s)
    assert named["axis"] == axis_order(s)
    assert len(set(named.values())) == len(named)
    rank = np.argsort(-hover_value(s), kind="stable")
    for name, order in named.items():
        if name != "axis":
            m = int(name.removeprefix("shortest-"))
            assert sorted(order) == sorted(int(i) for i in rank[:m])


def test_a_pulled_tour_passes_between_the_chord_and_the_gds():
    """With pull 0.5 the shuttle of each loiter is centred halfway from the GD's foot on the start-end segment to
    the GD: the track passes within a loiter's half-shuttle of that point, and never nearer the GD itself."""
    s = PAPER
    order = tuple(range(s.n_gds))
    full, half = tour_track(s, order, 1.0), tour_track(s, order, 0.5)
    assert full is not None and half is not None
    for k in order:
        foot = _foot(s, s.gd_xy[k])
        mid = foot + 0.5 * (s.gd_xy[k] - foot)
        assert np.hypot(*(half[:, :2] - mid).T).min() <= _HALF_SHUTTLE_PER_S * s.slot_s + 1e-6
    assert np.linalg.norm(np.diff(half[:, :2], axis=0), axis=1).sum() < \
        np.linalg.norm(np.diff(full[:, :2], axis=0), axis=1).sum()
    np.testing.assert_array_equal(half[[0, -1]], full[[0, -1]])


def test_gds_served_in_passing_get_no_loiter_and_a_waypoint_on_the_chord():
    """The paper's layout, D1 and D4 served in passing with their waypoints on the start-end segment
    (``passing_pull`` 0): U passes within half a shuttle of each GD's foot there, spends its loiters at D2 and D3
    (more slots within 10 m of them than the plain tour), and the tour stays within U's budget."""
    s = PAPER
    order = axis_order(s)
    plain, passing = tour_track(s, order), tour_track(s, order, passing=(0, 3), passing_pull=0.0)
    assert plain is not None and passing is not None
    for k in (0, 3):
        assert np.hypot(*(passing[:, :2] - _foot(s, s.gd_xy[k])).T).min() <= _HALF_SHUTTLE_PER_S * s.slot_s + 1e-6
    for k in (1, 2):
        near = [int((np.hypot(*(t[:, :2] - s.gd_xy[k]).T) < 10.0).sum()) for t in (plain, passing)]
        assert near[1] > near[0]
    assert propulsion_profile(s, passing, "u")[0].mean() <= s.u_hor_budget_w
    with pytest.raises(ValueError, match="passing"):
        tour_track(s, order, passing=order)


def test_the_se_schedule_serves_the_gd_worth_most_not_the_nearest():
    """U hovering halfway between D1, next to P (its power capped by IT at Gamma = -115 dB), and D2: the SE
    schedule gives the slots to D2, the nearest-GD one to whichever is nearer; with R_min 0 nothing is repaired, and
    each slot's GD has the row's largest SE (by hand from ``slot_outcome``)."""
    from uav_secure_env import physics
    from uav_secure_env.policies import it_safe_powers, nearest_gd_schedule, rate_schedule

    s = PAPER.replace(gamma_db=-115.0, r_min_bps_hz=0.0)
    mid = 0.5 * (s.gd_xy[0] + s.gd_xy[1]) + np.array([-1.0, 1.0])  # a metre nearer D1
    u = np.tile([*mid, s.h_min_m], (s.n_slots, 1))
    j = cruise_track(s, "j")
    schedule = rate_schedule(s, u, j, 0.2)
    assert np.all(nearest_gd_schedule(s, u) == 0) and np.all(schedule == 1)
    for g in range(s.n_gds):
        every = np.full(s.n_slots, g)
        p_gd, p_j = it_safe_powers(s, j, every, min(s.p_gd_avg_w, s.p_gd_max_w), min(s.p_j_avg_w, s.p_j_max_w), 0.2)
        sse = physics.slot_outcome(s, u, j, s.e_track, p_gd, p_j, every).sse
        assert np.all(sse <= physics.slot_outcome(s, u, j, s.e_track, *it_safe_powers(
            s, j, schedule, min(s.p_gd_avg_w, s.p_gd_max_w), min(s.p_j_avg_w, s.p_j_max_w), 0.2), schedule).sse + 1e-12)


def test_the_ranked_candidates_start_with_the_best():
    """``ranked_tours`` is sorted by the ranking key and holds the fair tour's own plan."""
    s = PAPER
    plans = ranked_tours(s, jammer_chase_tracks(s) + [cruise_track(s, "j")])
    keys = [_rank(score_plan(s, p)) for p in plans]
    assert keys == sorted(keys)
    fair = tour_plan(s, climb=True, fair=True)
    assert any(np.array_equal(p.u, fair.u) and np.array_equal(p.j, fair.j) for p in plans)


def test_a_route_longer_than_the_mission_can_fly_has_no_tour():
    """T = 20 s: 19 intervals at V_xy = 25 m/s cover 475 m, the 400 m from start to end but not the 601 m tour."""
    s = PAPER.replace(duration_s=20.0, u_hor_budget_w=400.0, j_hor_budget_w=400.0)
    assert tour_track(s) is None and tour_track(s, pull=0.0) is not None


class _Score:
    def __init__(self, feasible, asse, violations=None):
        self.feasible, self.asse, self.violations = feasible, asse, violations or {}


def test_the_ranking_puts_feasible_first_then_asse_then_the_least_excess():
    keys = [_rank(_Score(True, 5.0)), _rank(_Score(True, 6.0)), _rank(_Score(False, 9.0, {"r_min": 0.1})),
            _rank(_Score(False, 9.0, {"r_min": 0.05, "it": 0.01}))]
    assert sorted(range(4), key=keys.__getitem__) == [1, 0, 3, 2]


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000))
def test_the_search_never_ranks_below_the_fair_tour(seed):
    s = WIDE.sample(PAPER, np.random.default_rng(seed))
    searched, fair = searched_tour_plan(s), tour_plan(s, climb=True, fair=True)
    assert _rank(score_plan(s, searched)) <= _rank(score_plan(s, fair))


def test_where_the_fair_tour_breaks_r_min_the_search_finds_a_feasible_tour():
    """Eight GDs in 30 s (``val_wide_006``): the axis tour breaks U's budget, the fair tour falls back to the
    straight cruise and leaves GDs short of R_min; a pulled tour through the strongest GDs meets it."""
    from uav_secure_env.suites import load_suite

    s = load_suite("val-wide").scenarios["val_wide_006"]
    assert tour_track(s) is None
    assert not score_plan(s, tour_plan(s, climb=True, fair=True)).feasible
    plan = searched_tour_plan(s)
    assert score_plan(s, plan).feasible
    assert not np.array_equal(plan.u[:, :2], cruise_track(s, "u")[:, :2])


def test_the_searched_tour_is_a_registered_residual_base():
    assert "tour-search" in baselines.residual_bases()
    assert EnvConfig(residual_to="tour-search").residual_to == "tour-search"
    s = PAPER
    np.testing.assert_array_equal(baselines.get("tour-search").plan(s).u, searched_tour_plan(s).u)


@pytest.mark.parametrize("k", [2, 8])
def test_the_searched_tour_keeps_every_limit_but_r_min_by_construction(k):
    """Whatever the search picks, its tracks and powers come from the tour's own construction: kinematics, the
    four budgets, the average powers, IT and D_min hold on a draw of each extreme K (R_min is what it ranks)."""
    rng = np.random.default_rng(k)
    s = ScenarioRandomizer.wide(n_gds_range=(k, k)).sample(PAPER, rng)
    score = score_plan(s, searched_tour_plan(s))
    assert set(score.violations) <= {"r_min"}


def test_the_jammer_chases_e_within_its_limits():
    """With 30 W of J's horizontal budget to spare (the paper's 130 W leave 4) J reaches E's estimated track and
    stays below it beyond D_min; its track keeps V_xy, V_z, the band, its endpoints and both of its budgets."""
    s = PAPER.replace(j_hor_budget_w=160.0)
    chases = jammer_chase_tracks(s)
    assert len(chases) == len(CHASE_LEADS)
    j = chases[CHASE_LEADS.index(0)]  # the pursuit of E's estimate where it is now
    start, end = s.endpoints("j")
    np.testing.assert_allclose(j[[0, -1]], [start, end], atol=1e-9)
    step = np.diff(j, axis=0)
    assert np.hypot(step[:, 0], step[:, 1]).max() <= s.v_xy_max_mps * s.slot_s * (1 + 1e-12)
    assert np.abs(step[:, 2]).max() <= s.v_z_max_mps * s.slot_s * (1 + 1e-12)
    assert s.h_min_m <= j[:, 2].min() and j[:, 2].max() <= s.h_max_m
    e = s.e_track
    assert np.hypot(*(j[:, :2] - e[:, :2]).T).min() < 1.0
    assert np.linalg.norm(j - e, axis=1).min() >= s.d_min_m
    hor, ver = propulsion_profile(s, j, "j")
    assert hor.mean() <= s.j_hor_budget_w and ver.mean() <= s.j_ver_budget_w


def test_a_jammer_with_no_budget_to_spare_does_not_chase():
    """J's horizontal budget just above the least its straight flight needs: no pursuit fits."""
    s = PAPER.replace(j_hor_budget_w=PAPER.minimum_budgets("j")[0] * 1.0001)
    assert jammer_chase_tracks(s) == []


def test_a_leading_jammer_stays_near_e_longer():
    """Table III: J's least-power speed (10.2 m/s) is below E's 15 m/s, so J cannot shadow E. Heading for where E
    will be four slots on, J is passed by E and stays within 25 m of it more slots than the plain pursuit does; every
    lead's track keeps J's budgets and D_min, and the speeds are tried fastest first, from V_xy to below v*."""
    s = PAPER
    speeds = chase_speeds(s)
    assert speeds == sorted(speeds, reverse=True) and speeds[0] == s.v_xy_max_mps and speeds[-1] < 10.2
    chases = dict(zip(CHASE_LEADS, jammer_chase_tracks(s)))
    assert set(chases) == set(CHASE_LEADS)
    near = {lead: int((np.linalg.norm(j - s.e_track, axis=1) < 25.0).sum()) for lead, j in chases.items()}
    assert near[4] > near[0]
    for j in chases.values():
        hor, ver = propulsion_profile(s, j, "j")
        assert hor.mean() <= s.j_hor_budget_w and ver.mean() <= s.j_ver_budget_w
        assert np.linalg.norm(j - s.e_track, axis=1).min() >= s.d_min_m


class _Zeros:
    """A residual policy that replays its base: all-zero corrections."""

    def __init__(self, config):
        self.env_config = config

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros(9 + PAPER.n_gds, dtype=np.float32), state


def test_a_residual_policys_decision_time_counts_building_its_base():
    """``play`` adds the time to build the base's plan (the environment does it at reset for the policy) to the
    decision time, and reports it apart; zero corrections replay the searched tour's plan."""
    from agents.evaluation import play

    from uav_secure_env import core

    config = EnvConfig(residual_to="tour-search")
    residual = play(_Zeros(config), PAPER)
    assert 0.0 < residual.base_plan_s <= residual.decision_s
    assert residual.base_plan_s == core.residual_base_seconds(PAPER, config)
    assert residual.score.asse == pytest.approx(score_plan(PAPER, searched_tour_plan(PAPER)).asse, rel=1e-9)
    assert play(_Zeros(EnvConfig()), PAPER).base_plan_s == 0.0


def test_at_the_lowest_gamma_a_smaller_jammer_share_lets_the_gd_next_to_p_meet_r_min():
    """The paper's layout at Gamma = -120 dB: D1, 10 m from P, may transmit almost nothing. With J's interference
    within half of Gamma (the fair tour's share) no searched candidate meets R_min; with SEARCH_JAMMER_SHARE's 0.2
    the searched tour does."""
    from uav_secure_env.policies import climbing_plan
    from uav_secure_env.tour_search import SEARCH_JAMMER_SHARE

    s = PAPER.replace(gamma_db=-120.0)
    assert SEARCH_JAMMER_SHARE < 0.5
    assert score_plan(s, searched_tour_plan(s)).feasible
    u, j = tour_track(s), jammer_chase_tracks(s)[0]
    assert u is not None
    assert not score_plan(s, climbing_plan(s, u, j, fair=True, jammer_share=0.5)).feasible


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000))
def test_every_tour_is_at_least_its_waypoint_route_less_a_half_shuttle_per_gd(seed):
    """The premise of tour_track's early reject: a tour passes within half a shuttle (v* dt / 2) of each waypoint,
    so its length is at least start -> waypoints -> end less twice that per GD."""
    from uav_secure_env.policies import _grid_least_power_speed

    s = WIDE.sample(PAPER, np.random.default_rng(seed))
    half = 0.5 * _grid_least_power_speed(s, "u") * s.slot_s
    start, end = (p[:2] for p in s.endpoints("u"))
    for order in tour_orders(s).values():
        for pull in (1.0, 0.5):
            track = tour_track(s, order, pull)
            if track is None:
                continue
            gds = s.gd_xy[list(order)]
            foot = _foot(s, gds)
            route = np.vstack([start, foot + pull * (gds - foot), end])
            bound = np.linalg.norm(np.diff(route, axis=0), axis=1).sum() - 2 * half * len(order)
            assert np.linalg.norm(np.diff(track[:, :2], axis=0), axis=1).sum() >= bound - 1e-9
