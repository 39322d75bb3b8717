"""BCD plans of training scenarios: demonstrations for pretraining a generalist agent by behaviour cloning.

Run: ``python scripts/bcd_demonstrations.py [--n 1000] [--out runs/demos] [--jobs 1] [--ray [ADDRESS]]``.

Scenario i is ``ScenarioRandomizer(exclude=test and val).sample(paper default, rng_i)`` with
``rng_i = np.random.default_rng(SeedSequence(SUITE_ENTROPY, spawn_key=(DEMO_STREAM, i)))``: the
benchmark distribution, from a seed stream of its own, never one of the held-out ``test`` suite's
scenarios nor of the ``val`` suite's (model selection must not see its own scenarios' plans). Each
solved scenario is appended to ``OUT/demos.jsonl`` as soon as it is solved (one JSON object per line:
``id``, ``scenario``, ``plan``, ``asse``, ``feasible``, ``solve_s``), flushed and fsynced, so an interrupted
run keeps what it solved and a rerun solves only the missing ids. A scenario BCD cannot solve is
recorded with its ``status`` and message (and not used for cloning).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.bc import read_demos  # noqa: E402
from solvers import SolverSettings  # noqa: E402
from solvers.sweep import solve_many  # noqa: E402
from uav_secure_env import Plan, Scenario, ScenarioRandomizer, score_plan  # noqa: E402
from uav_secure_env.randomizer import fingerprint  # noqa: E402
from uav_secure_env.suites import SUITE_ENTROPY, SUITE_STREAMS, held_out_fingerprints, load_suite  # noqa: E402

#: The seed stream of the demonstrations (the suites use SUITE_STREAMS: 1 and 2).
DEMO_STREAM = 3
assert DEMO_STREAM not in SUITE_STREAMS.values()


def demo_scenarios(n: int, start: int = 0) -> dict[str, Scenario]:
    """Scenarios ``start .. start + n - 1`` of the demonstration stream, by id ``demo_%05d``."""
    excluded = held_out_fingerprints() | frozenset(fingerprint(s) for s in load_suite("val").scenarios.values())
    randomizer = ScenarioRandomizer(exclude=excluded)
    base = Scenario.paper_default()
    return {f"demo_{i:05d}": randomizer.sample(base, np.random.default_rng(np.random.SeedSequence(
        SUITE_ENTROPY, spawn_key=(DEMO_STREAM, i)))) for i in range(start, start + n)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=1000, help="scenarios 0..n-1 of the stream (default: 1000)")
    parser.add_argument("--out", default="runs/demos", help="folder of demos.jsonl (default: runs/demos)")
    parser.add_argument("--jobs", type=int, default=1, help="solver processes (default: 1)")
    parser.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                        help="solve on Ray (a local instance, or the cluster at ADDRESS)")
    args = parser.parse_args()
    if args.n < 1 or args.jobs < 1:
        parser.error("--n and --jobs must be >= 1")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "demos.jsonl"
    done = {r["id"] for r in read_demos(path)} if path.is_file() else set()
    scenarios = {sid: s for sid, s in demo_scenarios(args.n).items() if sid not in done}
    print(f"{len(done)} already solved in {path}; solving {len(scenarios)}", flush=True)
    start = time.perf_counter()
    with open(path, "a") as f:
        def on_done(sid: str, outcome: dict) -> None:
            record = {"id": sid, "scenario": scenarios[sid].to_dict(), "status": outcome["status"],
                      "solve_s": outcome.get("wall_s")}
            if outcome["status"] == "ok":
                plan = Plan.from_dict(outcome["result"]["plan"])
                score = score_plan(scenarios[sid], plan)
                record.update(plan=outcome["result"]["plan"], asse=score.asse, feasible=score.feasible)
            else:
                record["message"] = outcome.get("message")
            f.write(json.dumps(record) + "\n")
            f.flush()
            os.fsync(f.fileno())
            print(f"{sid} {outcome['status']} {record.get('asse', float('nan')):.4f} "
                  f"({time.perf_counter() - start:.0f} s)", flush=True)

        solve_many([(sid, s, SolverSettings()) for sid, s in scenarios.items()], jobs=args.jobs,
                   use_ray=args.ray is not None, ray_address=args.ray or None, on_done=on_done)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
