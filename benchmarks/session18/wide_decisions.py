"""A wide agent's whole decision for a new scenario, by K, against BCD's solve (issue #24's decision-time target).

    python benchmarks/session18/wide_decisions.py [--agent models/ppo-wide] [--suite test-wide] [--per-k 4]
                                                  [--repeats 3] [--bcd-per-k 1] [--k K ...]

``models/ppo-wide`` corrects the searched tour (``EnvConfig.residual_to="tour-search"``), so deciding a scenario it
has not seen is building that base plan and then the 40 forward passes of the episode. For the first ``--per-k``
scenarios of each K of ``--suite``, each timed ``--repeats`` times (the median kept; the paths interleaved so that
they share the machine's load):

* the base plan, numpy (``tour_search.searched_tour_plan``) and compiled
  (``compiled_search.compiled_searched_tour_plan`` after ``compiled_search.prepare`` compiled it for the K and N: its
  seconds are reported, once per K and process, as loading the agent is);
* the forward passes: ``agents.play``'s time inside ``predict`` for the episode (its ``decision_s`` less the base);
* the decision: the compiled base plus the forward passes; and the compiled plan's agreement with numpy's;
* per action: the decision over the episode's N actions (the base's plan shared by them, as a trained agent's cost is
  read per step).

BCD (``solvers.solve``, default settings, no cache) solves the first ``--bcd-per-k`` scenarios of each K in this
run, right after their episodes (the same load); the table sets the decisions against that median and against the
median of the suite's shipped solves for the K (``timings.total_s``: other runs, other loads). One BLAS and torch
thread. The machine line names the CPU and its load: the machine is shared, and only ratios of one run compare.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one BLAS thread, before numpy loads
    os.environ.setdefault(_name, "1")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import jax  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from agents import play  # noqa: E402
from agents.ensemble import load_agent  # noqa: E402
from machine import describe, timed  # noqa: E402  (benchmarks/machine.py)
from uav_secure_env.compiled_search import compiled_searched_tour_plan, prepare  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402
from uav_secure_env.tour_search import searched_tour_plan, set_search_backend  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--agent", default=str(ROOT / "models" / "ppo-wide"))
    parser.add_argument("--suite", default="test-wide")
    parser.add_argument("--per-k", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--bcd-per-k", type=int, default=1)
    parser.add_argument("--k", type=int, nargs="+", help="only these K (default: every K of the suite)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(describe(np, jax, torch))
    agent = load_agent(args.agent)
    set_search_backend("jax")  # the agent's environments build their base with the compiled search
    suite = load_suite(args.suite)
    from solvers import SolverSettings, solve

    rows = []
    by_k: dict[int, list] = {}
    for sid, s in suite.scenarios.items():
        if args.k is None or s.n_gds in args.k:
            by_k.setdefault(s.n_gds, []).append((sid, s))
    for k in sorted(by_k):
        compile_s = prepare(by_k[k][0][1])
        play(agent, by_k[k][0][1])  # warm-up: the agent's stacked layers, the environment's first reset
        for i, (sid, s) in enumerate(by_k[k][:args.per_k]):
            base_np, base_jax, forwards, same = [], [], [], True
            for _ in range(args.repeats):
                ref, t = timed(searched_tour_plan, s)
                base_np.append(t)
                out, t = timed(compiled_searched_tour_plan, s)
                base_jax.append(t)
                same &= bool(np.array_equal(ref.schedule, out.schedule) and np.allclose(ref.u, out.u, rtol=0, atol=1e-6)
                             and np.allclose(ref.p_gd, out.p_gd, rtol=1e-9, atol=1e-12))
                episode = play(agent, s)
                forwards.append(episode.decision_s - episode.base_plan_s)
            bcd_s = timed(lambda: solve(s, SolverSettings(), use_cache=False))[1] if i < args.bcd_per_k else None
            path = suite.bcd_result_path(sid)
            shipped = json.loads(path.read_text()).get("timings", {}).get("total_s") if path.is_file() else None
            rows.append(dict(k=k, id=sid, n=s.n_slots, compile_s=compile_s, base_np=statistics.median(base_np),
                             base_jax=statistics.median(base_jax), forwards=statistics.median(forwards), same=same,
                             bcd_s=bcd_s, shipped=shipped))
            print(f"{sid} (K = {k}): base numpy {1e3 * rows[-1]['base_np']:.1f} ms, compiled "
                  f"{1e3 * rows[-1]['base_jax']:.2f} ms (plans agree: {same}), forward passes "
                  f"{1e3 * rows[-1]['forwards']:.2f} ms" + (f", BCD {bcd_s:.2f} s" if bcd_s else ""), flush=True)
    shipped_by_k = {}
    for sid, s in suite.scenarios.items():
        path = suite.bcd_result_path(sid)
        t = json.loads(path.read_text()).get("timings", {}).get("total_s") if path.is_file() else None
        if t is not None:
            shipped_by_k.setdefault(s.n_gds, []).append(t)
    print(f"\n{args.agent} on {suite.name}, {args.per_k} scenarios per K, median of {args.repeats} runs each; "
          "decision = compiled base + forward passes")
    print("| K | compile s | base numpy ms | base compiled ms | forward passes ms | decision ms | BCD this run s | "
          "BCD / decision | per action µs | BCD / per action | BCD shipped median s | shipped / decision |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for k in sorted(by_k):
        sel = [r for r in rows if r["k"] == k]
        med = {f: statistics.median(r[f] for r in sel) for f in ("base_np", "base_jax", "forwards")}
        decision = statistics.median(r["base_jax"] + r["forwards"] for r in sel)
        per_action = statistics.median((r["base_jax"] + r["forwards"]) / r["n"] for r in sel)
        bcd = [r["bcd_s"] for r in sel if r["bcd_s"] is not None]
        here = statistics.median(bcd) if bcd else float("nan")
        shipped = statistics.median(shipped_by_k[k]) if k in shipped_by_k else float("nan")
        print(f"| {k} | {sel[0]['compile_s']:.1f} | {1e3 * med['base_np']:.1f} | {1e3 * med['base_jax']:.2f} | "
              f"{1e3 * med['forwards']:.2f} | {1e3 * decision:.2f} | {here:.2f} | {here / decision:,.0f}x | "
              f"{1e6 * per_action:.0f} | {here / per_action:,.0f}x | "
              f"{shipped:.2f} | {shipped / decision:,.0f}x |")
    print(f"compiled plans agree with numpy's (schedules equal, positions within 1e-6 m, powers 1e-9): "
          f"{sum(r['same'] for r in rows)}/{len(rows)}")


if __name__ == "__main__":
    main()
