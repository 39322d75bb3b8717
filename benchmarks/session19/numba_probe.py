"""A probe for issue #24's decision time: the searched tour's costliest step in numba against its XLA form.

    PYTHONPATH=<numba's folder> python benchmarks/session19/numba_probe.py [--candidates 29] [--repeats 200]

The compiled search (``uav_secure_env.compiled_search``) spent, by session 18's estimate, about half of its time on
the climbing plans' targets (session 20 measured a sixth to a fifth, ``benchmarks/session20/search_floor.py``):
in each slot of each candidate the altitude of the 121-point grid over [H_min, H_max] where the keda1 rate bound
(``physics.rate_gd_to_u_lower_bound``) is largest (``plans._climb_bounds``). This times that step alone, for
``--candidates`` x N slots at the paper's channel constants, horizontal distances 0-300 m and GD powers 0.01-0.2 W:

* ``xla``: the project's own formula under ``jax.jit`` (float64), the first maximum as ``plans._at_first_max`` takes it;
* ``numba grid``: the same 121 evaluations per slot in an ``@njit`` loop (the formula written out, float64);
* ``xla bisection``: the compiled search's own bisection since session 20 (``plans.climb_peaks``: ceil(log2 121) =
  7 halvings of every slot's bracket at once);
* ``numba bisection``: a search for the first maximum on the grid by bisection on the sign of the next difference,
  about 2 log2(121) evaluations per slot, exact only where the rate is unimodal along the grid (checked here
  against the full grid on every slot timed).

numba is not a dependency of the project: this probe says whether it is worth one. One thread each; the median of
``--repeats`` calls after a warm-up; the machine line first (only ratios of one run compare).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from pathlib import Path

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

from machine import describe  # noqa: E402  (benchmarks/machine.py)
from uav_secure_env import Scenario, physics  # noqa: E402
from uav_secure_env.compiled_search import plans  # noqa: E402
from uav_secure_env.compiled_search.inputs import search_inputs  # noqa: E402
from uav_secure_env.policies import CLIMB_GRID  # noqa: E402

_LN2 = math.log(2.0)


@numba.njit(cache=False, fastmath=False)
def _rate(p, d, h, rho0, alpha, a, b, noise):
    elevation = math.degrees(math.atan2(h, d))
    p_los = 1.0 / (1.0 + a * math.exp(-b * (elevation - a)))
    gain = rho0 * (d * d + h * h) ** (-alpha / 2.0)
    return p_los * math.log1p(p * gain / noise) / _LN2


@numba.njit(cache=False)
def numba_grid(p, d, altitudes, rho0, alpha, a, b, noise, out):
    for i in range(p.shape[0]):
        best, arg = -np.inf, 0
        for g in range(altitudes.shape[0]):
            r = _rate(p[i], d[i], altitudes[g], rho0, alpha, a, b, noise)
            if r > best:
                best, arg = r, g
        out[i] = arg


@numba.njit(cache=False)
def numba_bisection(p, d, altitudes, rho0, alpha, a, b, noise, out):
    last = altitudes.shape[0] - 1
    for i in range(p.shape[0]):
        lo, hi = 0, last  # the first maximum lies in [lo, hi]: rate(g) < rate(g + 1) left of it
        while lo < hi:
            mid = (lo + hi) // 2
            if _rate(p[i], d[i], altitudes[mid], rho0, alpha, a, b, noise) < _rate(
                    p[i], d[i], altitudes[mid + 1], rho0, alpha, a, b, noise):
                lo = mid + 1
            else:
                hi = mid
        out[i] = lo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--candidates", type=int, default=29)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    print(describe(np, jax, numba))
    s = Scenario.paper_default()
    c = dict(physics.channel_constants(s), noise_power=s.noise_power_w)
    n = s.n_slots * args.candidates
    rng = np.random.default_rng(0)
    d = rng.uniform(0.0, 300.0, n)
    p = rng.uniform(0.01, 0.2, n)
    altitudes = np.linspace(s.h_min_m, s.h_max_m, CLIMB_GRID)
    consts = (c["rho0"], c["alpha_los"], c["plos_a"], c["plos_b"], c["noise_power"])

    with jax.enable_x64(True):
        @jax.jit
        def xla(p, d, alt):
            rate = physics.rate_gd_to_u_lower_bound(p[:, None], d[:, None], alt[None, :], **{
                k: c[k] for k in ("rho0", "alpha_los", "plos_a", "plos_b", "noise_power")})
            return jnp.argmax(rate, axis=1)  # the first maximum

        inputs = search_inputs(s)  # climb_peaks reads the channel constants from them
        xla_bisection = jax.jit(lambda p, d, alt: plans.climb_peaks(inputs, p, d, alt))

        pj, dj, aj = jnp.asarray(p), jnp.asarray(d), jnp.asarray(altitudes)
        ref = np.asarray(xla(pj, dj, aj))
        out_xla_bis = np.asarray(xla_bisection(pj, dj, aj))
        times = {"xla": [], "xla bisection": []}
        for _ in range(args.repeats):
            for name, fn in (("xla", xla), ("xla bisection", xla_bisection)):
                start = time.perf_counter()
                fn(pj, dj, aj).block_until_ready()
                times[name].append(time.perf_counter() - start)
    out_grid, out_bis = np.empty(n, np.int64), np.empty(n, np.int64)
    numba_grid(p, d, altitudes, *consts, out_grid)
    numba_bisection(p, d, altitudes, *consts, out_bis)
    for name, fn, out in (("numba grid", numba_grid, out_grid), ("numba bisection", numba_bisection, out_bis)):
        times[name] = []
        for _ in range(args.repeats):
            start = time.perf_counter()
            fn(p, d, altitudes, *consts, out)
            times[name].append(time.perf_counter() - start)
    print(f"{n} slots ({args.candidates} candidates x N = {s.n_slots}), {CLIMB_GRID} altitudes, median of "
          f"{args.repeats} calls:")
    base = statistics.median(times["xla"])
    for name, ts in times.items():
        print(f"  {name}: {1e3 * statistics.median(ts):.3f} ms ({base / statistics.median(ts):.1f}x xla)")
    print(f"argmax equal to xla's full grid on: numba grid {int((out_grid == ref).sum())}/{n} slots, numba bisection "
          f"{int((out_bis == ref).sum())}/{n}, xla bisection {int((out_xla_bis == ref).sum())}/{n}")


if __name__ == "__main__":
    main()
