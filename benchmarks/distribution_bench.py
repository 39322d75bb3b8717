"""BCD over the benchmark distribution: feasibility rate, failure reasons, iterations and solve times.

Run: ``python benchmarks/distribution_bench.py [--n 200] [--first-seed 0] [--jobs 2] [--wide] [--out FILE]``.

Draws ``--n`` scenarios of ``ScenarioRandomizer()`` (with ``--wide``, ``ScenarioRandomizer.wide()``: K from 2 to 8
and the paper's swept parameters, issue #24) from ``Scenario.paper_default()``, draw ``s``
with ``np.random.default_rng(s)`` for ``s`` from ``--first-seed`` on (the generator an environment
seeded ``s`` uses), solves each with the default :class:`solvers.SolverSettings` without the cache
(``solvers.sweep``, ``--jobs`` worker processes of one thread each) and prints, after the machine:

* the share of draws with a plan that ``score_plan`` finds feasible, and the message of every other;
* the distribution of outer iterations and of the reasons the solves stopped;
* solve times (each solve's own wall time, measured in its worker): median, 90th percentile, max;
* with more than one K among the draws, a table by K: draws, feasible, solve time and ASSE.

With ``--jobs 2`` on 2 cores both workers share the machine with nothing else; the load average is
printed first. ``--out`` writes every draw's row as JSON.
"""

from __future__ import annotations

import os

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one BLAS thread per process
    os.environ.setdefault(_name, "1")

import argparse  # noqa: E402
import collections  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import clarabel  # noqa: E402
import cvxpy  # noqa: E402

from benchmarks.machine import describe  # noqa: E402
from solvers import SolverSettings  # noqa: E402
from solvers.sweep import solve_many  # noqa: E402
from uav_secure_env import Scenario, ScenarioRandomizer, score_plan  # noqa: E402
from uav_secure_env.plan import Plan  # noqa: E402
from uav_secure_env.scenario import atomic_write_text  # noqa: E402


def draws(n: int, first: int, wide: bool = False) -> list[tuple[str, Scenario]]:
    base, randomizer = Scenario.paper_default(), ScenarioRandomizer.wide() if wide else ScenarioRandomizer()
    return [(f"seed{s}", randomizer.sample(base, np.random.default_rng(s))) for s in range(first, first + n)]


def row(sid: str, scenario: Scenario, outcome: dict) -> dict:
    """One draw's line: status, re-scored feasibility and ASSE, iterations, stop reason, solve time."""
    out = {"id": sid, "k": scenario.n_gds, "status": outcome["status"], "wall_s": outcome.get("wall_s")}
    if outcome["status"] != "ok":
        return {**out, "feasible": False, "message": outcome.get("message", "")}
    result = outcome["result"]
    score = score_plan(scenario, Plan.from_dict(result["plan"]))  # re-scored here, not taken from the result
    history = result["history"]
    return {**out, "feasible": bool(score.feasible), "asse": score.asse, "iterations": result["iterations"],
            "stop": result["stop"], "phase1": any(h.get("phase") == 1 for h in history),
            "violations": score.violations}


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=200, help="draws (default: 200)")
    parser.add_argument("--first-seed", type=int, default=0, help="seed of the first draw (default: 0)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default: 2)")
    parser.add_argument("--wide", action="store_true", help="draw from ScenarioRandomizer.wide() (issue #24)")
    parser.add_argument("--out", help="write every draw's row to this JSON file")
    args = parser.parse_args()
    print(describe(np, cvxpy, clarabel), flush=True)
    scenarios = dict(draws(args.n, args.first_seed, args.wide))
    settings = SolverSettings()
    tasks = [(sid, s, settings) for sid, s in scenarios.items()]
    done = 0

    def progress(sid: str, outcome: dict) -> None:
        nonlocal done
        done += 1
        if done % 20 == 0 or outcome["status"] != "ok":
            print(f"[{done}/{len(tasks)}] {sid}: {outcome['status']} {outcome.get('message', '')[:200]}", flush=True)

    start = time.perf_counter()
    outcomes = solve_many(tasks, jobs=args.jobs, use_cache=False, on_done=progress)
    wall = time.perf_counter() - start
    rows = [row(sid, scenarios[sid], outcomes[sid]) for sid in scenarios]
    feasible = [r for r in rows if r["feasible"]]
    print(f"\n{len(feasible)} of {len(rows)} draws feasible ({100 * len(feasible) / len(rows):.1f} %); "
          f"{len(rows) / wall:.2f} scenarios/s on {args.jobs} worker(s), {wall:.0f} s in all")
    for r in rows:
        if not r["feasible"]:
            print(f"  {r['id']}: {r['status']}: {r.get('message') or r.get('violations')}")
    solved = [r for r in rows if r["status"] == "ok"]
    if solved:
        its = [r["iterations"] for r in solved]
        print(f"iterations: median {np.median(its):.0f}, 90th percentile {percentile(its, 90):.0f}, max {max(its)}; "
              f"histogram {dict(sorted(collections.Counter(5 * (i // 5) for i in its).items()))} (bins of 5)")
        print(f"stop reasons: {dict(collections.Counter(str(r['stop']) for r in solved))}; "
              f"phase 1 needed on {sum(r['phase1'] for r in solved)}")
        times = [r["wall_s"] for r in solved]
        print(f"solve time (s): median {np.median(times):.2f}, 90th percentile {percentile(times, 90):.2f}, "
              f"max {max(times):.2f}")
        asse = [r["asse"] for r in feasible]
        if asse:
            print(f"ASSE of the feasible plans (bps/Hz): median {np.median(asse):.3f}, min {min(asse):.3f}, "
                  f"max {max(asse):.3f}")
    by_k = collections.defaultdict(list)
    for r in rows:
        by_k[r["k"]].append(r)
    if len(by_k) > 1:
        print("\n| K | draws | feasible | solve time (s): median | 90th percentile | max | ASSE: median |")
        print("|---|---|---|---|---|---|---|")
        for k, group in sorted(by_k.items()):
            times = [r["wall_s"] for r in group if r["status"] == "ok"] or [float("nan")]
            asse = [r["asse"] for r in group if r["feasible"]] or [float("nan")]
            print(f"| {k} | {len(group)} | {sum(r['feasible'] for r in group)} | {np.median(times):.2f} | "
                  f"{percentile(times, 90):.2f} | {max(times):.2f} | {np.median(asse):.3f} |")
    if args.out:
        atomic_write_text(args.out, json.dumps({"machine": describe(np, cvxpy, clarabel), "rows": rows,
                                                "wall_s": wall, "jobs": args.jobs, "wide": args.wide}, indent=1) + "\n")


if __name__ == "__main__":
    main()
