"""Water-filled powers (``power_fill``): the limits they keep, the Lagrangian optimality on their grid, the ranking."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uav_secure_env import Scenario, ScenarioRandomizer, physics, score_plan
from uav_secure_env.policies import tour_plan
from uav_secure_env.power_fill import FILL_GRID, fill_one_power, fill_powers, rank

PAPER = Scenario.paper_default()
PLAN = tour_plan(PAPER, climb=True, fair=True)


def _interference(s: Scenario, plan) -> np.ndarray:
    out = physics.slot_outcome(s, plan.u, plan.j, s.e_track, plan.p_gd, plan.p_j, plan.schedule)
    return out.interference


def _gd_table(s: Scenario, plan):
    """The fill's grid of GD powers and their secrecy SE, recomputed here: ``[G, N]`` each."""
    jam = physics.jammer_interference_at_pu(plan.p_j, np.hypot(*(plan.j[:, :2] - s.pu_xy).T), plan.j[:, 2],
                                            **physics.channel_constants(s))
    gain = s.gd_pu_mean_gain[np.maximum(plan.schedule, 0)]
    cap = np.where(plan.schedule >= 0, np.clip((s.gamma_w * (1 - 1e-6) - jam) / gain, 0, s.p_gd_max_w), 0.0)
    grid = np.linspace(0, 1, FILL_GRID)[:, None] * cap
    sse = np.stack([physics.slot_outcome(s, plan.u, plan.j, s.e_track, g, plan.p_j, plan.schedule).sse for g in grid])
    return grid, sse


@pytest.mark.parametrize("which", ["gd", "j"])
def test_filled_powers_keep_the_averages_peaks_it_and_idle_slots(which):
    s = PAPER
    filled = fill_one_power(s, PLAN, which)
    assert filled.p_gd.mean() <= s.p_gd_avg_w and filled.p_j.mean() <= s.p_j_avg_w
    assert filled.p_gd.max() <= s.p_gd_max_w and filled.p_j.max() <= s.p_j_max_w
    assert filled.p_gd.min() >= 0 and filled.p_j.min() >= 0
    assert np.all(_interference(s, filled) <= s.gamma_w)
    assert np.all(filled.p_gd[PLAN.schedule < 0] == 0)
    kept = "p_j" if which == "gd" else "p_gd"
    np.testing.assert_array_equal(getattr(filled, kept), getattr(PLAN, kept))


def test_the_budget_binds_on_the_paper_scenario_and_is_spent_almost_in_full():
    """P_K^max is 4 P_K^ave: the unpriced allocation (every slot's best power) breaks the average, so the price
    is positive and the filled average is within one grid step of P_K^ave."""
    s = PAPER
    grid, sse = _gd_table(s, PLAN)
    assert grid[np.argmax(sse, axis=0), np.arange(s.n_slots)].mean() > s.p_gd_avg_w
    filled = fill_one_power(s, PLAN, "gd")
    assert s.p_gd_avg_w - grid[1].max() <= filled.p_gd.mean() <= s.p_gd_avg_w


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, FILL_GRID - 1), min_size=40, max_size=40))
def test_no_grid_allocation_with_no_more_power_has_more_secrecy(levels):
    """Weak duality: the fill maximises SE_n(p) - lambda p slot by slot on the grid, so any grid allocation p' with
    sum p' <= sum p has sum SE(p') <= sum SE(p) + lambda (sum p' - sum p) <= sum SE(p)."""
    s = PAPER
    grid, sse = _gd_table(s, PLAN)
    filled = fill_one_power(s, PLAN, "gd")
    own = physics.slot_outcome(s, PLAN.u, PLAN.j, s.e_track, filled.p_gd, PLAN.p_j, PLAN.schedule).sse.sum()
    slots = np.arange(s.n_slots)
    other = np.array(levels)
    power = grid[other, slots]
    while power.sum() > filled.p_gd.sum():  # lower the largest until it uses no more power than the fill
        i = int(np.argmax(power))
        other[i] -= 1
        power = grid[other, slots]
    assert sse[other, slots].sum() <= own + 1e-9


@settings(max_examples=8, deadline=None)
@given(st.integers(0, 10_000))
def test_filling_never_ranks_a_plan_lower(seed):
    s = ScenarioRandomizer.wide().sample(PAPER, np.random.default_rng(seed))
    plan = tour_plan(s, climb=True, fair=True)
    assert rank(score_plan(s, fill_powers(s, plan))) <= rank(score_plan(s, plan))


def test_a_wrong_power_name_is_one_line():
    with pytest.raises(ValueError, match="which: must be 'gd' or 'j'"):
        fill_one_power(PAPER, PLAN, "u")
