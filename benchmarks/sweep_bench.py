"""Sweep benchmark: the same scenarios solved by each backend of ``solvers.sweep.solve_many``, in one run.

Run: ``python benchmarks/sweep_bench.py [--n 8] [--jobs 2] [--max-iterations 8] [--scheme proposed] [--no-ray]``.

The scenarios are the first ``--n`` of the shipped ``test`` suite if there is one, else ``--n`` draws
of ``ScenarioRandomizer()`` around the paper's default (seeds 0, 1, ...). They are solved without the
cache, one after the other in this process, then on ``--jobs`` worker processes, then (when Ray is
installed and ``--no-ray`` is not given) as Ray tasks on a local Ray instance of ``--jobs`` CPUs.
Prints the machine line, then per backend: wall time, scenarios per second, speedup over the serial
run and the largest relative ASSE difference to it (0 when the backends agree exactly). The wall times
include each backend's start-up (spawning and importing in the workers; starting and stopping Ray).
Background load (the load average printed) inflates absolute times; compare within one run.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one BLAS thread per process,
    os.environ.setdefault(_name, "1")  # the serial run too, so that each backend runs the same per-process work

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import numpy as np  # noqa: E402

from solvers import SolverSettings  # noqa: E402
from solvers.sweep import Outcome, Task, solve_many  # noqa: E402
from uav_secure_env import Scenario, ScenarioRandomizer  # noqa: E402
from uav_secure_env.suites import available_suites, shipped_suite  # noqa: E402
from machine import describe  # noqa: E402  (benchmarks/machine.py)


def scenarios(n: int) -> tuple[str, dict[str, Scenario]]:
    """Where the scenarios come from (a line) and ``n`` of them by id."""
    if "test" in available_suites():
        suite = shipped_suite("test")
        return f"the shipped suite test (version {suite.version})", dict(list(suite.scenarios.items())[:n])
    base, randomizer = Scenario.paper_default(), ScenarioRandomizer()
    drawn = {f"seed{seed}": randomizer.sample(base, np.random.default_rng(seed)) for seed in range(n)}
    return f"ScenarioRandomizer() draws around the paper's default, seeds 0..{n - 1}", drawn


def max_rel_diff(outcomes: dict[str, Outcome], reference: dict[str, Outcome]) -> float:
    """The largest relative ASSE difference to ``reference``; inf where one solved and the other did not."""
    worst = 0.0
    for sid, ref in reference.items():
        got = outcomes[sid]
        if (got["status"] == "ok") != (ref["status"] == "ok"):
            return math.inf
        if ref["status"] == "ok":
            a, b = got["result"]["asse"], ref["result"]["asse"]
            worst = max(worst, abs(a - b) / max(abs(b), 1e-300))
    return worst


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=8, help="scenarios (default: 8)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes, and a local Ray's CPUs (default: 2)")
    parser.add_argument("--max-iterations", type=int, default=8, help="outer iterations per solve (default: 8)")
    parser.add_argument("--scheme", default="proposed", help="solver scheme (default: proposed)")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray backend even if Ray is installed")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import clarabel
    import cvxpy

    modules = [np, cvxpy, clarabel]
    with_ray = not args.no_ray and importlib.util.find_spec("ray") is not None
    if with_ray:
        import ray

        modules.append(ray)
    print(describe(*modules))
    print()
    source, by_id = scenarios(args.n)
    settings = SolverSettings(scheme=args.scheme, max_iterations=args.max_iterations)
    tasks: list[Task] = [(sid, scenario, settings) for sid, scenario in by_id.items()]
    print(f"{len(tasks)} scenarios ({source}), {args.scheme}, up to {args.max_iterations} iterations, no cache")
    backends = [("serial, this process", {"jobs": 1}), (f"{args.jobs} worker processes", {"jobs": args.jobs})]
    if with_ray:
        backends.append((f"Ray, local, {args.jobs} CPUs", {"jobs": args.jobs, "use_ray": True}))
    else:
        print("Ray: skipped (" + ("--no-ray)" if args.no_ray else "not installed; pip install -e '.[ray]')"))
    rows = []
    reference: dict[str, Outcome] | None = None
    for label, kwargs in backends:
        start = time.perf_counter()
        outcomes = solve_many(tasks, use_cache=False, **kwargs)
        wall = time.perf_counter() - start
        reference = reference or outcomes
        solved = sum(o["status"] == "ok" for o in outcomes.values())
        rows.append((label, wall, solved, max_rel_diff(outcomes, reference)))
    serial_wall = rows[0][1]
    print()
    print(f"{'backend':<28} {'wall (s)':>9} {'scenarios/s':>12} {'vs serial':>10} {'solved':>7} "
          f"{'max rel ASSE diff':>18}")
    for label, wall, solved, diff in rows:
        print(f"{label:<28} {wall:>9.2f} {len(tasks) / wall:>12.3f} {serial_wall / wall:>9.2f}x "
              f"{solved:>3}/{len(tasks):<3} {diff:>18.1e}")


if __name__ == "__main__":
    main()
