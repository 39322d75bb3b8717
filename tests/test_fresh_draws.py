"""scripts/fresh_draws.py: the draws as a suite folder, then `python -m solvers suite` and `evaluate.py --suite DIR`."""

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.grade_table import markdown_table, rows_of_metrics
from uav_secure_env import Scenario, ScenarioRandomizer
from uav_secure_env.randomizer import fingerprint
from uav_secure_env.suites import held_out_fingerprints, load_suite

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "fresh_draws.py"


def _script():
    spec = importlib.util.spec_from_file_location("fresh_draws", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_draws_are_a_suite_folder_of_the_seeded_stream(tmp_path):
    fd = _script()
    suite = fd.write_draws(tmp_path / "draws", 3, 3)
    assert (tmp_path / "draws" / "suite.json").is_file() and suite.version == 1
    again = load_suite(str(tmp_path / "draws"))  # what `python -m solvers suite` and `evaluate.py --suite` read
    assert [e.id for e in again.entries] == ["draw_000", "draw_001", "draw_002"]
    rng = np.random.default_rng(3)  # the same draws as before the script became three commands
    randomizer = ScenarioRandomizer(exclude=held_out_fingerprints())
    assert list(again.scenarios.values()) == [randomizer.sample(Scenario.paper_default(), rng) for _ in range(3)]
    assert not {fingerprint(s) for s in again.scenarios.values()} & held_out_fingerprints()
    (tmp_path / "draws" / "bcd").mkdir()  # an earlier run's results: the folder is replaced whole
    fd.write_draws(tmp_path / "draws", 2, 3)
    assert sorted(p.name for p in (tmp_path / "draws" / "scenarios").iterdir()) == ["draw_000.json", "draw_001.json"]
    assert not (tmp_path / "draws" / "bcd").exists()


def test_wide_draws_are_stratified_by_k_from_the_wide_distribution(tmp_path):
    fd = _script()
    suite = fd.write_draws(tmp_path / "wide", 9, 11, wide=True)
    scenarios = list(suite.scenarios.values())
    assert [s.n_gds for s in scenarios] == [2, 3, 4, 5, 6, 7, 8, 2, 3]  # draw i has the (i mod 7)-th K
    index = json.loads((tmp_path / "wide" / "suite.json").read_text())
    assert [row["k"] for row in index["scenarios"]] == [s.n_gds for s in scenarios]
    rng = np.random.default_rng(11)  # one generator, each draw's K fixed before it is drawn
    wide = ScenarioRandomizer.wide(exclude=held_out_fingerprints())
    expected = [ScenarioRandomizer.wide(exclude=wide.exclude, n_gds_range=(k, k)).sample(Scenario.paper_default(), rng)
                for k in (2, 3, 4, 5, 6, 7, 8, 2, 3)]
    assert scenarios == expected
    assert len({s.gamma_w for s in scenarios}) == 9 and len({s.duration_s for s in scenarios}) == 9  # not the paper's
    assert "ScenarioRandomizer.wide()" in index["description"]
    assert fd.commands(["A"], "./w", Path("r"), 1, wide=True)[1][2:4] == ["A", "tour-search"]


def test_a_draw_that_is_a_test_scenario_is_redrawn(monkeypatch):
    fd = _script()
    first, second = fd.draw(2, 5)
    monkeypatch.setattr(fd, "held_out_fingerprints", lambda: frozenset({fingerprint(first)}))
    redrawn = fd.draw(2, 5)
    assert first not in redrawn and redrawn[0] == second  # the stream goes on past the excluded draw


def test_draw_only_writes_the_suite_and_prints_the_two_commands(tmp_path):
    out = tmp_path / "s"
    res = subprocess.run([sys.executable, str(SCRIPT), "--draw-only", "--n", "2", "--seed", "3", "--suite-out",
                          str(out), "--no-cache", "--jobs", "1"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert f"python -m solvers suite {out} --out {out}/bcd --jobs 1" in res.stdout
    assert f"python evaluate.py AGENT tour tour-climb --suite {out} --out {out}-report --figures none" in res.stdout
    assert "export UAV_SECURE_ENV_CACHE=$(mktemp -d)" in res.stdout  # --no-cache: one new cache for both
    assert len(load_suite(str(out)).entries) == 2 and not (out / "bcd").exists()
    for argv, message in ((["--n", "1", "--draw-only"], "--n must be >= 2"),
                          (["--n", "2"], "give at least one agent folder")):
        bad = subprocess.run([sys.executable, str(SCRIPT), *argv, "--suite-out", str(tmp_path / "x")], cwd=ROOT,
                             capture_output=True, text=True, timeout=120)
        assert bad.returncode == 2 and message in bad.stderr, bad.stderr
        assert not (tmp_path / "x").exists()


def test_fresh_draws_solve_through_the_suite_command_and_grade_through_evaluate(tmp_path):
    """End to end on two draws (BCD solves them here, ~4 s each; that a rerun reads them from the solver's cache is the
    suite command's own behaviour, tested in tests/test_solver.py)."""
    suite, report = tmp_path / "draws", tmp_path / "report"
    cmd = [sys.executable, str(SCRIPT), "models/ppo-general/seed0", "--n", "2", "--jobs", "1", "--seed", "3",
           "--suite-out", str(suite), "--out", str(report)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    assert re.search(r"^2 fresh draws \(seed 3\); BCD feasible on 2, .* \(2 solved in this run", res.stdout, re.M), \
        res.stdout
    assert f"$ python -m solvers suite {suite} --out {suite}/bcd --jobs 1" in res.stdout
    index = json.loads((suite / "bcd" / "index.json").read_text())  # the suite command's own output
    assert sorted(index["scenarios"]) == ["draw_000", "draw_001"] and index["suite"] == "fresh-draws-seed3-n2"
    # evaluate.py's report: the grade table of its summary, printed last
    metrics = json.loads((report / "metrics.json").read_text())
    summary = json.loads((report / "summary.json").read_text())
    assert summary == json.loads(json.dumps(rows_of_metrics(metrics)))
    assert set(summary) == {"seed0", "tour", "tour-climb"}
    for tag, data in metrics.items():  # graded against the BCD results the suite command wrote
        assert data["bcd_asse"] == pytest.approx(index["scenarios"][tag]["asse"], rel=1e-9)
    assert res.stdout.rstrip().endswith(markdown_table(summary))
    for name, row in summary.items():
        assert row["graded"] == 2 and 0 < row["worst"]["ratio"] <= row["mean_ratio"]  # (no cap: a local optimum)
        assert row["iqm_ci"][0] <= row["iqm_ratio"] <= row["iqm_ci"][1]
