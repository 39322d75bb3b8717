"""Two evaluation reports of the same policies and scenarios, scenario by scenario: the largest relative difference of
each policy's ASSE and the scenarios whose feasibility differs (the search backends' gradings, session 18).

    python benchmarks/session18/compare_reports.py runs/eval18-test-wide-jax runs/eval18-test-wide-numpy
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path


def main(a: str, b: str) -> None:
    first, second = (json.loads((Path(p) / "metrics.json").read_text()) for p in (a, b))
    policies = sorted({name for data in first.values() for name in data["policies"]})
    for name in policies:
        pairs = [(first[s]["policies"][name], second[s]["policies"][name]) for s in first
                 if name in first[s]["policies"] and s in second and name in second[s]["policies"]]
        pairs = [(x, y) for x, y in pairs if x["status"] == y["status"] == "ok"]
        diff = max(abs(x["asse"] - y["asse"]) / abs(y["asse"]) for x, y in pairs)
        feasibility = [s for s in first if name in first[s]["policies"] and s in second
                       and first[s]["policies"][name].get("feasible") != second[s]["policies"][name].get("feasible")]
        decisions = [statistics.median(p[i]["decision_s"] for p in pairs) * 1e3 for i in (0, 1)]
        print(f"{name}: {len(pairs)} scenarios, largest relative ASSE difference {diff:.2e}, feasibility differs on "
              f"{len(feasibility)} {feasibility}, median decision {decisions[0]:.2f} ms ({a}) and {decisions[1]:.2f} ms "
              f"({b})")


if __name__ == "__main__":
    main(*sys.argv[1:3])
