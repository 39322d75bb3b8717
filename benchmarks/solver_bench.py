"""Solver benchmark: full BCD solves, each subproblem's compile versus re-solve, and a sweep run serially
and on parallel worker processes.

Run: ``python benchmarks/solver_bench.py [--quick] [--scheme proposed] [--repeats 3] [--jobs 2]``.

Prints, after the machine (CPU model, cores, load average, versions):

1. the full default BCD solve (``solvers.solve`` without the cache), ``--repeats`` times: median,
   min and max wall time, iterations, ASSE and feasibility;
2. for each subproblem, measured side by side in this run at the final plan of that solve: building
   it and solving it from scratch (cvxpy's DPP compile + Clarabel), re-solving the built problem with
   new parameter values (``set_point`` + solve), their ratio, and the Clarabel iterations per solve;
   then the same split as seen inside the full solve (first solve's compile, mean later solve);
3. a sweep of scenarios from ``scripts/reproduce_paper.py`` (Gamma = -115 and -95 dB, U's budgets
   (175, 25) and (145, 65) W, and the default) solved one after the other in this process and then on a
   pool of ``--jobs`` worker processes: wall times and speedup, with the pool's start-up (spawning
   workers and importing cvxpy) shown apart.

``--quick`` (about half a minute): one full solve, one repeat per subproblem, a sweep of two scenarios
at 8 iterations. Background load (the load average printed) inflates absolute times; the ratios and
speedups are measured side by side and are the figures to compare.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one BLAS thread per process,
    os.environ.setdefault(_name, "1")  # before numpy loads, here and in the workers (which inherit it)

import argparse  # noqa: E402
import multiprocessing  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from concurrent.futures import ProcessPoolExecutor  # noqa: E402

from solvers import SolverSettings, solve  # noqa: E402
from solvers.bcd import blocks_of, build_subproblem  # noqa: E402
from solvers.convex import solve_problem  # noqa: E402
from uav_secure_env import Plan, Scenario  # noqa: E402
from machine import describe  # noqa: E402  (benchmarks/machine.py)

#: (label, scenario changes) of the sweep: the Gamma and U-budget variants of reproduce_paper.py's Fig. 2.
SWEEP = (("default (Gamma -105 dB, U 175/65 W)", {}), ("Gamma -115 dB", {"gamma_db": -115.0}),
         ("Gamma -95 dB", {"gamma_db": -95.0}), ("U budgets 175/25 W", {"u_ver_budget_w": 25.0}),
         ("U budgets 145/65 W", {"u_hor_budget_w": 145.0}))
QUICK_SWEEP = (SWEEP[1], SWEEP[4])


def sweep_job(changes: dict, max_iterations: int, scheme: str) -> tuple[float, int, float]:
    """One sweep solve (in this process or a worker): wall time, iterations, ASSE."""
    warnings.simplefilter("ignore")
    start = time.perf_counter()
    result = solve(Scenario.paper_default().replace(**changes),
                   SolverSettings(scheme=scheme, max_iterations=max_iterations), use_cache=False)
    return time.perf_counter() - start, result.iterations, result.asse


def _init_worker() -> None:
    """Worker start-up: importing the solver stack (cvxpy, scipy) is most of it."""
    warnings.simplefilter("ignore")
    import solvers  # noqa: F401


def _warm_up(_: int) -> int:
    time.sleep(0.3)  # long enough for each worker to take one of these tasks
    return os.getpid()


def _load(sub, plan: Plan, trust_m: float | None) -> None:
    if trust_m is None:
        sub.set_point(plan)
    else:
        sub.set_point(plan, trust_m)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scheme", default="proposed", help="solver scheme (default: proposed)")
    parser.add_argument("--repeats", type=int, default=None,
                        help="full solves, and fresh builds / re-solves per subproblem (default: 3, --quick 1)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes of the parallel sweep (default: 2)")
    parser.add_argument("--quick", action="store_true", help="one repeat and a two-scenario sweep at 8 iterations")
    args = parser.parse_args()
    repeats = args.repeats or (1 if args.quick else 3)
    warnings.simplefilter("ignore")
    import clarabel
    import cvxpy
    import numpy

    print(describe(numpy, cvxpy, clarabel))
    print()

    # 1. full default solve
    scenario = Scenario.paper_default()
    settings = SolverSettings(scheme=args.scheme)
    walls, results = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        results.append(solve(scenario, settings, use_cache=False))
        walls.append(time.perf_counter() - start)
    result = results[-1]
    print(f"1. full default BCD solve ({args.scheme}), {repeats} run(s): median {statistics.median(walls):.2f} s "
          f"wall (min {min(walls):.2f}, max {max(walls):.2f}), {result.iterations} iterations, ASSE "
          f"{result.asse:.4f} bps/Hz (exact expected SE {result.asse_exact:.4f}), feasible {result.feasible}, "
          f"{len(result.failed_solves)} solve(s) not optimal at Clarabel's first attempt")
    print()

    # 2. per subproblem: build + first solve anew versus re-solve of the built problem
    plan = result.plan
    trust = {"P2.3b": settings.horizontal_trust_m, "P2.4b": settings.vertical_trust_m}
    fresh_reps = max(repeats, 2) if not args.quick else 1
    print("2. per subproblem, at the final plan (median of "
          f"{fresh_reps} fresh build(s) and {2 * max(fresh_reps, 2)} re-solves):")
    print(f"   {'subproblem':<10} {'build+first solve (s)':>22} {'re-solve (s)':>13} {'ratio':>7} "
          f"{'Clarabel iters':>15}")
    for name in blocks_of(args.scheme):
        fresh, again, iters = [], [], []
        for _ in range(fresh_reps):
            start = time.perf_counter()
            sub = build_subproblem(name, scenario, args.scheme)  # built anew: cvxpy compiles at the first solve
            _load(sub, plan, trust.get(name))
            solve_problem(name, sub.problem)
            fresh.append(time.perf_counter() - start)
        for _ in range(2 * max(fresh_reps, 2)):
            start = time.perf_counter()
            _load(sub, plan, trust.get(name))  # the same DPP problem, parameters refreshed
            report = solve_problem(name, sub.problem)
            again.append(time.perf_counter() - start)
            iters.append(report.iterations or 0)
        f, a = statistics.median(fresh), statistics.median(again)
        print(f"   {name:<10} {f:>22.3f} {a:>13.4f} {f / a:>6.1f}x {statistics.median(iters):>15.0f}")
    print("   inside the full solve (its first solve includes cvxpy's compile):")
    for name, st in result.timings["blocks"].items():
        n = max(st["solves"], 1)
        later = (st["solve_s"] + st["setup_s"]) / n
        print(f"   {name:<6} first compile {st['compile_s']:.3f} s; {st['solves']} solves, mean {later:.4f} s each "
              f"(Clarabel {st['solve_s'] / n:.4f} s, {st.get('solver_iterations', 0) / n:.0f} iterations)")
    print()

    # 3. sweep, serial versus parallel
    sweep = QUICK_SWEEP if args.quick else SWEEP
    max_iterations = 8 if args.quick else settings.max_iterations
    print(f"3. sweep of {len(sweep)} scenarios ({args.scheme}, up to {max_iterations} iterations), "
          f"serial in this process versus {args.jobs} worker processes:")
    serial = []
    start = time.perf_counter()
    for label, changes in sweep:
        serial.append(sweep_job(changes, max_iterations, args.scheme))
    serial_wall = time.perf_counter() - start
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init_worker) as pool:
        list(pool.map(_warm_up, range(args.jobs)))
        startup = time.perf_counter() - start
        start = time.perf_counter()
        futures = [pool.submit(sweep_job, changes, max_iterations, args.scheme) for _, changes in sweep]
        parallel = [f.result() for f in futures]
        parallel_wall = time.perf_counter() - start
    print(f"   {'scenario':<36} {'serial (s)':>10} {'in a worker (s)':>16} {'iterations':>11} {'ASSE':>8}")
    for (label, _), (ws, it, asse), (wp, _, _) in zip(sweep, serial, parallel):
        print(f"   {label:<36} {ws:>10.2f} {wp:>16.2f} {it:>11d} {asse:>8.4f}")
    print(f"   serial {serial_wall:.2f} s; parallel {parallel_wall:.2f} s on a warm pool (+ {startup:.2f} s to start "
          f"{args.jobs} workers): speedup {serial_wall / parallel_wall:.2f}x "
          f"({serial_wall / (parallel_wall + startup):.2f}x counting the start-up)")


if __name__ == "__main__":
    main()
