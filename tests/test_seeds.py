"""Statistics over seeds: the stratified bootstrap, the aggregate of run folders, and ``train.py --seeds``."""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import train
from agents import seeds as seeds_mod
from agents.seeds import aggregate, train_flags
from agents.stats import iqm, stratified_bootstrap_ci, summarize_tasks

ROOT = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"
PAPER_HEADER = "timesteps,wall_s,return,asse,asse_exact,ratio_to_bcd,feasible"
SUITE_HEADER = "timesteps,wall_s,feasible_fraction,score,mean_ratio_all,ratio_to_bcd,feasible"


# --- the stratified bootstrap (agents.stats) ---------------------------------------------------------------

def test_stratified_bootstrap_by_hand():
    # task 1 is 0.5 for every seed, task 2 is [0, 0, 0, 1]: a resample draws k ones for task 2, k ~ Bin(4, 1/4)
    # (P = .316, .422, .211, .047, .004), and the IQM of the 8 pooled scores (the middle four) is
    # 0.25, 0.375, 0.5, 0.625, 0.75 for k = 0..4: the 2.5th percentile is 0.25, the 97.5th 0.625
    # (P(k <= 2) = .949 < .975 <= P(k <= 3) = .996). Task 1 never varies: a pooled bootstrap would go lower.
    scores = [[0.5, 0.0], [0.5, 0.0], [0.5, 0.0], [0.5, 1.0]]
    assert stratified_bootstrap_ci(scores) == (0.25, 0.625)
    s = summarize_tasks(scores)
    assert s.iqm == pytest.approx((0.0 + 0.5 + 0.5 + 0.5) / 4, rel=1e-15)  # sorted 0 0 0 .5 .5 .5 .5 1: middle four
    assert (s.n, s.mean, s.min, s.max) == (4, 0.375, 0.25, 0.75)  # over the seeds' mean scores
    assert s.iqm_ci_low <= s.iqm <= s.iqm_ci_high
    # one task, [0, 0, 0, 1]: the IQM of a resample is 0 for k <= 1 (P .738), 0.5 for k = 2 (.211), 1 above (.051)
    assert stratified_bootstrap_ci([[0.0], [0.0], [0.0], [1.0]], confidence=0.8) == (0.0, 0.5)
    assert stratified_bootstrap_ci([[0.3], [0.7]]) == (0.3, 0.7)  # (a, a), (a, b), (b, a), (b, b): a and b each 1/4


def test_constant_tasks_give_a_point_interval_and_the_bootstrap_is_seeded():
    scores = [[0.2, 0.9, 0.4]] * 3  # every seed the same on each task: every resample is the data
    iqm_all = iqm(np.ravel(scores))
    assert stratified_bootstrap_ci(scores) == pytest.approx((iqm_all, iqm_all), abs=1e-15)
    x = np.random.default_rng(1).random((5, 16))
    assert stratified_bootstrap_ci(x, seed=3) == stratified_bootstrap_ci(x, seed=3)
    assert stratified_bootstrap_ci(x, seed=3) != stratified_bootstrap_ci(x, seed=4)


@pytest.mark.parametrize("bad", [[[0.5, 0.6]], [0.5, 0.6], [[0.5], [float("nan")]], np.zeros((3, 0))])
def test_bad_scores_are_one_clear_error(bad):
    with pytest.raises(ValueError, match=r"scores: need a finite \[seeds, tasks\] array"):
        stratified_bootstrap_ci(bad)


@given(arrays(float, st.tuples(st.integers(2, 6), st.integers(1, 5)), elements=st.floats(0, 1)),
       st.floats(-2, 2), st.floats(0.1, 10))
def test_the_interval_lies_in_the_data_and_moves_with_it(scores, shift, scale):
    low, high = stratified_bootstrap_ci(scores, n_resamples=300)
    assert scores.min() - 1e-12 <= low <= high <= scores.max() + 1e-12
    # the same resamples (seeded) of an affine image of the scores: the affine image of the interval
    moved = stratified_bootstrap_ci(scale * scores + shift, n_resamples=300)
    assert moved == pytest.approx((scale * low + shift, scale * high + shift), abs=1e-9)


# --- the aggregate of run folders (agents.seeds.aggregate) -------------------------------------------------

def _paper_run(folder: Path, seed: int, best: float, feasible: bool, train_s: float, final: float | None = None):
    """A run folder as train.py leaves it on one scenario (summary.json, learning_curve.csv); BCD then was 9."""
    folder.mkdir(parents=True)
    policy = lambda asse, ok: {"asse": asse, "asse_exact": asse, "ratio_to_bcd": asse / 9.0,  # noqa: E731
                               "ratio_to_bcd_exact": asse / 9.0, "feasible": ok,
                               "violations": {} if ok else {"propulsion_hor_u": 4.9}, "return": asse}
    summary = {"args": {"algo": "ppo", "seed": seed, "scenario": None, "randomize": False, "total_timesteps": 7680},
               "train_s": train_s, "policies": {"bcd": policy(9.0, True), "best": policy(best, feasible),
                                                "final": policy(best if final is None else final, feasible)}}
    (folder / "summary.json").write_text(json.dumps(summary))
    rows = [f"{t},1.0,0.0,{a},{a},{a / 9.0},False" for t, a in ((2560, 1.0 + seed), (5120, 5.0), (7680, best))]
    (folder / "learning_curve.csv").write_text("\n".join([PAPER_HEADER, *rows]) + "\n")
    return summary


def _suite_run(folder: Path, seed: int, ratios: dict, feasible: dict, train_s: float):
    """A run folder as train.py --randomize leaves it (graded on a 4-scenario suite "val")."""
    folder.mkdir(parents=True)
    scores = [(r or 0.0) if feasible[k] else 0.0 for k, r in ratios.items()]
    graded = [r for k, r in ratios.items() if feasible[k] and r is not None]
    policy = {"feasible": sum(feasible.values()), "scenarios": 4, "score": sum(scores) / 4,
              "mean_ratio_feasible": sum(graded) / len(graded), "ratios": ratios, "feasible_by_scenario": feasible}
    summary = {"args": {"algo": "ppo", "seed": seed, "randomize": True, "total_timesteps": 200}, "train_s": train_s,
               "suite": "val", "policies": {"best": policy, "final": policy}}
    (folder / "summary.json").write_text(json.dumps(summary))
    rows = [f"{t},1.0,0.5,{v},0.5,{v},False" for t, v in ((100, 0.1 * seed), (200, policy["score"]))]
    (folder / "learning_curve.csv").write_text("\n".join([SUITE_HEADER, *rows]) + "\n")
    return summary


def test_paper_scenario_aggregate_by_hand(tmp_path):
    spec = {0: (9.0, True, 120.0), 1: (8.0, True, 132.0), 2: (9.5, True, 138.0), 3: (5.0, True, 150.0),
            4: (9.9, False, 144.0)}
    runs = {s: tmp_path / f"ppo-seed{s}" for s in spec}
    summaries = {s: _paper_run(runs[s], s, *spec[s]) for s in spec}
    md = aggregate(tmp_path, runs, flags=["--quick"], machine="machine: test", bcd_of=lambda path: 10.0)
    data = json.loads((tmp_path / "seeds.json").read_text())
    # re-graded against today's BCD (10), not the 9 they trained against; seed 4's best/ is infeasible: left out
    s = data["summary"]
    assert s["n"] == 4 and s["mean"] == pytest.approx((0.9 + 0.8 + 0.95 + 0.5) / 4, rel=1e-12)
    assert (s["min"], s["max"]) == pytest.approx((0.5, 0.95), rel=1e-12)
    assert s["iqm"] == pytest.approx((0.8 + 0.9) / 2, rel=1e-12)  # 4 values: the middle two
    assert s["iqm_ci_low"] <= s["iqm"] <= s["iqm_ci_high"]
    for row in data["seeds"]:
        best = summaries[row["seed"]]["policies"]["best"]
        assert (row["best_asse"], row["best_feasible"], row["best_violations"]) == \
               (best["asse"], best["feasible"], best["violations"])
        if best["feasible"]:
            assert row["best_ratio"] == pytest.approx(best["asse"] / 10.0, rel=1e-12)
        else:  # no grade for an infeasible plan
            assert row["best_ratio"] is None
        assert row["train_min"] == pytest.approx(summaries[row["seed"]]["train_s"] / 60, rel=1e-12)
        assert row["steps"] == 7680 and row["bcd_asse"] == 10.0 and row["bcd_asse_at_training"] == 9.0
    assert "| 2 | 95.0 | True | 95.0 | True | 2.3 | 7,680 |" in md
    # the seeds' best/ as one row of the grade table (agents.grade_table), the seeds in the place of scenarios
    assert "| best/ | 4/5 (80 %) | 0 | 78.8 | 85.0 | 85.0 [" in md and "| 50.0 (seed 3) | 63.0 |" in md
    assert data["grade"]["worst"] == {"scenario": "seed 3", "ratio": pytest.approx(0.5)}
    assert data["grade"]["iqm_ci"] == [s["iqm_ci_low"], s["iqm_ci_high"]] and "the runs trained against 9.0000" in md
    assert "seed 4: no feasible evaluation; best/ violates {'propulsion_hor_u': 4.9}" in md
    assert (tmp_path / "seeds.md").read_text() == md and "machine: test" in md
    assert (tmp_path / "learning_curves.png").read_bytes()[:8] == PNG
    assert not list(tmp_path.glob(".*.tmp"))


def test_suite_aggregate_is_stratified_over_scenarios(tmp_path):
    ids = ("val_000", "val_001", "val_002", "val_003")
    spec = {0: ((0.6, 0.5, 0.4, 0.7), (True, True, False, False)),   # scores .6 .5 0 0
            1: ((0.8, 0.7, 0.6, 0.5), (True, True, True, False)),    # .8 .7 .6 0
            2: ((0.3, None, 0.9, 0.2), (False, True, True, True))}   # 0 0 .9 .2 (feasible, but BCD's ASSE was 0)
    runs = {s: tmp_path / f"ppo-general-seed{s}" for s in spec}
    summaries = {s: _suite_run(runs[s], s, dict(zip(ids, r)), dict(zip(ids, f)), 60.0 * (s + 1))
                 for s, (r, f) in spec.items()}
    md = aggregate(tmp_path, runs, flags=["--randomize"], machine="machine: test")
    data = json.loads((tmp_path / "seeds.json").read_text())
    s = data["summary"]
    # per-seed scores .275, .525, .275; the 12 pooled sorted 0 0 0 0 0 .2 .5 .6 .6 .7 .8 .9, the middle six
    assert (s["n"], s["mean"], s["min"], s["max"]) == pytest.approx((3, (0.275 + 0.525 + 0.275) / 3, 0.275, 0.525))
    assert s["iqm"] == pytest.approx((0 + 0 + 0.2 + 0.5 + 0.6 + 0.6) / 6, rel=1e-12)
    scores = [[r["best_scores"][k] for k in ids] for r in data["seeds"]]
    assert scores == [[0.6, 0.5, 0.0, 0.0], [0.8, 0.7, 0.6, 0.0], [0.0, 0.0, 0.9, 0.2]]
    assert (s["iqm_ci_low"], s["iqm_ci_high"]) == stratified_bootstrap_ci(scores)
    assert s["iqm_ci_low"] <= s["iqm"] <= s["iqm_ci_high"]
    assert data["feasible"] == {"mean": pytest.approx(8 / 3), "min": 2, "max": 3}
    for row in data["seeds"]:
        best = summaries[row["seed"]]["policies"]["best"]
        assert (row["best_feasible"], row["best_score"], row["best_mean_ratio_feasible"]) == \
               (best["feasible"], best["score"], best["mean_ratio_feasible"])
        assert row["steps"] == 200 and row["train_min"] == row["seed"] + 1
    # each seed's best/ a row of the grade table (mean, median, IQM over its feasible plans), then final/'s columns
    assert "| 1 | 3/4 (75 %) | 0 | 70.0 | 70.0 | 70.0 [60.0, 80.0] | 60.0 (val_002) | 52.5 | 3/4 | 52.5 | 2.0 | 200 |" in md
    assert data["seeds"][2]["best_grade"]["graded"] == 2  # feasible on val_001, but BCD's ASSE was 0 there: no ratio
    assert "IQM of the 12 (seed, scenario) scores 31.7 %" in md
    assert (tmp_path / "learning_curves.png").read_bytes()[:8] == PNG


def test_curves_keep_the_last_row_of_a_step_and_the_band_is_over_seeds(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    (run / "learning_curve.csv").write_text(f"{PAPER_HEADER}\n10,1,0,1.0,1,0.1,False\n20,1,0,2.0,2,0.2,False\n"
                                            "20,1,0,3.0,3,0.3,False\n")  # the last evaluation at 20 comes after it
    x, y = seeds_mod._curve(run, lambda row: float(row["asse"]))
    assert x.tolist() == [10, 20] and y.tolist() == [1.0, 3.0]
    grid, (q1, med, q3) = seeds_mod._band({0: (np.array([0.0, 2.0]), np.array([0.0, 2.0])),
                                           1: (np.array([0.0, 1.0, 2.0]), np.array([1.0, 2.0, 3.0])),
                                           2: (np.array([0.0, 2.0, 3.0]), np.array([2.0, 4.0, 9.0]))})
    assert grid.tolist() == [0.0, 1.0, 2.0]  # the common range; seed 0 and 2 interpolated at 1
    assert med.tolist() == [1.0, 2.0, 3.0] and q1.tolist() == [0.5, 1.5, 2.5] and q3.tolist() == [1.5, 2.5, 3.5]


def test_aggregate_refuses_runs_of_different_kinds_or_scenarios(tmp_path):
    _paper_run(tmp_path / "a", 0, 9.0, True, 60.0)
    _suite_run(tmp_path / "b", 1, {"v": 0.5}, {"v": True}, 60.0)
    with pytest.raises(ValueError, match="mix training on one scenario"):
        aggregate(tmp_path / "o", {0: tmp_path / "a", 1: tmp_path / "b"}, machine="m", bcd_of=lambda p: 1.0)
    other = _paper_run(tmp_path / "c", 1, 9.0, True, 60.0)
    other["args"]["scenario"] = "elsewhere.json"
    (tmp_path / "c" / "summary.json").write_text(json.dumps(other))
    with pytest.raises(ValueError, match="different scenarios"):
        aggregate(tmp_path / "o", {0: tmp_path / "a", 1: tmp_path / "c"}, machine="m", bcd_of=lambda p: 1.0)


# --- train.py --seeds: flags, finished runs, failures, end to end ------------------------------------------

@pytest.mark.parametrize("argv, message", [
    (["--seeds", "0", "0"], "--seeds: must be distinct integers >= 0, got 0 0"),
    (["--seeds", "1", "-2"], "--seeds: must be distinct integers >= 0, got 1 -2"),
    (["--seeds", "0", "1", "--seed", "3"], "--seeds: not with --seed"),
    (["--seeds", "0", "--resume", "runs/none"], "--seeds: not with --resume"),
    (["--ray"], "--ray: only with --seeds"),
])
def test_bad_seed_flags_are_one_line_errors(argv, message):
    with pytest.raises(ValueError, match="^" + message.replace("-", r"\-").replace("+", r"\+")):
        train.parse_args(argv)


@pytest.mark.parametrize("argv, message", [(["--seeds", "x"], "error: error parsing --seeds: no type matching"),
                                           (["--algo", "a2c"], "error: invalid choice 'a2c' for argument '--algo'"),
                                           (["--ppo.learnin-rate", "1"], "error: Unrecognized options: "
                                                                         "--ppo.learnin-rate, 1; did you mean "
                                                                         "--ppo.learning-rate?")])
def test_malformed_flags_are_one_line_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        train.parse_args(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.startswith(message) and err.count("\n") == 1, err
    assert err.endswith("(see python train.py --help)\n")


def test_seed_flags_parse_and_the_others_go_to_every_run():
    args = train.parse_args(["--seeds", "3", "1", "--quick", "--ray"])
    assert (args.seeds, args.ray, args.force, args.seed) == ([3, 1], "", False, 0)
    assert train.parse_args(["--seeds", "0", "--ray", "10.0.0.1:6379"]).ray == "10.0.0.1:6379"
    argv = ["--seeds", "0", "1", "--out", "o", "--ray", "--force", "--randomize", "--algo", "sac",
            "--total-timesteps", "2560", "--env.enforce-budgets", "--sac.net-arch", "64", "64", "--env.rmin-penalty", "3"]
    args, given = train.parse(argv)
    assert train_flags(args, given) == ["--algo", "sac", "--total-timesteps", "2560", "--randomize", "--sac.net-arch",
                                        "64", "64", "--env.rmin-penalty", "3.0", "--env.enforce-budgets"]
    assert train.parse(train_flags(args, given))[0] == dataclasses.replace(args, seeds=None, out=None, ray=None,
                                                                            force=False)
    assert seeds_mod.default_out("sac", True) == "runs/sac-general-seeds"
    assert seeds_mod.default_out("ppo", False) == "runs/ppo-seeds"


def _finished_runs(out: Path, argv: list[str], seeds=(0, 1)) -> None:
    """Finished runs in ``out`` trained with the settings ``argv`` (+ --seeds) resolves to."""
    settings = train.summary_args(train.parse_args(argv))
    for s in seeds:
        _paper_run(out / f"ppo-seed{s}", s, 8.0 + 0.5 * s, True, 60.0)
        path = out / f"ppo-seed{s}" / "summary.json"
        summary = json.loads(path.read_text())
        summary["args"] = {**settings, "seeds": None, "seed": s, "out": str(out / f"ppo-seed{s}")}
        path.write_text(json.dumps(summary))


@pytest.fixture
def no_training(monkeypatch):
    """train.py --seeds in this process, with today's BCD at 10 and no subprocess allowed unless patched."""
    monkeypatch.setattr(seeds_mod, "present_bcd_asse", lambda path: 10.0)
    monkeypatch.setattr(seeds_mod, "describe_machine", lambda: "machine: test")

    def forbidden(*a, **k):
        raise AssertionError("a finished seed was retrained")

    monkeypatch.setattr(seeds_mod, "_run_logged", forbidden)


def test_finished_seeds_are_read_and_other_settings_are_an_error(tmp_path, no_training):
    argv = ["--seeds", "0", "1", "--out", str(tmp_path), "--quick"]
    _finished_runs(tmp_path, argv)
    assert train.main(argv) == 0
    data = json.loads((tmp_path / "seeds.json").read_text())
    assert [r["best_ratio"] for r in data["seeds"]] == [0.8, 0.85] and data["train_flags"] == ["--quick"]
    with pytest.raises(ValueError, match=r"ppo-seed0 holds a finished run with other settings \(total_timesteps "
                                         r"20000 there, 2560 here"):
        train.main([*argv, "--total-timesteps", "2560"])
    with pytest.raises(ValueError, match="env.enforce_budgets False there, True here"):
        train.main([*argv, "--env.enforce-budgets"])
    with pytest.raises(ValueError, match=r"ppo.net_arch \[64, 64\] there, \[32\] here"):
        train.main([*argv, "--ppo.net-arch", "32"])


def test_a_failed_seed_is_reported_and_the_others_aggregated(tmp_path, no_training, monkeypatch, capsys):
    argv = ["--seeds", "0", "1", "--out", str(tmp_path), "--quick"]
    _finished_runs(tmp_path, argv, seeds=(0,))
    calls = []
    monkeypatch.setattr(seeds_mod, "_run_logged", lambda cmd, log: calls.append((cmd, log)) or 3)
    assert train.main(argv) == 1
    (cmd, log), = calls
    assert cmd[1:] == [str(seeds_mod.TRAIN_SCRIPT), "--seed", "1", "--out", str(tmp_path / "ppo-seed1"), "--quick"]
    assert log == tmp_path / "ppo-seed1.log"
    data = json.loads((tmp_path / "seeds.json").read_text())
    assert [r["seed"] for r in data["seeds"]] == [0] and "exit code 3" in data["failed"]["1"]
    assert "seed 1 failed: exit code 3" in capsys.readouterr().err


def test_train_py_seeds_end_to_end(tmp_path, monkeypatch):
    """Two real seeds (one PPO rollout each), one after the other, then their aggregate; a rerun only reads."""
    out = tmp_path / "seeds"
    cmd = [sys.executable, str(ROOT / "train.py"), "--seeds", "0", "1", "--quick", "--total-timesteps", "2560",
           "--eval-freq", "2560", "--n-envs", "16", "--out", str(out)]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    data = json.loads((out / "seeds.json").read_text())
    assert data["command"].startswith("python train.py --seeds 0 1 --out") and "machine:" in data["machine"]
    assert data["train_flags"] == ["--total-timesteps", "2560", "--n-envs", "16", "--quick", "--eval-freq", "2560"]
    for row in data["seeds"]:
        run = out / f"ppo-seed{row['seed']}"
        assert (run / "best" / "model.zip").is_file() and (out / f"ppo-seed{row['seed']}.log").is_file()
        summary = json.loads((run / "summary.json").read_text())
        assert summary["args"]["seed"] == row["seed"] and summary["args"]["n_envs"] == 16
        for name in ("best", "final"):
            policy = summary["policies"][name]
            assert (row[f"{name}_asse"], row[f"{name}_feasible"]) == (policy["asse"], policy["feasible"])
            if policy["feasible"]:  # the same BCD
                assert row[f"{name}_ratio"] == pytest.approx(policy["ratio_to_bcd"], rel=1e-12)
            else:  # no grade for an infeasible plan
                assert row[f"{name}_ratio"] is None and policy["ratio_to_bcd"] is None
        assert row["train_min"] == summary["train_s"] / 60 and row["steps"] == 2560
    assert [r["seed"] for r in data["seeds"]] == [0, 1]
    assert (out / "seeds.md").is_file() and (out / "learning_curves.png").read_bytes()[:8] == PNG
    # the same command again reads the finished runs (no training) and writes the same aggregate
    monkeypatch.setattr(seeds_mod, "_run_logged", lambda *a, **k: pytest.fail("retrained a finished seed"))
    before = data["seeds"]
    assert train.main(cmd[2:]) == 0
    assert json.loads((out / "seeds.json").read_text())["seeds"] == before


def test_held_out_grades_play_each_seeds_best_agent_on_the_suite(tmp_path):
    """The held-out table of a distribution aggregate: each run's best/ graded on a suite, as grade_on_suite does."""
    import shutil

    from agents import TrainedAgent
    from agents.evaluation import grade_on_suite
    from solvers import solve
    from uav_secure_env.suites import load_suite

    runs = {}
    for seed in (0, 1):
        runs[seed] = tmp_path / f"run{seed}"
        shutil.copytree(Path(__file__).resolve().parents[1] / "models" / "ppo", runs[seed] / "best")
    lines, report = seeds_mod.held_out_grades(runs, "val")
    suite = load_suite("val")
    expected = grade_on_suite(TrainedAgent.load(runs[0] / "best"), suite.scenarios,
                              {k: solve(s).asse for k, s in suite.scenarios.items()})
    assert [r["feasible"] for r in report["seeds"]] == [expected.n_feasible] * 2
    assert report["seeds"][0]["score"] == expected.score
    assert report["summary"]["iqm"] == pytest.approx(iqm([[v] for v in report["seeds"][0]["scores"].values()] * 2))
    assert any(line.startswith("| 1 |") for line in lines)
    from agents.grade_table import row_of_grade

    assert report["seeds"][1]["grade"] == row_of_grade(expected)  # the grade table's row, as evaluate.py's
