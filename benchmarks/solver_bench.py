"""Solver benchmark: a full default BCD solve and each subproblem's compile versus re-solve time.

Run: ``python benchmarks/solver_bench.py [--scheme proposed]``. Prints the full solve's wall
time, iterations and ASSE, then for each subproblem the time of building it and solving it from
scratch (cvxpy compile + solve) next to the time of re-solving the already-built DPP problem with
new parameter values, measured side by side in this run.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings

from solvers import SolverSettings, solve
from solvers.bcd import BCDSolver, blocks_of
from solvers.convex import solve_problem
from uav_secure_env import Scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scheme", default="proposed", help="solver scheme (default: proposed)")
    parser.add_argument("--repeats", type=int, default=3, help="re-solves timed per subproblem (default: 3)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    scenario = Scenario.paper_default()
    settings = SolverSettings(scheme=args.scheme)
    start = time.perf_counter()
    result = solve(scenario, settings, use_cache=False)
    wall = time.perf_counter() - start
    print(f"full default solve ({args.scheme}): {wall:.2f} s wall, {result.iterations} iterations, "
          f"ASSE {result.asse:.4f} bps/Hz (exact expected SE {result.asse_exact:.4f}), feasible {result.feasible}")
    print()
    print(f"{'subproblem':<10} {'build+solve anew (s)':>21} {'re-solve (s)':>13} {'ratio':>7}")
    plan = result.plan

    def load_and_solve(block) -> None:
        if block.trust_m is None:
            block.problem.set_point(plan)
        else:
            block.problem.set_point(plan, block.trust_m)
        solve_problem(block.name, block.problem.problem)

    for name in blocks_of(args.scheme):
        fresh, again = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            block = next(b for b in BCDSolver(scenario, settings).blocks if b.name == name)  # built anew
            load_and_solve(block)
            fresh.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            load_and_solve(block)  # the same DPP problem, parameters refreshed
            again.append(time.perf_counter() - t0)
        f, a = statistics.median(fresh), statistics.median(again)
        print(f"{name:<10} {f:>21.3f} {a:>13.3f} {f / a:>6.1f}x")
    per_block = result.timings["blocks"]
    print()
    print("inside the full solve (first solve includes cvxpy's compile):")
    for name, st in per_block.items():
        later = (st["solve_s"] + st["setup_s"]) / max(st["solves"], 1)
        print(f"  {name:<6} first compile {st['compile_s']:.3f} s, {st['solves']} solves, "
              f"mean solve {st['solve_s'] / max(st['solves'], 1):.3f} s, mean re-solve setup "
              f"{st['setup_s'] / max(st['solves'] - 1, 1):.4f} s (per solve incl. setup {later:.3f} s)")


if __name__ == "__main__":
    main()
