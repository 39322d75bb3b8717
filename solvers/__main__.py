"""``python -m solvers solve``: run Algorithm 1 (or a benchmark scheme) on a scenario and write the result JSON."""

from __future__ import annotations

import argparse

from uav_secure_env.cli import load_scenario, run_cli

from .bcd import SolverSettings
from .initial import SCHEMES
from .result import solve


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m solvers", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("solve", help="solve one scenario and write the result JSON")
    p.add_argument("--scenario", help="scenario JSON (default: the paper's Table III)")
    p.add_argument("--scheme", choices=SCHEMES, default="proposed", help="proposed (default), fuoj, ujnp or uj2d")
    p.add_argument("--out", required=True, help="result JSON to write (plan under 'plan', ASSE under 'asse')")
    p.add_argument("--max-iterations", type=int, default=SolverSettings.max_iterations, help="outer iterations")
    p.add_argument("--epsilon", type=float, default=SolverSettings.epsilon, help="relative-gain stopping threshold")
    p.add_argument("--no-cache", action="store_true", help="solve even if a cached result exists")
    args = parser.parse_args()
    settings = SolverSettings(scheme=args.scheme, max_iterations=args.max_iterations, epsilon=args.epsilon)
    result = solve(load_scenario(args.scenario), settings, use_cache=not args.no_cache)
    result.save(args.out)
    t = result.timings
    print(f"{args.scheme}: ASSE {result.asse:.4f} bps/Hz (exact expected SE {result.asse_exact:.4f}), "
          f"feasible {result.feasible}, {result.iterations} iterations, {t['total_s']:.1f} s -> {args.out}")
    return 0 if result.feasible else 1


if __name__ == "__main__":
    run_cli(main)
