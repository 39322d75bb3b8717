"""The compiled searched tour against the numpy one on scenarios outside the shipped suites' files: 70 draws of
``ScenarioRandomizer.wide()`` (rng seeds 10,000-10,069) and the paper's layout at Gamma = -120, -110, -100 and -90 dB.

    python benchmarks/session18/fresh_draws_equal.py

Prints each plan that differs (schedules not equal, positions beyond 1e-6 m or powers beyond 1e-9 relative, or another
feasibility) and, over all, the largest relative ASSE difference and the count per K.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from uav_secure_env import Scenario, ScenarioRandomizer, score_plan  # noqa: E402
from uav_secure_env.compiled_search import compiled_searched_tour_plan  # noqa: E402
from uav_secure_env.tour_search import searched_tour_plan  # noqa: E402


def main() -> None:
    wide = ScenarioRandomizer.wide()
    paper = Scenario()
    scenarios = [wide.sample(paper, np.random.default_rng(10_000 + i)) for i in range(70)]
    scenarios += [paper.replace(gamma_w=10 ** (gamma_db / 10)) for gamma_db in (-120, -110, -100, -90)]
    differ, worst = 0, 0.0
    for i, s in enumerate(scenarios):
        ref, out = searched_tour_plan(s), compiled_searched_tour_plan(s)
        a, b = score_plan(s, ref), score_plan(s, out)
        same = (np.array_equal(ref.schedule, out.schedule) and np.allclose(ref.u, out.u, rtol=0, atol=1e-6)
                and np.allclose(ref.j, out.j, rtol=0, atol=1e-6)
                and np.allclose(ref.p_gd, out.p_gd, rtol=1e-9, atol=1e-12)
                and np.allclose(ref.p_j, out.p_j, rtol=1e-9, atol=1e-12) and a.feasible == b.feasible)
        worst = max(worst, abs(a.asse - b.asse) / abs(a.asse))
        if not same:
            differ += 1
            print(f"differs: scenario {i} (K = {s.n_gds}): feasible {a.feasible} / {b.feasible}, ASSE {a.asse:.6f} / "
                  f"{b.asse:.6f}")
    counts = np.bincount([s.n_gds for s in scenarios])
    print(f"{len(scenarios)} scenarios, {differ} differ; largest relative ASSE difference {worst:.2e}; per K: "
          + ", ".join(f"K = {k}: {c}" for k, c in enumerate(counts) if c))


if __name__ == "__main__":
    main()
