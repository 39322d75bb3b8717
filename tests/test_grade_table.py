"""agents.grade_table: one grade table for evaluate.py, --seeds, the ensemble table and the fresh draws.

Its numbers by hand on a small synthetic set (feasible, infeasible, failed, no ratio), the same row through each
caller for the same data, and properties of a row. No training, no solving.
"""

import importlib.util
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents import grade_table as gt
from agents.evaluation import SuiteGrade
from agents.stats import summarize

ROOT = Path(__file__).resolve().parents[1]

# seven scenarios: four graded plans, one infeasible plan with a high ratio (never graded), a feasible plan where
# BCD's ASSE was 0 (no ratio), and one the policy failed to plan
RATIOS = {"a": 0.9, "b": 0.8, "c": 0.95, "d": 0.5, "e": 1.2, "f": None, "g": None}
FEASIBLE = {"a": True, "b": True, "c": True, "d": True, "e": False, "f": True, "g": False}
FAILED = ["g"]


def test_a_row_by_hand():
    row = gt.grade_row(RATIOS, FEASIBLE, FAILED)
    assert set(row) == set(gt.ROW_KEYS)
    assert (row["scenarios"], row["failed"], row["feasible"], row["graded"]) == (7, 1, 5, 4)
    assert row["feasible_fraction"] == pytest.approx(5 / 7, rel=1e-15)
    assert row["mean_ratio"] == pytest.approx((0.9 + 0.8 + 0.95 + 0.5) / 4, rel=1e-15)
    assert row["median_ratio"] == pytest.approx(0.85, rel=1e-15)  # 0.5 0.8 | 0.9 0.95
    assert row["iqm_ratio"] == pytest.approx(0.85, rel=1e-15)  # four values: the middle two
    assert row["worst"] == {"scenario": "d", "ratio": 0.5}  # the infeasible 1.2 and the failed one are not graded
    assert row["score"] == pytest.approx((0.9 + 0.8 + 0.95 + 0.5) / 7, rel=1e-15)  # 0 for e, f (no ratio) and g
    s = summarize([0.9, 0.8, 0.95, 0.5])  # the IQM's bootstrap interval over the graded scenarios
    assert row["iqm_ci"] == [s.iqm_ci_low, s.iqm_ci_high] and 0.5 <= s.iqm_ci_low <= 0.85 <= s.iqm_ci_high <= 0.95


def test_the_iqm_of_eight_known_values_is_the_mean_of_the_middle_four():
    values = {f"s{i}": v for i, v in enumerate([0.1, 0.8, 0.3, 0.5, 0.2, 0.7, 0.6, 0.4])}
    row = gt.grade_row(values, dict.fromkeys(values, True))
    assert row["iqm_ratio"] == pytest.approx((0.3 + 0.4 + 0.5 + 0.6) / 4, rel=1e-12)
    assert row["median_ratio"] == pytest.approx(0.45, rel=1e-12) and row["worst"] == {"scenario": "s0", "ratio": 0.1}


def test_rows_with_too_few_graded_plans():
    none = gt.grade_row({"a": 0.9, "b": None}, {"a": False, "b": False}, ["b"])
    assert none == {"scenarios": 2, "failed": 1, "feasible": 0, "feasible_fraction": 0.0, "graded": 0,
                    "mean_ratio": None, "median_ratio": None, "iqm_ratio": None, "iqm_ci": None, "score": 0.0,
                    "worst": None}
    assert gt.row_line("p", none) == "p: feasible 0/2, failed 1, no feasible plan to grade"
    one = gt.grade_row({"a": 0.9, "b": 0.7}, {"a": True, "b": False})
    assert one["iqm_ratio"] == one["mean_ratio"] == 0.9 and one["iqm_ci"] is None  # no interval from one scenario
    table = gt.markdown_table({"none": none, "one": one})
    assert table.splitlines()[2:] == ["| one | 1/2 (50 %) | 0 | 90.0 | 90.0 | 90.0 | 90.0 (a) | 45.0 |",
                                      "| none | 0/2 (0 %) | 1 | n/a | n/a | n/a | n/a | 0.0 |"]


@pytest.mark.parametrize("ratios, feasible, failed, message", [
    ({"a": 1.0}, {"b": True}, [], "same scenarios"),
    ({"a": 1.0}, {"a": True}, ["a"], "failed scenario"),
    ({"a": 1.0}, {"a": False}, ["z"], "failed scenario"),
])
def test_bad_rows_are_errors(ratios, feasible, failed, message):
    with pytest.raises(ValueError, match=message):
        gt.grade_row(ratios, feasible, failed)


def test_the_formatters():
    rows = {"low": gt.grade_row({"a": 0.5, "b": 0.6}, {"a": True, "b": True}),
            "high": gt.grade_row(RATIOS, FEASIBLE, FAILED)}
    assert gt.ranked(rows) == ["high", "low"]  # more feasible plans first
    ci = rows["high"]["iqm_ci"]
    lines = gt.markdown_table(rows, label="seed", extra={"steps": {"low": "200"}}).splitlines()
    assert lines[0] == ("| seed | feasible | failed | mean % of BCD | median | IQM [95 % CI] | worst % of BCD (scenario) "
                        "| score (%) | steps |")
    assert lines[1] == "|" + "---|" * 9
    assert lines[2] == (f"| high | 5/7 (71 %) | 1 | 78.8 | 85.0 | 85.0 [{100 * ci[0]:.1f}, {100 * ci[1]:.1f}] | "
                        "50.0 (d) | 45.0 |  |")
    assert lines[3].startswith("| low | 2/2 (100 %) | 0 | 55.0 | 55.0 | 55.0 [50.0, 60.0] | 50.0 (a) | 55.0 | 200 |")
    assert gt.markdown_table(rows, order=["low"], digits=2).splitlines()[2].startswith("| low | 2/2 (100 %) | 0 | 55.00")
    assert gt.row_line("high", rows["high"], "test") == (
        f"high on test: feasible 5/7, failed 1, mean 78.8 % of BCD, IQM 85.0 % [{100 * ci[0]:.1f}, "
        f"{100 * ci[1]:.1f}], worst 50.0 % (d)")
    csv_lines = gt.csv_table(rows).splitlines()
    assert csv_lines[0] == "policy," + ",".join(gt.CSV_COLUMNS)
    assert csv_lines[1].startswith("high,7,1,5,") and ",0.5,d," in csv_lines[1]


def test_over_seeds_is_the_stratified_summary_of_the_scores():
    from agents.stats import summarize_tasks

    scores = [{"b": 0.0, "a": 0.6}, {"a": 0.8, "b": 0.7}, {"b": 0.2, "a": 0.0}]
    s = gt.over_seeds(scores)
    assert s == summarize_tasks([[0.6, 0.0], [0.8, 0.7], [0.0, 0.2]])  # by scenario id, whatever each dict's order
    assert "IQM of the 6 (seed, scenario) scores" in gt.over_seeds_line("x", s, 2)
    with pytest.raises(ValueError, match="same scenarios"):
        gt.over_seeds([{"a": 1.0}, {"b": 1.0}])
    with pytest.raises(ValueError, match="at least 2 seeds"):
        gt.over_seeds([{"a": 1.0}])


# --- one source: evaluate.py's report, --seeds and the ensemble table give the same row for the same data -------

def _metrics(policies: dict[str, tuple[dict, dict, list]]) -> dict:
    """write_report's metrics for policies given as (ratios, feasible, failed) on the same scenarios."""
    tags = list(next(iter(policies.values()))[0])
    out = {}
    for tag in tags:
        rows = {}
        for name, (ratios, feasible, failed) in policies.items():
            rows[name] = ({"status": "failed", "message": "no", "feasible": False, "ratio_to_bcd": None}
                          if tag in failed else {"status": "ok", "feasible": feasible[tag],
                                                 "ratio_to_bcd": ratios[tag] if feasible[tag] else None})
        out[tag] = {"bcd_asse": 1.0, "policies": rows}
    return out


def test_the_report_and_evaluate_rows_are_the_grade_table():
    from agents.report import summarize_policies, summary_csv, summary_line, summary_table

    other = ({k: 0.7 for k in RATIOS}, dict.fromkeys(RATIOS, True), [])
    metrics = _metrics({"p": (RATIOS, FEASIBLE, FAILED), "q": other})
    summary = summarize_policies(metrics)
    # the infeasible plan's ratio is None in metrics (a report never grades it): the same row either way
    assert summary["p"] == gt.grade_row(RATIOS, FEASIBLE, FAILED) == gt.rows_of_metrics(metrics)["p"]
    assert summary["q"] == gt.grade_row(*other)
    assert summary_table(summary).endswith(gt.markdown_table(summary))
    assert summary_line("p", summary["p"]) == gt.row_line("p", summary["p"])
    assert summary_csv(summary) == gt.csv_table(summary)


def _suite_run(folder: Path, seed: int, ratios: dict, feasible: dict) -> None:
    """A finished train.py --randomize run graded on suite val (its summary.json), as --seeds reads it."""
    folder.mkdir(parents=True)
    grade = SuiteGrade(ratios, feasible)
    policy = {"feasible": grade.n_feasible, "scenarios": len(ratios), "score": grade.score,
              "mean_ratio_feasible": grade.mean_graded, "ratios": ratios, "feasible_by_scenario": feasible}
    (folder / "summary.json").write_text(json.dumps({
        "args": {"algo": "ppo", "seed": seed, "randomize": True, "total_timesteps": 200}, "train_s": 60.0,
        "suite": "val", "policies": {"best": policy, "final": policy}}))
    (folder / "learning_curve.csv").write_text("timesteps,wall_s,feasible_fraction,score,mean_ratio_all,ratio_to_bcd,"
                                               f"feasible\n100,1.0,0.5,0.1,0.5,0.1,False\n200,1.0,0.5,{grade.score},"
                                               "0.5,0.5,False\n")


def test_seeds_rows_are_the_grade_table(tmp_path):
    from agents.seeds import aggregate

    data = {0: (dict(RATIOS), dict(FEASIBLE)), 1: ({k: 0.6 for k in RATIOS}, dict.fromkeys(RATIOS, True))}
    runs = {s: tmp_path / f"ppo-general-seed{s}" for s in data}
    for s, (ratios, feasible) in data.items():
        _suite_run(runs[s], s, ratios, feasible)
    md = aggregate(tmp_path / "out", runs, flags=["--randomize"], machine="machine: test")
    report = json.loads((tmp_path / "out" / "seeds.json").read_text())
    for row, (ratios, feasible) in zip(report["seeds"], data.values()):
        # (a run's summary keeps no failures apart: a plan that failed is an infeasible one there)
        assert row["best_grade"] == gt.grade_row(ratios, feasible)
    rows = {str(s): gt.grade_row(*data[s]) for s in data}
    table = gt.markdown_table(rows, label="seed", order=list(rows)).splitlines()
    for line in table[2:]:  # the grade table's cells, then final/'s and the training's columns
        assert any(m.startswith(line[:-1]) for m in md.splitlines()), line
    assert gt.over_seeds_line("best/ over 2 seeds", gt.over_seeds([SuiteGrade(*d).scores for d in data.values()]),
                              len(RATIOS)) in md


def test_the_ensemble_table_rows_are_the_grade_table(monkeypatch, capsys):
    spec = importlib.util.spec_from_file_location("ensemble_table", ROOT / "scripts" / "ensemble_table.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    ids = [f"s{k}" for k in range(5)]

    def grade(policy, scenarios, bcd):  # each policy's grade from its members' seeds: no play, no solve
        seeds = [m.settings["seed"] for m in getattr(policy, "members", [policy])]
        ratios = {k: 0.8 + 0.01 * sum(seeds) + 0.02 * i for i, k in enumerate(ids)}
        return SuiteGrade(ratios, {k: i not in seeds for i, k in enumerate(ids)})

    monkeypatch.setattr(script, "TrainedAgent", SimpleNamespace(load=lambda m: SimpleNamespace(
        settings={"seed": int(m)})))
    monkeypatch.setattr(script, "EnsembleAgent", lambda members: SimpleNamespace(members=members))
    monkeypatch.setattr(script, "load_suite", lambda name: SimpleNamespace(scenarios=dict.fromkeys(ids)))
    monkeypatch.setattr(script, "bcd_references", lambda scenarios: (dict.fromkeys(scenarios, 1.0), {}))
    monkeypatch.setattr(script, "grade_on_suite", grade)
    monkeypatch.setattr(sys, "argv", ["ensemble_table.py", "0", "1", "2", "--suites", "val"])
    assert script.main() == 0
    out = capsys.readouterr().out
    member = lambda s: SimpleNamespace(settings={"seed": s})  # noqa: E731
    policies = {"seed 0": member(0), "seed 1": member(1), "seed 2": member(2),
                "ensemble of 3 (seeds 0, 1, 2)": SimpleNamespace(members=[member(0), member(1), member(2)]),
                "ensemble without seed 0": SimpleNamespace(members=[member(1), member(2)]),
                "ensemble without seed 1": SimpleNamespace(members=[member(0), member(2)]),
                "ensemble without seed 2": SimpleNamespace(members=[member(0), member(1)])}
    grades = {label: grade(p, None, None) for label, p in policies.items()}
    rows = {label: gt.grade_row(g.ratios, g.feasible) for label, g in grades.items()}
    assert gt.markdown_table(rows, order=list(rows), digits=2) in out
    singles = gt.over_seeds([grades[f"seed {s}"].scores for s in range(3)])
    assert gt.over_seeds_line("single seeds on val", singles, len(ids), digits=2) in out


# --- properties ----------------------------------------------------------------------------------------------

_plans = st.dictionaries(st.sampled_from([f"s{i}" for i in range(12)]),
                         st.tuples(st.one_of(st.none(), st.floats(0.0, 2.0)), st.booleans()), min_size=1)


@settings(max_examples=60, deadline=None)
@given(_plans)
def test_a_row_lies_within_its_graded_plans(plans):
    ratios, feasible = {k: r for k, (r, _) in plans.items()}, {k: f for k, (_, f) in plans.items()}
    row = gt.grade_row(ratios, feasible)
    graded = [r for k, r in ratios.items() if feasible[k] and r is not None]
    assert row["graded"] == len(graded) <= row["feasible"] <= row["scenarios"] == len(plans)
    if not graded:
        assert row["mean_ratio"] is row["iqm_ratio"] is row["worst"] is None and row["score"] == 0.0
        return
    low, high = min(graded), max(graded)
    tol = 1e-12
    for key in ("mean_ratio", "median_ratio", "iqm_ratio"):
        assert low - tol <= row[key] <= high + tol
    assert row["worst"]["ratio"] == low and feasible[row["worst"]["scenario"]]
    assert row["score"] <= row["mean_ratio"] + tol  # the score counts 0 for every plan without a grade
    if row["iqm_ci"] is not None:
        assert low - tol <= row["iqm_ci"][0] <= row["iqm_ci"][1] <= high + tol


@settings(max_examples=40, deadline=None)
@given(_plans, st.floats(0.0, 5.0))
def test_an_infeasible_plan_never_contributes_a_ratio(plans, other):
    ratios, feasible = {k: r for k, (r, _) in plans.items()}, {k: f for k, (_, f) in plans.items()}
    moved = {k: (other if not feasible[k] else r) for k, r in ratios.items()}  # any ratio on the infeasible plans
    assert gt.grade_row(moved, feasible) == gt.grade_row(ratios, feasible)
    assert gt.grade_row(ratios, feasible) == gt.row_of_grade(SuiteGrade(ratios, feasible))


def test_the_row_of_the_shipped_numbers_is_unchanged_by_the_table():
    """The old report summary's numbers (mean, median, IQM, CI, worst, score) for a fixed set, as numpy gives them."""
    values = np.linspace(0.8, 1.0, 9)
    ratios = {f"t{i}": float(v) for i, v in enumerate(values)}
    row = gt.grade_row(ratios, dict.fromkeys(ratios, True))
    assert row["mean_ratio"] == pytest.approx(0.9) and row["median_ratio"] == pytest.approx(0.9)
    assert row["iqm_ratio"] == pytest.approx(float(np.mean(values[2:7])))  # trim_mean(0.25) of 9: drops 2 each end
    assert row["score"] == pytest.approx(0.9) and row["worst"] == {"scenario": "t0", "ratio": 0.8}


def test_slices_by_k_and_by_gamma_bin_by_hand():
    """Four scenarios of K 2, 2, 5, 5 and Gamma -115, -105, -105, -91.5 dB: each slice's row is the row of its own
    scenarios, and the Gamma bins are the 10 dB bins they fall in (-110 dB read back from watts stays in its bin)."""
    scen = {t: SimpleNamespace(n_gds=k, gamma_w=10.0 ** (g / 10)) for t, k, g in
            (("a", 2, -115.0), ("b", 2, -105.0), ("c", 5, -105.0), ("d", 5, -91.5))}
    ratios, feasible = {"a": 0.9, "b": 0.8, "c": 0.7, "d": 1.2}, {"a": True, "b": True, "c": True, "d": False}
    metrics = {t: {"bcd_asse": 1.0, "policies": {"p": {"status": "ok", "ratio_to_bcd": ratios[t],
                                                      "feasible": feasible[t]}}} for t in scen}
    by_k = gt.slice_rows(metrics, scen, "k")
    assert list(by_k) == ["2", "5"]
    assert by_k["2"]["p"] == gt.grade_row({"a": 0.9, "b": 0.8}, {"a": True, "b": True})
    assert by_k["5"]["p"]["feasible"] == 1 and by_k["5"]["p"]["mean_ratio"] == pytest.approx(0.7, rel=1e-15)
    by_gamma = gt.slice_rows(metrics, scen, "gamma")
    assert list(by_gamma) == ["[-120, -110) dB", "[-110, -100) dB", "[-100, -90) dB"]
    assert by_gamma["[-110, -100) dB"]["p"]["scenarios"] == 2 and by_gamma["[-100, -90) dB"]["p"]["graded"] == 0
    assert gt.gamma_bin(-110.0) == "[-110, -100) dB" and gt.gamma_bin(10 * np.log10(10.0 ** -11.0)) == "[-110, -100) dB"
    table = gt.sliced_table(by_k, "K")
    assert table.splitlines()[0].startswith("| K · policy |") and "| 2 · p | 2/2 (100 %)" in table
