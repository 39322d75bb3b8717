"""The shipped suites: scenarios, held-out seeds, shipped BCD results, and evaluate.py --suite."""

import json
import subprocess
import sys

import numpy as np
import pytest

from solvers import SolveResult, SolverSettings, cache_key, solve
from solvers.result import SOLVER_REVISION
from solvers.shipped import RESCORE_REL, shipped_index, shipped_result
from uav_secure_env import Scenario, ScenarioRandomizer, score_plan
from uav_secure_env.suites import (SUITE_STREAMS, available_suites, draw_suite_scenarios, fingerprint,
                                   held_out_fingerprints, load_suite)


def test_shipped_suites_and_their_sizes(scenario):
    assert set(available_suites()) >= {"paper", "test", "val"}
    paper = load_suite("paper")
    assert paper.version == 1 and paper.scenarios["default"] == scenario
    assert paper.scenarios["gamma_m115db"] == scenario.replace(gamma_db=-115.0)
    assert len(load_suite("test").entries) >= 64 and len(load_suite("val").entries) >= 16


@pytest.mark.parametrize("name", sorted(SUITE_STREAMS))
def test_randomized_suites_are_the_documented_draws(name):
    """The shipped scenario files are the draws of their stream (to rounding: the trigonometry is libm's)."""
    suite = load_suite(name)
    again = draw_suite_scenarios(name, len(suite.entries))
    for entry, drawn in zip(suite.entries, again):
        for key in ("gd_xy_m", "pu_xy_m", "e_start_m", "e_end_m"):
            np.testing.assert_allclose(getattr(entry.scenario, key), getattr(drawn, key), rtol=1e-12, atol=1e-9)
        assert entry.scenario.replace(gd_xy_m=drawn.gd_xy_m, pu_xy_m=drawn.pu_xy_m, e_start_m=drawn.e_start_m,
                                      e_end_m=drawn.e_end_m) == drawn


def test_held_out_scenarios_never_come_from_training_seeds(scenario):
    """Training draws (an env reset with seed s draws from default_rng(s)) miss the test suite and val."""
    held_out = held_out_fingerprints()
    assert len(held_out) == len(load_suite("test").entries) + len(load_suite("test-wide").entries)
    val = {fingerprint(e.scenario) for name in ("val", "val-wide") for e in load_suite(name).entries}
    assert not held_out & val
    randomizer = ScenarioRandomizer()
    training = {fingerprint(randomizer.sample(scenario, np.random.default_rng(s))) for s in range(2000)}
    assert len(training) == 2000 and not training & held_out


@pytest.mark.parametrize("name", ["paper", "test", "val"])
def test_every_scenario_has_a_shipped_bcd_result_that_rescores(name):
    suite = load_suite(name)
    solved = 0
    for entry in suite.entries:
        path = suite.bcd_result_path(entry.id)
        data = json.loads(path.read_text())
        assert Scenario.from_dict(data["scenario"]) == entry.scenario, entry.id
        if "plan" not in data:  # a recorded refusal: it says why
            assert data["status"] != "ok" and data["message"], entry.id
            continue
        result = SolveResult.from_dict(data)
        assert result.versions["solver_revision"] == str(SOLVER_REVISION), entry.id
        assert result.cache_key == cache_key(entry.scenario, result.settings)
        score = score_plan(entry.scenario, result.plan)
        assert score.feasible, (entry.id, score.violations)
        assert score.asse == pytest.approx(result.asse, rel=RESCORE_REL), entry.id
        assert shipped_result(entry.scenario, result.settings).asse == result.asse
        solved += 1
    assert solved >= 0.95 * len(suite.entries)


def test_shipped_results_are_found_by_cache_key(scenario):
    assert shipped_result(scenario, SolverSettings()) is not None
    assert solve(scenario).source == "shipped"  # its time is that of the solve that made it, and it says so
    assert shipped_result(scenario.replace(r_e_m=11.0), SolverSettings()) is None  # not a suite scenario
    assert len(shipped_index()) >= 80


def test_evaluate_on_a_suite_uses_the_shipped_results(tmp_path):
    out = tmp_path / "eval"
    env = {"UAV_SECURE_ENV_CACHE": str(tmp_path / "empty-cache")}
    import os

    res = subprocess.run([sys.executable, "evaluate.py", "bcd", "heuristic", "--suite", "paper", "--out", str(out)],
                         capture_output=True, text=True, env={**os.environ, **env}, timeout=300)
    assert res.returncode == 0, res.stderr
    assert not (tmp_path / "empty-cache").exists()  # nothing was solved
    summary = json.loads((out / "summary.json").read_text())
    assert summary["bcd"]["scenarios"] == 5 and summary["bcd"]["mean_ratio"] == pytest.approx(1.0)
    assert "## Summary over the scenarios" in (out / "report.md").read_text()


def test_a_failed_scenario_is_a_row_not_an_abort(small, tmp_path):
    folder = tmp_path / "suite"
    folder.mkdir()
    small.save(folder / "fine.json")
    small.replace(r_min_bps_hz=50.0).save(folder / "impossible.json")
    out = tmp_path / "eval"
    res = subprocess.run([sys.executable, "evaluate.py", "bcd", "heuristic", "--suite", str(folder), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["impossible"]["bcd_asse"] is None and metrics["impossible"]["policies"]["bcd"]["status"] == "failed"
    assert "r_min" in metrics["impossible"]["policies"]["bcd"]["message"]
    assert metrics["impossible"]["policies"]["heuristic"]["ratio_to_bcd"] is None
    assert metrics["fine"]["policies"]["bcd"]["ratio_to_bcd"] == pytest.approx(1.0)
    assert "failed:" in (out / "report.md").read_text()


def test_unknown_suite_is_one_line(tmp_path):
    res = subprocess.run([sys.executable, "evaluate.py", "bcd", "--suite", "nope", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.strip().startswith("error: suite: 'nope'")
    assert "Traceback" not in res.stderr


def test_randomizer_redraws_excluded_scenarios(scenario):
    first = ScenarioRandomizer().sample(scenario, np.random.default_rng(5))
    guarded = ScenarioRandomizer(exclude=frozenset({fingerprint(first)}))
    again = guarded.sample(scenario, np.random.default_rng(5))
    assert fingerprint(again) != fingerprint(first)
    with pytest.raises(ValueError, match="randomizer.exclude"):
        ScenarioRandomizer(exclude=frozenset({1}))
