"""The JAX bank's rows built by one process and by one spawned process per core (``DualUAVSecureJaxEnv.bank(jobs=...)``):
``python benchmarks/session17/bank_jobs.py [--size 256]``.

The wide environment residual to the searched tour (the wide generalist's settings), ``size`` scenarios of
``ScenarioRandomizer.wide()``: the wall time of each build, jobs = 1 and jobs = the usable cores, alternated twice,
and whether the two banks are equal leaf for leaf.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import jax  # noqa: E402
import numpy as np  # noqa: E402

from machine import describe  # noqa: E402  (benchmarks/machine.py)
from uav_secure_env.config import EnvConfig  # noqa: E402
from uav_secure_env.jax_env import DualUAVSecureJaxEnv  # noqa: E402
from uav_secure_env.provenance import usable_cores  # noqa: E402
from uav_secure_env.randomizer import ScenarioRandomizer  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=256)
    size = parser.parse_args().size
    print(describe(jax, np))
    config = EnvConfig(residual_to="tour-search", gd_order="x", observe_scenario=True, enforce_budgets=True)
    env = DualUAVSecureJaxEnv(config=config, randomizer=ScenarioRandomizer.wide(), k_max=8)
    cores = usable_cores()
    times, banks = {1: [], cores: []}, {}
    for seed in (0, 1):
        for jobs in (1, cores):
            start = time.perf_counter()
            banks[jobs] = env.bank(ScenarioRandomizer.wide(), size, seed=seed, jobs=jobs)
            times[jobs].append(time.perf_counter() - start)
    equal = all(np.array_equal(np.asarray(a), np.asarray(b))
                for a, b in zip(jax.tree.leaves(banks[1]), jax.tree.leaves(banks[cores])))
    for jobs, t in times.items():
        print(f"jobs={jobs}: {', '.join(f'{x:.1f} s' for x in t)} for {size} scenarios "
              f"({1e3 * min(t) / size:.1f} ms per scenario at best)")
    print(f"speed-up {min(times[1]) / min(times[cores]):.2f}x on {cores} cores; banks equal: {equal}")


if __name__ == "__main__":
    main()
