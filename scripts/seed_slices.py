"""Seeds of one agent over the slices of a suite (by K, by Gamma bin): each seed's row and the statistics over seeds.

Run: ``python scripts/seed_slices.py REPORT [--suite test-wide] [--policies NAME ...] [--by k gamma]``

``REPORT`` is an ``evaluate.py`` report folder of the seeds on one suite (``python evaluate.py
RUN/ppo-general-seed0/best RUN/ppo-general-seed1/best ... --suite test-wide --out REPORT``: its ``metrics.json``);
``--policies`` names the seeds' policies in it (default: every policy but ``bcd``). Scenarios BCD has no plan for are left out. For each slice (and
for the whole suite): per seed the grade table's row (feasible, mean and worst % of BCD over its feasible plans), and
over the seeds the mean, min and max of the seeds' scores (0 for an infeasible plan) and the IQM of the (seed,
scenario) scores with its stratified bootstrap 95 % interval (:func:`agents.grade_table.over_seeds`). Then, by K, each
seed's median decision time per episode (``play``'s ``decision_s``: its ``predict`` calls and a residual base's
plan, from the report) against BCD's median solve time (``timings.total_s`` of the suite's shipped results, solved
on the machine that solved them, ``benchmarks/session15/solve_wide_suites.txt`` for the wide suites) and their
ratio.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.evaluation import SuiteGrade  # noqa: E402
from agents.grade_table import SLICINGS, over_seeds, pct, row_of_grade, slice_groups  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402


def seed_table(metrics: dict, scenarios: dict, names: list[str], slicing: str | None) -> list[str]:
    """The Markdown lines of one slicing's table (``None``: the whole suite as one slice)."""
    solved = {t: d for t, d in metrics.items() if d.get("bcd_asse") is not None and "bcd_failed" not in d}
    column = "suite" if slicing is None else SLICINGS[slicing][0]
    groups = {"all": solved} if slicing is None else slice_groups(solved, scenarios, slicing)
    head = [column, "scenarios", *(f"{n}: feasible, mean %, worst %" for n in names),
            "score over seeds: mean (min-max)", "IQM of (seed, scenario) scores [95 % CI]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, tags in groups.items():
        cells, scores = [], []
        for n in names:
            grade = SuiteGrade({t: solved[t]["policies"][n]["ratio_to_bcd"] for t in tags},
                               {t: bool(solved[t]["policies"][n]["feasible"]) for t in tags})
            row = row_of_grade(grade)
            worst = row["worst"]["ratio"] if row["worst"] else None
            cells.append(f"{row['feasible']}/{row['scenarios']}, {pct(row['mean_ratio'])}, {pct(worst)}")
            scores.append(grade.scores)
        s = over_seeds(scores)
        lines.append(f"| {label} | {len(tags)} | " + " | ".join(cells) + f" | {pct(s.mean)} ({pct(s.min)}-"
                     f"{pct(s.max)}) | {pct(s.iqm)} [{pct(s.iqm_ci_low)}, {pct(s.iqm_ci_high)}] |")
    return lines


def timing_table(metrics: dict, suite, names: list[str]) -> list[str]:
    """By K: each seed's median ``decision_s`` per episode, BCD's median solve time (shipped) and the ratio."""
    import json as _json

    import numpy as np

    by_k: dict[int, list[str]] = {}
    for tag in metrics:
        if metrics[tag].get("bcd_asse") is not None:
            by_k.setdefault(suite.scenarios[tag].n_gds, []).append(tag)
    lines = ["| K | BCD solve: median s | " + " | ".join(f"{n}: median decision s (x faster)" for n in names) + " |",
             "|" + "---|" * (2 + len(names))]
    for k, tags in sorted(by_k.items()):
        bcd = float(np.median([_json.loads(suite.bcd_result_path(t).read_text())["timings"]["total_s"] for t in tags]))
        cells = []
        for n in names:
            d = float(np.median([metrics[t]["policies"][n]["decision_s"] for t in tags]))
            cells.append(f"{d * 1e3:.2f} ms ({bcd / d:,.0f}x)")
        lines.append(f"| {k} | {bcd:.2f} | " + " | ".join(cells) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("report", help="an evaluate.py report folder of the seeds on one suite")
    parser.add_argument("--suite", default="test-wide", help="the suite the report is over (default: test-wide)")
    parser.add_argument("--policies", nargs="+", help="the seeds' policy names in the report (default: all but bcd)")
    parser.add_argument("--by", nargs="+", choices=sorted(SLICINGS), default=list(SLICINGS), help="slicings")
    args = parser.parse_args()
    metrics = json.loads((Path(args.report) / "metrics.json").read_text())
    suite = load_suite(args.suite)
    scenarios = suite.scenarios
    missing = sorted(set(metrics) - set(scenarios))
    if missing:
        parser.error(f"report {args.report}: scenarios {missing[:3]} are not in suite {args.suite}")
    names = args.policies or [n for n in next(iter(metrics.values()))["policies"] if n != "bcd"]
    if len(names) < 2:
        parser.error(f"need at least 2 seeds' policies in the report, got {names}")
    print(f"{len(names)} seeds ({', '.join(names)}) on suite {args.suite}; % of each scenario's BCD\n")
    for slicing in [None, *args.by]:
        print("\n".join(seed_table(metrics, scenarios, names, slicing)) + "\n")
    print("Decision time per episode against BCD's solve time, by K:\n")
    print("\n".join(timing_table(metrics, suite, names)))


if __name__ == "__main__":
    main()
