"""Phase 1 (a start that misses R_min), several starts with a race, and the stop reasons of the solver."""

import json

import numpy as np
import pytest

from solvers import SolverError, SolverSettings, initial_plan, solve
from solvers.bcd import STOP_REASONS, BCDSolver
from solvers.phase1 import Targets, phase1_targets, r_min_shortfall
from uav_secure_env import score_plan


@pytest.fixture(scope="module")
def far(small):
    """``small`` with D2 moved 100 m off U's course: the straight start (and the tour, which does not
    fit U's budget and is the straight start) misses R_min."""
    return small.replace(gd_xy_m=((-40.0, 30.0), (40.0, -100.0)))


@pytest.fixture(scope="module")
def far_result(far):
    return solve(far, SolverSettings(starts=("straight", "tour")), use_cache=False)


def test_phase1_reaches_a_feasible_plan(far, far_result):
    for start in ("straight", "tour"):
        score = score_plan(far, initial_plan(far, "proposed", start))
        assert set(score.violations) == {"r_min"}, (start, score.violations)
    result = far_result
    score = score_plan(far, result.plan)
    assert result.feasible and score.feasible and result.asse == score.asse
    history = result.history
    assert history[0]["phase"] == 1 and history[0]["shortfall"] > 0 and not history[0]["feasible"]
    phase1 = [h for h in history if h["phase"] == 1]
    shortfalls = [h["shortfall"] for h in phase1]
    assert all(b <= a for a, b in zip(shortfalls, shortfalls[1:])), shortfalls  # the shortfall never grows
    first_feasible = next(i for i, h in enumerate(history) if h["feasible"])
    assert history[first_feasible]["shortfall"] == 0.0
    asse = [h["asse"] for h in history[first_feasible:]]  # from R_min on, Algorithm 1's monotone ASSE
    assert all(b >= a - 1e-12 for a, b in zip(asse, asse[1:])), asse
    assert all(h["phase"] == 2 for h in history[first_feasible + 1:])
    assert result.stop in STOP_REASONS and history[-1]["stop"] == result.stop
    summary = {d["start"]: d for d in result.starts}
    assert summary["tour"] == {"start": "tour", "same_as": "straight"}
    assert summary["straight"]["phase1_iterations"] >= 1 and summary["straight"]["start_shortfall"] > 0
    json.dumps(result.to_dict(), allow_nan=False)


def test_phase1_targets_keep_the_current_plan_feasible(far):
    plan = initial_plan(far, "proposed")
    score = score_plan(far, plan)
    targets = phase1_targets(far, score.gd_sse, 10.0)
    short = score.gd_sse < far.r_min_bps_hz
    assert short.any() and np.all(targets.r_req <= score.gd_sse)  # no GD has to rise within one subproblem
    assert np.all(targets.weight[short] == 10.0) and np.all(targets.weight[~short] == 1.0)
    assert np.all(targets.cap[short] == Targets.normal(far).r_req[short])
    assert r_min_shortfall(far, score) == pytest.approx(np.maximum(far.r_min_bps_hz - score.gd_sse, 0).sum())


def test_out_of_reach_r_min_names_the_smallest_shortfall(small):
    scenario = small.replace(r_min_bps_hz=50.0)
    with pytest.raises(SolverError, match=r"no feasible plan: phase 1 reached a smallest R_min shortfall of") as err:
        solve(scenario, SolverSettings(starts=("straight",), phase1_iterations=6), use_cache=False)
    message = str(err.value)
    assert "r_min (p01r" in message and "\n" not in message and "the straight start" in message
    shortfall = float(message.split("shortfall of ")[1].split()[0])
    start = score_plan(scenario, initial_plan(scenario, "proposed"))
    assert 0 < shortfall <= r_min_shortfall(scenario, start)
    assert "r_min" in err.value.violations["straight"]


def test_several_starts_keep_the_best(small):
    starts = ("straight", "tour:0", "tour:1")
    single = solve(small, SolverSettings(starts=("straight",)), use_cache=False)
    every = solve(small, SolverSettings(starts=starts, race_keep=len(starts)), use_cache=False)
    raced = solve(small, SolverSettings(starts=starts, race_iterations=2), use_cache=False)
    for result in (every, raced):
        assert result.feasible and score_plan(small, result.plan).feasible
        finished = [d for d in result.starts if d.get("feasible")]
        assert result.asse == max(d["asse"] for d in finished)
        assert result.start == max(finished, key=lambda d: d["asse"])["start"]
    assert every.asse >= single.asse - 1e-12  # every start ran to convergence, the straight one among them
    straight = next(d for d in every.starts if d["start"] == "straight")
    assert straight["asse"] == pytest.approx(single.asse, rel=1e-12) and straight["stop"] == single.stop
    stops = {d["start"]: d["stop"] for d in raced.starts}
    assert list(stops.values()).count("left after the race") == len(starts) - 1 or raced.stop == "converged"
    assert {d["stop"] for d in every.starts} <= {"converged", "iteration cap"}


def test_a_given_plan_is_one_more_start(small):
    given = initial_plan(small, "proposed", "tour:1")
    result = solve(small, SolverSettings(starts=("straight",), race_keep=2), use_cache=False, start_plan=given)
    names = [d["start"] for d in result.starts]
    assert names == ["straight", "given"]
    assert result.asse == max(d["asse"] for d in result.starts)
    other = solve(small, SolverSettings(starts=("straight",), race_keep=2), use_cache=False)
    assert other.cache_key != result.cache_key  # the given plan is part of the cache key


def test_typical_solves_end_by_the_stopping_rule(small):
    """P2.1 rejected in every iteration (its rounded schedule changes nothing) no longer keeps a run
    going to the cap: only a rejected trust-region block with a radius left to halve does."""
    solver = BCDSolver(small, SolverSettings(starts=("straight",)))
    outcome = solver.solve()
    assert outcome.history[-1]["stop"] == "converged"
    assert len(outcome.history) - 1 < SolverSettings().max_iterations


def test_bad_start_names_name_the_field():
    with pytest.raises(ValueError, match="settings.starts"):
        SolverSettings(starts=("spiral",))
    with pytest.raises(ValueError, match="settings.starts"):
        SolverSettings(starts=())
    with pytest.raises(ValueError, match="settings.race_keep"):
        SolverSettings(race_keep=0)
    assert SolverSettings(starts="tour").starts == ("tour",)


def test_duplicate_gd_positions_solve(small):
    """Two GDs at one position are a valid, degenerate scenario: BCD serves both (phase 1 where needed)."""
    twin = small.replace(gd_xy_m=(small.gd_xy_m[0], small.gd_xy_m[0]))
    result = solve(twin, use_cache=False)
    score = score_plan(twin, result.plan)
    assert score.feasible, score.violations
    assert np.all(score.gd_sse >= twin.r_min_bps_hz)
