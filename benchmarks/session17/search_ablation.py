"""What each step of the searched tour gives (issue #24): ``python benchmarks/session17/search_ablation.py [SUITE]``.

On each scenario of SUITE (default ``val-wide``) with a shipped BCD result, the plan after each step of
``uav_secure_env.tour_search.searched_tour_plan`` (its switches ``chase``, ``passing``, ``fill``), scored by
``score_plan`` against BCD's ASSE:

1. ``tour-fair``: the fair climbing tour (axis order, J cruising);
2. ``+ orders``: the best over the searched orders and pulls, J cruising (J's share of Gamma ``SEARCH_JAMMER_SHARE``);
3. ``+ J chase``: the same with J pursuing E's estimate at each of ``CHASE_LEADS`` where it fits;
4. ``+ passing``: with the tours that serve the weak GDs in passing (``PASSING_PULLS``);
5. ``+ filled powers``: the winner's powers water-filled on its schedule and on the SE schedule
   (``power_fill.fill_powers``, ``policies.rate_schedule``): ``tour-search`` itself.

Prints feasible / n, the mean % of BCD over the feasible plans and the score (0 for an infeasible plan) per step,
overall and by K, and the median planning time of the whole search per K.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from uav_secure_env import score_plan  # noqa: E402
from uav_secure_env.policies import tour_plan  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402
from uav_secure_env.tour_search import searched_tour_plan  # noqa: E402

STEPS = ("tour-fair", "+ orders", "+ J chase", "+ passing", "+ filled powers")


def main() -> None:
    suite = load_suite(sys.argv[1] if len(sys.argv) > 1 else "val-wide")
    rows, times = [], {}
    for e in suite.entries:
        s = suite.scenarios[e.id]
        result = json.loads(suite.bcd_result_path(e.id).read_text())
        if not result.get("feasible"):
            continue
        plans = [tour_plan(s, climb=True, fair=True), searched_tour_plan(s, chase=False, passing=False, fill=False),
                 searched_tour_plan(s, passing=False, fill=False), searched_tour_plan(s, fill=False)]
        start = time.perf_counter()
        searched = searched_tour_plan(s)
        times.setdefault(s.n_gds, []).append(time.perf_counter() - start)
        plans.append(searched)
        scores = [score_plan(s, p) for p in plans]
        rows.append((s.n_gds, [sc.asse / result["asse"] if sc.feasible else 0.0 for sc in scores]))

    def line(name, subset):
        r = np.array([x for _, x in subset])
        cells = [f"{(c > 0).sum()}/{len(c)}, {100 * c[c > 0].mean():.1f}, {100 * c.mean():.1f}" for c in r.T]
        print(f"| {name} | " + " | ".join(cells) + " |")

    print(f"suite {sys.argv[1] if len(sys.argv) > 1 else 'val-wide'}: feasible, mean % of BCD (feasible), score %")
    print("| K | " + " | ".join(STEPS) + " |")
    print("|---" * (len(STEPS) + 1) + "|")
    line("all", rows)
    for k in sorted({k for k, _ in rows}):
        line(str(k), [x for x in rows if x[0] == k])
    print("planning time of tour-search, median per K: "
          + ", ".join(f"K={k} {1e3 * np.median(t):.1f} ms" for k, t in sorted(times.items())))


if __name__ == "__main__":
    main()
