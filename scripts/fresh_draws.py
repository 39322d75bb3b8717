"""Grade agents on fresh draws of the scenario distribution, each solved by BCD here: a held-out check of one's own.

Run: ``python scripts/fresh_draws.py models/ppo-general models/ppo-general/seed0 [--n 100] [--seed 20261216]
[--jobs 2]``.

The shipped ``test`` suite is one sample of 64 scenarios; this draws ``--n`` more from ``ScenarioRandomizer()``
around the paper's default with a generator seeded ``--seed`` (a stream of its own, not training's ``seed + rank``
streams; a draw that coincides with a ``test`` scenario is redrawn), solves each with BCD (the default settings,
reusing the solver's cache unless ``--no-cache``) on ``--jobs`` processes, and plays each agent and the two tour
heuristics on them. Per policy it prints the
feasible plans, the mean and worst ratio to BCD over the feasible ones (the paper's metric), and the score (0 for an
infeasible plan) with a bootstrap 95 % interval of its mean over the draws (``scipy.stats.bootstrap``).
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one BLAS thread per process
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from multiprocessing import Pool  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from uav_secure_env import Scenario, ScenarioRandomizer, score_plan  # noqa: E402
from uav_secure_env.policies import tour_plan  # noqa: E402
from uav_secure_env.cli import ArgumentParser, positive_int_arg, run_cli, seed_arg  # noqa: E402
from uav_secure_env.suites import held_out_fingerprints  # noqa: E402


def _solve(job: tuple[dict, bool]) -> tuple[float, bool, float, bool]:
    """BCD's ASSE, feasibility and solve time (the cached result's own where it comes from the cache), and whether
    it was solved in this run."""
    from solvers import solve

    data, use_cache = job
    result = solve(Scenario.from_dict(data), use_cache=use_cache)
    return float(result.asse), bool(result.feasible), float(result.timings["total_s"]), result.source != "cache"


def main() -> int:
    parser = ArgumentParser(prog="python scripts/fresh_draws.py", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("agents", nargs="+", help="agent or ensemble folders")
    parser.add_argument("--n", type=positive_int_arg, default=100, help="fresh draws (default: 100)")
    parser.add_argument("--seed", type=seed_arg, default=20261216, help="the draws' generator seed (default: 20261216)")
    parser.add_argument("--jobs", type=positive_int_arg, default=2, help="BCD processes (default: 2)")
    parser.add_argument("--no-cache", action="store_true",
                        help="solve every draw again (default: reuse BCD results in the solver's cache, which a "
                             "previous run with the same --seed left there)")
    args = parser.parse_args()
    if args.n < 2 or args.jobs < 1 or args.seed < 0:
        parser.error("--n must be >= 2, --jobs >= 1 and --seed >= 0")

    import torch
    from scipy import stats

    from agents import load_agent
    from agents.evaluation import SuiteGrade, grade_on_suite

    torch.set_num_threads(1)
    policies = {name: load_agent(name) for name in args.agents}  # bad folders fail before the solves
    rng = np.random.default_rng(args.seed)
    randomizer = ScenarioRandomizer(exclude=held_out_fingerprints())
    draws = [randomizer.sample(Scenario.paper_default(), rng) for _ in range(args.n)]
    start = time.perf_counter()
    with Pool(args.jobs) as pool:
        bcd = pool.map(_solve, [(s.to_dict(), not args.no_cache) for s in draws])
    graded = [i for i, (asse, feasible, _, _) in enumerate(bcd) if feasible and asse > 0]
    print(f"{args.n} fresh draws (seed {args.seed}); BCD feasible on {len(graded)}, median solve "
          f"{np.median([b[2] for b in bcd]):.2f} s ({sum(b[3] for b in bcd)} solved in this run, the rest from the "
          f"solver's cache), {time.perf_counter() - start:.0f} s on {args.jobs} processes")
    scenarios = {f"draw_{i:03d}": draws[i] for i in graded}
    bcd_asse = {f"draw_{i:03d}": bcd[i][0] for i in graded}
    grades = {name: grade_on_suite(p, scenarios, bcd_asse) for name, p in policies.items()}
    for name, climb in (("tour", False), ("tour-climb", True)):
        tour = {k: score_plan(s, tour_plan(s, climb=climb)) for k, s in scenarios.items()}
        grades[name] = SuiteGrade({k: t.asse / bcd_asse[k] for k, t in tour.items()},
                                  {k: bool(t.feasible) for k, t in tour.items()})
    print("| policy | feasible | mean % of BCD (feasible) | worst | score [95 % CI of its mean] |")
    print("|---|---|---|---|---|")
    for name, grade in grades.items():
        scores = np.array(list(grade.scores.values()))
        ci = stats.bootstrap((scores,), np.mean, confidence_level=0.95, n_resamples=10_000,
                             method="percentile", rng=np.random.default_rng(0)).confidence_interval
        mean = f"{100 * grade.mean_graded:.2f} | {100 * grade.worst[1]:.1f}" if grade.graded else "n/a | n/a"
        print(f"| {name} | {grade.n_feasible}/{len(scenarios)} | {mean} | {100 * grade.score:.2f} "
              f"[{100 * ci.low:.2f}, {100 * ci.high:.2f}] |", flush=True)
    return 0


if __name__ == "__main__":
    run_cli(main)
