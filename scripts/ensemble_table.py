"""The seeds of a generalist, their ensemble and its leave-one-out ensembles, graded on suites against BCD.

Run: ``python scripts/ensemble_table.py runs/ppo-general-seeds/ppo-general-seed{0,1,2,3,4}/best [--suites val test]``.

An ensemble is one policy made of several seeds (:mod:`agents.ensemble`), so its spread over seeds is measured
by ensembles of other seed sets: the full ensemble of the M members and the M ensembles that leave one member
out. For each suite the table is the grade table of ``evaluate.py`` (:mod:`agents.grade_table`), one row per
policy: feasible plans, the mean, median and interquartile mean (with its bootstrap 95 % interval over the
scenarios) of the ratio to each scenario's BCD over the feasible plans (the paper's metric; a grade only for a
feasible plan), the worst feasible plan and its scenario, and the score (0 for an infeasible plan). Then, for the
single members and the leave-one-out ensembles, their score's mean, min and max over those seeds or seed sets and
the IQM of the (seed set, scenario) scores with the stratified bootstrap 95 % interval
(:func:`agents.grade_table.over_seeds`). The leave-one-out ensembles share members, so their spread understates
that of independent seed sets.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents import EnsembleAgent, TrainedAgent  # noqa: E402
from agents.evaluation import bcd_references, grade_on_suite, left_out_line  # noqa: E402
from agents.grade_table import markdown_table, over_seeds, over_seeds_line, row_of_grade  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("members", nargs="+", help="agent folders, one per seed (each run's best/)")
    parser.add_argument("--suites", nargs="+", default=["val", "test"], help="suites to grade on (default: val test)")
    args = parser.parse_args()
    if len(args.members) < 3:
        parser.error("give at least 3 members (the leave-one-out ensembles need 2 each)")
    torch.set_num_threads(1)
    members = [TrainedAgent.load(m) for m in args.members]
    seeds = [m.settings.get("seed", i) for i, m in enumerate(members)]
    policies = {f"seed {s}": m for s, m in zip(seeds, members)}
    policies[f"ensemble of {len(members)} (seeds {', '.join(map(str, seeds))})"] = EnsembleAgent(members)
    for i, s in enumerate(seeds):
        policies[f"ensemble without seed {s}"] = EnsembleAgent(members[:i] + members[i + 1:])
    for name in args.suites:
        suite = load_suite(name)
        bcd, failed = bcd_references(suite.scenarios)  # the suite's shipped results
        graded = {sid: suite.scenarios[sid] for sid in bcd}
        grades = {label: grade_on_suite(p, graded, bcd) for label, p in policies.items()}
        rows = {label: row_of_grade(g) for label, g in grades.items()}
        print(f"\n## suite {name} ({len(bcd)} scenarios)\n")
        if failed:
            print(left_out_line(failed, name) + "\n")
        print(markdown_table(rows, order=list(rows), digits=2))
        for group, prefix in (("single seeds", "seed "), ("leave-one-out ensembles", "ensemble without")):
            t = over_seeds([g.scores for label, g in grades.items() if label.startswith(prefix)])
            print("\n" + over_seeds_line(f"{group} on {name}", t, len(bcd), digits=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
