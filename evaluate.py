"""Evaluate plans and policies on a scenario.

Subcommands:
    score --plan P.json [--scenario S.json]
        print score_plan's JSON for a plan: the ASSE under "asse" (the paper's objective, p01a),
        "asse_exact" (full PLoS expected SE), each GD's average SSE, every constraint of P1 with its
        value, limit and slack, and the per-slot values.
"""

from __future__ import annotations

import argparse

from uav_secure_env import Plan, score_plan
from uav_secure_env.cli import load_scenario, print_json, run_cli


def main() -> int:
    parser = argparse.ArgumentParser(prog="python evaluate.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("score", help="score a plan JSON with score_plan")
    p.add_argument("--plan", required=True, help="plan JSON with keys u, j, p_gd, p_j, schedule")
    p.add_argument("--scenario", help="scenario JSON (default: the paper's Table III)")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    print_json(score_plan(scenario, Plan.load(args.plan)).to_dict())
    return 0


if __name__ == "__main__":
    run_cli(main)
