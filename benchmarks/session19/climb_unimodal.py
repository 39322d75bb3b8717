"""Is the climb's target a bisection away? The keda1 rate along the altitude grid on each slot the search climbs.

    python benchmarks/session19/climb_unimodal.py [--suites val-wide test-wide test]

``policies.climb_altitudes`` takes, in each scheduled slot, the first maximum of the keda1 rate bound over its
121-altitude grid. A bisection on the sign of the next difference (ceil(log2 121) = 7 halvings, 14 evaluations instead
of 121) finds the same grid point wherever the rate is unimodal along the grid. This records every slot of every
``climb_altitudes`` call that ``tour_search.searched_tour_plan`` makes on the suites' scenarios (each candidate's
schedule, GD power and horizontal distance), and counts the slots where the two differ and where the rate is not
unimodal on the grid (a fall followed by a rise). Numpy, float64, the project's own rate function.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from uav_secure_env import physics, policies, tour_search  # noqa: E402
from uav_secure_env.suites import load_suite  # noqa: E402


def bisection(rate_at, n_grid: int, size: int) -> np.ndarray:
    """The grid index that a bisection on ``rate_at(g) < rate_at(g + 1)`` ends at, per slot (``[size]``)."""
    lo, hi = np.zeros(size, dtype=int), np.full(size, n_grid - 1)
    for _ in range(int(np.ceil(np.log2(n_grid)))):
        mid = (lo + hi) // 2
        up = rate_at(mid) < rate_at(np.minimum(mid + 1, n_grid - 1))
        open_ = lo < hi
        lo, hi = np.where(up & open_, mid + 1, lo), np.where(~up & open_, mid, hi)
    return lo


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suites", nargs="+", default=["val-wide", "test-wide", "test"])
    args = parser.parse_args()
    calls = []
    real = policies.climb_altitudes

    def recording(scenario, u, j, schedule, p_gd, *rest, **kw):
        calls.append((scenario, np.array(u), np.array(schedule), np.array(p_gd)))
        return real(scenario, u, j, schedule, p_gd, *rest, **kw)

    policies.climb_altitudes = recording
    n_scenarios = 0
    for name in args.suites:
        for s in load_suite(name).scenarios.values():
            tour_search.searched_tour_plan(s)
            n_scenarios += 1
    policies.climb_altitudes = real
    slots = differ = not_unimodal = 0
    first_difference = None
    for s, u, schedule, p_gd in calls:
        active = (schedule >= 0) & (p_gd > 0)
        if not active.any():
            continue
        k = np.maximum(schedule, 0)[active]
        d = np.hypot(u[active, 0] - s.gd_xy[k, 0], u[active, 1] - s.gd_xy[k, 1])
        p = p_gd[active]
        c = physics.channel_constants(s)
        altitudes = np.linspace(s.h_min_m, s.h_max_m, policies.CLIMB_GRID)

        grid = physics.rate_gd_to_u_lower_bound(p[:, None], d[:, None], altitudes[None, :], rho0=c["rho0"],
                                                alpha_los=c["alpha_los"], plos_a=c["plos_a"], plos_b=c["plos_b"],
                                                noise_power=s.noise_power_w)
        first_max = np.argmax(grid, axis=1)
        found = bisection(lambda g: grid[np.arange(len(p)), g], policies.CLIMB_GRID, len(p))
        steps = np.sign(np.diff(grid, axis=1))
        # unimodal on the grid: no rise after a fall (ties count as neither)
        fell = np.maximum.accumulate(steps < 0, axis=1)
        rises_after_fall = np.any(fell[:, :-1] & (steps[:, 1:] > 0), axis=1)
        slots += len(p)
        differ += int((found != first_max).sum())
        not_unimodal += int(rises_after_fall.sum())
        if (found != first_max).any() and first_difference is None:
            i = int(np.argmax(found != first_max))
            first_difference = (s.n_gds, float(d[i]), float(p[i]), int(first_max[i]), int(found[i]))
    print(f"{n_scenarios} scenarios of {', '.join(args.suites)}; {len(calls)} climb_altitudes calls; {slots} scheduled "
          f"slots: the bisection's grid point differs from the first maximum on {differ}, the rate is not unimodal "
          f"along the grid on {not_unimodal}" + (f"; first difference (K, d m, p W, grid, bisection): "
                                                  f"{first_difference}" if first_difference else ""))


if __name__ == "__main__":
    main()
