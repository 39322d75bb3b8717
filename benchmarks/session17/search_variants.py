"""The searched tour's choices of session 17 (issue #24), on ``val-wide`` and the paper's sweeps:
``python benchmarks/session17/search_variants.py``.

Each row sets the module constants of ``uav_secure_env.tour_search`` it names (J's pursuit leads ``CHASE_LEADS``,
the passing tours' ``PASSING_PULLS``, ``FILL_CANDIDATES``), all others at their shipped values, and plays
``searched_tour_plan`` on every ``val-wide`` scenario BCD solved (feasible / n, mean % of BCD over the feasible plans,
the worst, the median planning time) and at the 7 points of each of the paper's sweeps (``scripts/paper_sweeps.py``'s
``SWEEPS``, BCD from the solver's cache or solved here): the lowest % of BCD along each sweep (0 for an infeasible
plan). The shipped values were chosen on ``val-wide`` from these rows; ``test-wide`` was not looked at for them.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import paper_sweeps  # noqa: E402
from solvers import SolverSettings  # noqa: E402
from solvers.result import solve  # noqa: E402
from uav_secure_env import Scenario, score_plan  # noqa: E402
from uav_secure_env import tour_search  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402

SHIPPED = {name: getattr(tour_search, name) for name in ("CHASE_LEADS", "PASSING_PULLS", "FILL_CANDIDATES")}
#: (label, the constants it sets, searched_tour_plan's switches)
ROWS = (
    ("no passing tours, lead 0 only", {"CHASE_LEADS": (0,)}, {"passing": False}),
    ("no passing tours, lead 4 only", {"CHASE_LEADS": (4,)}, {"passing": False}),
    ("no passing tours, lead 8 only", {"CHASE_LEADS": (8,)}, {"passing": False}),
    ("no passing tours, leads 4, 0, 8", {}, {"passing": False}),
    ("passing pulls (0,)", {"PASSING_PULLS": (0.0,)}, {}),
    ("passing pulls (0.25,)", {"PASSING_PULLS": (0.25,)}, {}),
    ("passing pulls (0.5,)", {"PASSING_PULLS": (0.5,)}, {}),
    ("shipped: passing pulls (0, 0.25), leads 4, 0, 8, one candidate filled", {}, {}),
    ("the two best candidates filled", {"FILL_CANDIDATES": 2}, {}),
)


def val_wide(switches: dict) -> str:
    suite = load_suite("val-wide")
    ratios, seconds = [], []
    for e in suite.entries:
        result = json.loads(suite.bcd_result_path(e.id).read_text())
        if not result.get("feasible"):
            continue
        s = suite.scenarios[e.id]
        start = time.perf_counter()
        score = score_plan(s, tour_search.searched_tour_plan(s, **switches))
        seconds.append(time.perf_counter() - start)
        ratios.append(score.asse / result["asse"] if score.feasible else 0.0)
    r = np.array(ratios)
    return (f"{(r > 0).sum()}/{len(r)} | {100 * r[r > 0].mean():.2f} | {100 * r.min():.1f} | "
            f"{1e3 * np.median(seconds):.0f} ms")


def sweeps(switches: dict) -> str:
    base, cells = Scenario.paper_default(), []
    for name, (_, span, at, _) in paper_sweeps.SWEEPS.items():
        lowest = np.inf
        for value in np.linspace(*span, 7):
            s = at(base, value)
            reference = solve(s, SolverSettings(), use_cache=True).asse
            score = score_plan(s, tour_search.searched_tour_plan(s, **switches))
            lowest = min(lowest, score.asse / reference if score.feasible else 0.0)
        cells.append(f"{100 * lowest:.1f}")
    return " | ".join(cells)


def main() -> None:
    print("| variant | val-wide feasible | mean % of BCD | worst % | median planning | "
          + " | ".join(f"lowest along {name}" for name in paper_sweeps.SWEEPS) + " |")
    print("|---" * (5 + len(paper_sweeps.SWEEPS)) + "|")
    for label, constants, switches in ROWS:
        for name, value in {**SHIPPED, **constants}.items():
            setattr(tour_search, name, value)
        print(f"| {label} | {val_wide(switches)} | {sweeps(switches)} |", flush=True)
    for name, value in SHIPPED.items():
        setattr(tour_search, name, value)


if __name__ == "__main__":
    main()
