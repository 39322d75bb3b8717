"""Where the compiled search's time goes now, and what it would take (issue #24's decision-time target):
``python benchmarks/session20/search_floor.py [--per-k 3] [--repeats 9] [--batch 20]``.

1. **The climb's bisection against the full grid, in one process.** :func:`~uav_secure_env.compiled_search.plans.
   climb_peaks` (the bisection the search now uses) and the full grid of session 19 (121 keda1 rates a slot, its
   first maximum, defined here as it was) are each compiled into the whole search for the first ``--per-k``
   scenarios of every K of ``test-wide``, and called in turn, ``--repeats`` times each (the machine's load shared):
   the medians by K, their ratio, and whether the two plans are equal.
2. **Batched scenarios.** ``--batch`` scenarios of a K in one vmapped call, against one at a time: the time per
   scenario. Where the search's time were launch overhead, a batch would divide it; where it is arithmetic, not.

One BLAS thread; float64 (the search's). The machine line names the CPU and its load: only ratios of one run compare.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one BLAS thread, before numpy loads
    os.environ.setdefault(_name, "1")

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from machine import describe  # noqa: E402  (benchmarks/machine.py)
from uav_secure_env import physics  # noqa: E402
from uav_secure_env.compiled_search import plans, search  # noqa: E402
from uav_secure_env.compiled_search.inputs import search_inputs  # noqa: E402
from uav_secure_env.policies import CLIMB_GRID, climb_limits  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402


def full_grid_bounds(a, u, j, schedule, p_gd):
    """Session 19's ``plans._climb_bounds``: the keda1 rate on all of the climb's grid, its first maximum."""
    line = u[:, 2]
    c = a.channel
    k = jnp.maximum(schedule, 0)
    d = jnp.hypot(u[:, 0] - a.gd_xy[k, 0], u[:, 1] - a.gd_xy[k, 1])
    altitudes = jnp.linspace(a.h_min, a.h_max, CLIMB_GRID)
    rate = physics.rate_gd_to_u_lower_bound(p_gd[:, None], d[:, None], altitudes[None, :], rho0=c["rho0"],
                                            alpha_los=c["alpha_los"], plos_a=c["plos_a"], plos_b=c["plos_b"],
                                            noise_power=c["noise_power"])
    target = jnp.where((schedule >= 0) & (p_gd > 0), plans._at_first_max(rate, altitudes[None, :], axis=1), line)
    return (target, *climb_limits(u, (j, a.e_track), a.h_min, a.h_max, a.d_min, a.v_z_max * a.slot_s))


def _median_ms(fn, arg, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(arg))
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--per-k", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--batch", type=int, default=20)
    args = parser.parse_args()
    print(describe(np, jax))
    by_k: dict[int, list] = {}
    for s in load_suite("test-wide").scenarios.values():
        by_k.setdefault(s.n_gds, []).append(s)
    bisection = plans._climb_bounds
    print("\n1. the whole compiled search, the climb's targets by bisection against the full grid (ms, medians)")
    print("| K | full grid ms | bisection ms | ratio | plans equal |")
    print("|---|---|---|---|---|")
    with jax.enable_x64(True):
        for k in sorted(by_k):
            times = {"grid": [], "bisection": []}
            equal, built = 0, {}
            for i, s in enumerate(by_k[k][:args.per_k]):
                layout, flat = search._packed((search_inputs(s), search.tour_specs(s)))
                flat = [jax.device_put(x) for x in flat]
                if i == 0:  # one compilation of each per K: the scenarios of a K share their layout
                    for name, bounds in (("grid", full_grid_bounds), ("bisection", bisection)):
                        plans._climb_bounds = bounds  # traced at the first call below
                        built[name] = jax.jit(lambda fl, layout=layout: search._search(*search._unpacked(layout, fl)))
                        built[name](flat)
                    plans._climb_bounds = bisection
                equal += all(np.array_equal(np.asarray(x), np.asarray(y))
                             for x, y in zip(built["grid"](flat), built["bisection"](flat)))
                for _ in range(3):  # interleaved
                    for name in times:
                        times[name].append(_median_ms(built[name], flat, args.repeats))
            grid, bis = statistics.median(times["grid"]), statistics.median(times["bisection"])
            print(f"| {k} | {grid:.2f} | {bis:.2f} | {grid / bis:.2f}x | {equal}/{min(args.per_k, len(by_k[k]))} |",
                  flush=True)
        print(f"\n2. {args.batch} scenarios of a K in one vmapped call against one at a time (ms per scenario)")
        print("| K | one at a time | in a batch | ratio | batch equal to one at a time |")
        print("|---|---|---|---|---|")
        for k in sorted(by_k):
            scenarios = by_k[k][:args.batch]
            packs = [search._packed((search_inputs(s), search.tour_specs(s))) for s in scenarios]
            layout = packs[0][0]
            if any(p[0] != layout for p in packs):
                raise SystemExit(f"K = {k}: the scenarios' layouts differ, they cannot share one call")
            stacked = [jnp.asarray(np.stack([p[1][i] for p in packs])) for i in range(len(packs[0][1]))]
            one = search.compiled_search(layout)
            batched = jax.jit(jax.vmap(lambda fl: search._search(*search._unpacked(layout, fl))))
            out = jax.device_get(batched(stacked))
            equal = all(all(np.allclose(x[i], y, rtol=1e-9, atol=1e-9) for x, y in
                            zip(out, jax.device_get(one(p[1])))) for i, p in enumerate(packs))
            alone = statistics.median(_median_ms(one, p[1], args.repeats) for p in packs)
            together = _median_ms(batched, stacked, max(3, args.repeats // 3)) / len(packs)
            print(f"| {k} | {alone:.2f} | {together:.2f} | {alone / together:.2f}x | {equal} |", flush=True)


if __name__ == "__main__":
    main()
