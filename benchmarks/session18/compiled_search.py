"""The compiled searched tour against the numpy one, scenario by scenario:
``python benchmarks/session18/compiled_search.py [--suites val-wide test-wide test] [--repeats 3]``.

For each scenario of the suites: the numpy search's plan (``tour_search.searched_tour_plan``) and the compiled one's
(``compiled_search.compiled_searched_tour_plan``), their largest differences (positions in m, powers in W), whether
the schedules are equal, both plans' ASSE and feasibility (``score_plan``); each path's time per scenario (the median of
``--repeats`` calls, the two paths interleaved so they share the machine's load), the compiled path after its first
call for that K (the compilation, timed on its own). By K: the median times, their ratio, the compilation's seconds
and BCD's median solve time (``timings.total_s`` of the shipped results) over the compiled path's median.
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

from machine import describe, timed  # noqa: E402  (benchmarks/machine.py)
from uav_secure_env.compiled_search import compiled_searched_tour_plan  # noqa: E402
from uav_secure_env.plan import score_plan  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402
from uav_secure_env.tour_search import searched_tour_plan  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suites", nargs="+", default=["val-wide", "test-wide", "test"])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    print(describe(np, jax))
    compile_s: dict[int, float] = {}
    rows = []
    for name in args.suites:
        suite = load_suite(name)
        for sid, s in suite.scenarios.items():
            if s.n_gds not in compile_s:
                compile_s[s.n_gds] = timed(compiled_searched_tour_plan, s)[1]
            numpy_s, jax_s = [], []
            for _ in range(args.repeats):
                ref, t = timed(searched_tour_plan, s)
                numpy_s.append(t)
                out, t = timed(compiled_searched_tour_plan, s)
                jax_s.append(t)
            a, b = score_plan(s, ref), score_plan(s, out)
            path = suite.bcd_result_path(sid)
            shipped = json.loads(path.read_text()) if path.is_file() else {}
            bcd_s = shipped.get("timings", {}).get("total_s", float("nan"))  # none where BCD failed
            rows.append(dict(suite=name, id=sid, k=s.n_gds, numpy_s=statistics.median(numpy_s),
                             jax_s=statistics.median(jax_s), bcd_s=bcd_s,
                             d_pos=float(max(np.abs(ref.u - out.u).max(), np.abs(ref.j - out.j).max())),
                             d_pow=float(max(np.abs(ref.p_gd - out.p_gd).max(), np.abs(ref.p_j - out.p_j).max())),
                             same_schedule=bool(np.array_equal(ref.schedule, out.schedule)),
                             asse_ratio=b.asse / a.asse if a.asse else float("nan"),
                             feasible=(a.feasible, b.feasible)))
    differ = [r for r in rows if not r["same_schedule"] or r["d_pos"] > 1e-6 or r["d_pow"] > 1e-9]
    print(f"\n{len(rows)} scenarios of {', '.join(args.suites)}: {len(rows) - len(differ)} plans equal (schedules "
          f"equal, positions within 1e-6 m, powers within 1e-9 W); largest position difference "
          f"{max(r['d_pos'] for r in rows):.2e} m, power {max(r['d_pow'] for r in rows):.2e} W; feasibility equal on "
          f"{sum(r['feasible'][0] == r['feasible'][1] for r in rows)}")
    for r in differ:
        print(f"  differs: {r['suite']}/{r['id']} (K = {r['k']}): schedule equal {r['same_schedule']}, positions "
              f"{r['d_pos']:.2e} m, powers {r['d_pow']:.2e} W, ASSE compiled / numpy {r['asse_ratio']:.6f}, feasible "
              f"(numpy, compiled) {r['feasible']}")
    print("\n| K | scenarios | compile s | numpy ms (median) | compiled ms (median) | numpy / compiled | BCD median s "
          "| BCD / compiled |")
    print("|---|---|---|---|---|---|---|---|")
    for k in sorted(compile_s):
        sel = [r for r in rows if r["k"] == k]
        n_ms = 1e3 * statistics.median(r["numpy_s"] for r in sel)
        j_ms = 1e3 * statistics.median(r["jax_s"] for r in sel)
        bcd = statistics.median(r["bcd_s"] for r in sel if r["bcd_s"] == r["bcd_s"])
        print(f"| {k} | {len(sel)} | {compile_s[k]:.1f} | {n_ms:.1f} | {j_ms:.2f} | {n_ms / j_ms:.0f}x | {bcd:.2f} | "
              f"{1e3 * bcd / j_ms:.0f}x |")


if __name__ == "__main__":
    main()
