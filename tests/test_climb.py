"""The climbing tour (``tour_plan(climb=True)``, ``residual_to="tour-climb"``): U's altitude of best rate per slot.

Hand-computed cases of :func:`~uav_secure_env.policies.climb_altitudes`' target, its constraints (climb rate,
endpoints, vertical budget, D_min below J and E) and properties over the scenario distribution.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_secure_env import Scenario, ScenarioRandomizer, physics, score_plan
from uav_secure_env.policies import CLIMB_CLEARANCE_M, CLIMB_GRID, climb_altitudes, tour_plan

PAPER = Scenario.paper_default()


def _hover_track(s: Scenario, xy, z: float) -> np.ndarray:
    track = np.zeros((s.n_slots, 3))
    track[:, :2], track[:, 2] = xy, z
    return track


def _far_jammer(s: Scenario) -> np.ndarray:
    return _hover_track(s, (1e4, 1e4), 50.0)


def _rate(s: Scenario, p, d, z):
    c = physics.channel_constants(s)
    return physics.rate_gd_to_u_lower_bound(p, d, z, rho0=c["rho0"], alpha_los=c["alpha_los"], plos_a=c["plos_a"],
                                            plos_b=c["plos_b"], noise_power=s.noise_power_w)


def test_above_the_gd_u_stays_low_and_away_from_it_climbs_to_the_best_rates_altitude():
    """Directly above the scheduled GD the lowest altitude has the best rate (LoS for sure, the shortest link);
    80 m away the best is higher, where a fine search puts it (within the grid's 1 m)."""
    s = PAPER
    n, p = s.n_slots, np.full(s.n_slots, 0.05)
    schedule = np.zeros(n, dtype=int)
    above = climb_altitudes(s, _hover_track(s, s.gd_xy[0], 30.0), _far_jammer(s), schedule, p)
    np.testing.assert_array_equal(above, np.full(n, s.h_min_m))
    away = climb_altitudes(s, _hover_track(s, s.gd_xy[0] + (80.0, 0.0), 30.0), _far_jammer(s), schedule, p)
    fine = np.linspace(s.h_min_m, s.h_max_m, 100_001)
    best = fine[np.argmax(_rate(s, 0.05, 80.0, fine))]
    assert s.h_min_m + 10.0 < best < s.h_max_m
    middle = away[n // 2]
    assert abs(middle - best) <= (s.h_max_m - s.h_min_m) / (CLIMB_GRID - 1)
    # it climbs and descends at V_z from and to the endpoints (30 m), flat at the target in between
    step = s.v_z_max_mps * s.slot_s
    assert away[0] == away[-1] == 30.0 and away[1] == 30.0 + step and away[-2] == 30.0 + step
    assert np.abs(np.diff(away)).max() <= step + 1e-12


def test_u_stays_below_a_jammer_overhead_by_d_min_and_the_clearance():
    """With J hovering right above U's track at 60 m, U may not climb into D_min (plus the clearance left for a
    residual agent's corrections) of it, though the rate alone would take it higher."""
    s = PAPER
    xy = s.gd_xy[0] + (80.0, 0.0)
    j = _hover_track(s, xy, 60.0)
    z = climb_altitudes(s, _hover_track(s, xy, 30.0), j, np.zeros(s.n_slots, dtype=int), np.full(s.n_slots, 0.05))
    assert z.max() <= 60.0 - s.d_min_m - CLIMB_CLEARANCE_M + 1e-9
    assert z.max() > 30.0  # it still climbs as far as it may
    bare = climb_altitudes(s, _hover_track(s, xy, 30.0), j, np.zeros(s.n_slots, dtype=int),
                           np.full(s.n_slots, 0.05), clearance_m=0.0)  # D_min itself: 5 m higher
    assert bare.max() == pytest.approx(z.max() + CLIMB_CLEARANCE_M, abs=1e-9) and bare.max() <= 60.0 - s.d_min_m + 1e-9


def test_u_stays_below_the_eavesdroppers_estimate_by_d_min_and_the_clearance():
    """The same ceiling under E's estimate: E hovering (start = end) 80 m from the GD at 70 m, right above U."""
    xy = PAPER.gd_xy[0] + (80.0, 0.0)
    s = PAPER.replace(e_start_m=(*xy, 70.0), e_end_m=(*xy, 70.0))
    z = climb_altitudes(s, _hover_track(s, xy, 30.0), _far_jammer(s), np.zeros(s.n_slots, dtype=int),
                        np.full(s.n_slots, 0.05))
    assert 30.0 < z.max() <= 70.0 - s.d_min_m - CLIMB_CLEARANCE_M + 1e-9


def test_a_tight_vertical_budget_pulls_the_climb_towards_the_straight_line():
    s = PAPER.replace(u_ver_budget_w=2.0)
    free = climb_altitudes(PAPER, _hover_track(s, s.gd_xy[0] + (80.0, 0.0), 30.0), _far_jammer(s),
                           np.zeros(s.n_slots, dtype=int), np.full(s.n_slots, 0.05))
    tight = climb_altitudes(s, _hover_track(s, s.gd_xy[0] + (80.0, 0.0), 30.0), _far_jammer(s),
                            np.zeros(s.n_slots, dtype=int), np.full(s.n_slots, 0.05))
    climb_power = s.weight("u") * np.maximum(np.diff(tight) / s.slot_s, 0.0).sum() / (s.n_slots - 1)
    assert climb_power <= 2.0 and tight.max() < free.max()


def test_on_the_paper_layout_the_climb_gains_on_the_tour():
    s = PAPER
    tour, climb = score_plan(s, tour_plan(s)), score_plan(s, tour_plan(s, climb=True))
    assert tour.feasible and climb.feasible
    assert climb.asse > tour.asse * 1.05  # 5.11 -> 5.51 bps/Hz here
    np.testing.assert_array_equal(tour_plan(s, climb=True).schedule, tour_plan(s).schedule)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_over_the_distribution_the_climb_is_feasible_and_every_slots_rate_at_least_the_tours(seed):
    """U starts and ends at H_min here, so the tour flies at H_min and the climb only rises towards each slot's best
    altitude: no slot's LoS-bound rate falls, so neither does any GD's SSE, and every constraint still holds."""
    s = ScenarioRandomizer().sample(PAPER, np.random.default_rng(seed))
    tour, climb = score_plan(s, tour_plan(s)), score_plan(s, tour_plan(s, climb=True))
    if not tour.feasible:
        return
    assert climb.feasible, [k for k, c in climb.constraints.items() if not c.satisfied]
    assert np.all(climb.slots["rate_u"] >= tour.slots["rate_u"] - 1e-12)
    assert climb.asse >= tour.asse - 1e-12




def test_rmin_schedule_by_hand_on_a_two_gd_table(monkeypatch):
    """Two GDs, four slots, R_min 1 bps/Hz: each GD's target is 4 x 1 x 1.02 = 4.08. All slots start on GD 0 (its
    total 10.5); GD 1 (0) takes slot 1 first (0.5 lost for 3.0 gained, the cheapest ratio), then, at 3.0, slot 2 (4.0
    for 2.0; slot 0 would cost 5.0 for 0.1, slot 3 gains nothing); then GD 0 has 6.0 and GD 1 5.0, and it stops."""
    from types import SimpleNamespace

    from uav_secure_env import policies

    table = np.array([[5.0, 0.1], [0.5, 3.0], [4.0, 2.0], [1.0, 0.0]])  # [slot, GD] secrecy SE
    monkeypatch.setattr(policies, "_average_powers", lambda s, j, sched, share=0.5: {"p_gd": np.zeros(4),
                                                                                      "p_j": np.zeros(4)})
    monkeypatch.setattr(policies.physics, "slot_outcome",
                        lambda s, u, j, e, p_gd, p_j, sched: SimpleNamespace(sse=table[np.arange(4), sched]))
    s = SimpleNamespace(n_slots=4, n_gds=2, r_min_bps_hz=1.0, p_gd_avg_w=0.05, p_gd_max_w=0.2, p_j_avg_w=0.025,
                        p_j_max_w=0.1, e_track=None)
    assert policies.rmin_schedule(s, None, None, np.zeros(4, dtype=int)).tolist() == [0, 1, 1, 0]
    assert policies.rmin_schedule(s, None, None, np.array([0, 1, 1, 0])).tolist() == [0, 1, 1, 0]  # met: as it is
    s.r_min_bps_hz = 2.0  # targets 8.16: GD 1 can reach 5.1 at most; it takes what keeps GD 0 above its own
    out = policies.rmin_schedule(s, None, None, np.zeros(4, dtype=int))
    assert out.tolist() == [0, 1, 0, 0]  # after slot 1 GD 0 has 10.0; slot 2 would leave it 6.0 < 8.16: stop


@pytest.mark.parametrize("seed", range(6))
def test_the_fair_tour_never_leaves_a_gd_further_short_of_r_min(seed):
    """On wide draws: a GD that met R_min under the climbing tour's schedule still does under the fair one, the total
    shortfall never grows, and where nothing was short the plan is the climbing tour's."""
    from uav_secure_env.policies import RMIN_MARGIN

    s = ScenarioRandomizer.wide().sample(Scenario.paper_default(), np.random.default_rng(100 + seed))
    climb, fair = score_plan(s, tour_plan(s, climb=True)), score_plan(s, tour_plan(s, climb=True, fair=True))
    target = s.r_min_bps_hz * (1.0 + RMIN_MARGIN)
    met = climb.gd_sse >= target
    assert np.all(fair.gd_sse[met] >= target - 1e-12)
    short = lambda x: np.maximum(s.r_min_bps_hz - x, 0.0).sum()  # noqa: E731
    assert short(fair.gd_sse) <= short(climb.gd_sse) + 1e-12
    if met.all():
        assert fair.asse == climb.asse
