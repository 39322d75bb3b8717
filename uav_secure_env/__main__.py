"""``python -m uav_secure_env``: print the scenario, or run the straight-line demo.

Subcommands:
    scenario [--scenario S.json] [--describe]   print the scenario as JSON (or the parameter table)
    demo [--scenario S.json] [--out DIR] [--seed N]
        play the straight-line heuristic in DualUAVSecure-v0, check its return against score_plan,
        and write plan.json, score.json and episode.png to DIR
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

from . import PlanPolicy, score_plan, straight_line_plan
from .cli import ArgumentParser, load_scenario, path_arg, print_json, run_cli, seed_arg
from .outputs import claim_folder, written_whole
from .scenario import Scenario, atomic_write_text


def _describe() -> str:
    lines = ["| key | default | unit | meaning | source |", "|---|---|---|---|---|"]
    for r in Scenario.describe():
        lines.append(f"| `{r['key']}` | {json.dumps(r['default'])} | {r['unit']} | {r['doc']} | {r['source']} |")
    return "\n".join(lines)


def _demo(args) -> int:
    inputs = {"--scenario": args.scenario}
    out = claim_folder(args.out, "demo", inputs=inputs)  # before the episode
    scenario = load_scenario(args.scenario)
    env = gym.make("DualUAVSecure-v0", scenario=scenario, render_mode="rgb_array")
    plan = straight_line_plan(scenario)
    policy = PlanPolicy(scenario, plan)
    obs, _ = env.reset(seed=args.seed)
    episode_return, done, steps = 0.0, False, 0
    start = time.perf_counter()
    while not done:
        action, _ = policy.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        episode_return += reward
        steps += 1
        done = terminated or truncated
    elapsed = time.perf_counter() - start
    played = env.unwrapped.episode_plan()
    score = score_plan(scenario, played)
    from PIL import Image  # matplotlib depends on Pillow

    with written_whole(out, "demo", inputs=inputs) as tmp:
        played.save(tmp / "plan.json", scenario)  # with its scenario: `evaluate.py score` scores it on that
        atomic_write_text(tmp / "score.json", json.dumps(score.to_dict(), indent=2) + "\n")
        Image.fromarray(env.render()).save(tmp / "episode.png", format="PNG")
    env.close()
    gap = abs(episode_return - score.asse)
    print(f"straight-line heuristic on {'the default scenario' if args.scenario is None else args.scenario}")
    print(f"  episode return (env)   {episode_return:.6f} bps/Hz over {steps} slots ({steps / elapsed:,.0f} steps/s)")
    print(f"  ASSE (score_plan)      {score.asse:.6f} bps/Hz   |return - ASSE| = {gap:.1e}")
    print(f"  ASSE, exact expected   {score.asse_exact:.6f} bps/Hz")
    print(f"  per-GD SSE             {np.round(score.gd_sse, 4).tolist()} (R_min = {scenario.r_min_bps_hz})")
    print(f"  all constraints met    {score.feasible} {score.violations or ''}")
    print(f"  wrote {out / 'plan.json'}, {out / 'score.json'}, {out / 'episode.png'}")
    return 0 if gap <= 1e-9 * max(1.0, abs(score.asse)) or not score.feasible else 1


def main() -> int:
    parser = ArgumentParser(prog="python -m uav_secure_env", description=__doc__,
                            formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("scenario", help="print the scenario as JSON")
    p.add_argument("--scenario", type=path_arg,
                   help="scenario JSON to validate and print (default: the paper's Table III)")
    p.add_argument("--describe", action="store_true", help="print the parameter table (Markdown) instead")
    p = sub.add_parser("demo", help="play the straight-line heuristic and score it")
    p.add_argument("--scenario", type=path_arg, help="scenario JSON (default: the paper's Table III)")
    p.add_argument("--out", type=path_arg, default="runs/demo", help="output folder (default: runs/demo)")
    p.add_argument("--seed", type=seed_arg, default=0, help="reset seed (default: 0)")
    args = parser.parse_args()
    if args.command == "scenario":
        if args.describe:
            print(_describe())
        else:
            print_json(load_scenario(args.scenario).to_dict())
        return 0
    return _demo(args)


if __name__ == "__main__":
    run_cli(main)
