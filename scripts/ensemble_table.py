"""The seeds of a generalist, their ensemble and its leave-one-out ensembles, graded on suites against BCD.

Run: ``python scripts/ensemble_table.py runs/ppo-general-seeds/ppo-general-seed{0,1,2,3,4}/best [--suites val test]``.

An ensemble is one policy made of several seeds (:mod:`agents.ensemble`), so its spread over seeds is measured
by ensembles of other seed sets: the full ensemble of the M members and the M ensembles that leave one member
out. For each suite the table gives, per policy: feasible plans, the mean ratio to each scenario's BCD (the
paper's metric, feasible plans only), the worst feasible plan, the score (0 for an infeasible plan) and the
interquartile mean over scenarios with its bootstrap 95 % interval (``agents.stats.summarize``), and for the
single members and the leave-one-out ensembles their mean and IQM over those seeds or seed sets with the
stratified bootstrap 95 % interval over (seed set, scenario) scores (``agents.stats.summarize_tasks``). The
leave-one-out ensembles share members, so their spread understates that of independent seed sets.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents import EnsembleAgent, TrainedAgent  # noqa: E402
from agents.evaluation import grade_on_suite  # noqa: E402
from agents.stats import summarize, summarize_tasks  # noqa: E402
from solvers import solve  # noqa: E402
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
        bcd = {k: solve(s).asse for k, s in suite.scenarios.items()}  # the suite's shipped results
        grades = {label: grade_on_suite(p, suite.scenarios, bcd) for label, p in policies.items()}
        print(f"\n## suite {name} ({len(bcd)} scenarios)\n")
        print("| policy | feasible | mean % of BCD (feasible) | worst feasible (scenario) | score | IQM over "
              "scenarios [95 % CI] |")
        print("|---|---|---|---|---|---|")
        for label, g in grades.items():
            worst = g.worst
            s = summarize(list(g.scores.values()))
            print(f"| {label} | {g.n_feasible}/{len(g.ratios)} | {100 * (g.mean_graded or 0):.2f} | "
                  f"{100 * worst[1]:.1f} ({worst[0]}) | {100 * g.score:.2f} | {100 * s.iqm:.2f} "
                  f"[{100 * s.iqm_ci_low:.2f}, {100 * s.iqm_ci_high:.2f}] |")
        for group, prefix in (("single seeds", "seed "), ("leave-one-out ensembles", "ensemble without")):
            rows = np.array([[v for v in g.scores.values()] for label, g in grades.items() if label.startswith(prefix)])
            t = summarize_tasks(rows)
            print(f"\n{group} on {name}: score mean {100 * t.mean:.2f} % (min {100 * t.min:.2f}, max "
                  f"{100 * t.max:.2f}); IQM of the {rows.size} (seed set, scenario) scores {100 * t.iqm:.2f} % "
                  f"(stratified bootstrap 95 % CI {100 * t.iqm_ci_low:.2f}-{100 * t.iqm_ci_high:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
