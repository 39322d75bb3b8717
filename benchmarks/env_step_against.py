"""The single environment's episode against an earlier revision of the code: the same actions, the same plans bit
for bit, the time of each side by side in one run.

Run: ``python benchmarks/env_step_against.py REV [--suite test] [--n 16] [--repeats 7] [--config JSON]``.

The generalist's environment (``--config``, by default ``models/ppo-general/seed0``'s: the budget projections and
the tour's residual, where most of a step's time goes) plays the first ``--n`` scenarios of ``--suite`` with
actions drawn once (uniform in [-0.5, 0.5]: corrections to the heuristic that trigger the projections often).
Each revision (this working tree and ``REV``, checked out by ``git worktree`` into a temporary folder) replays
them in a process of its own: ``reset`` and the 40 steps of every scenario, ``--repeats`` times, the two
revisions' processes alternating so that both see the same machine load. It prints each side's median time per
episode, their ratio, and whether every plan and return is the same bit for bit (a speed change that keeps
the floats).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# run in each revision's folder (argv: suite, n, config JSON, actions .npz, output .npz): time every episode once
_REPLAY = r"""
import json, sys, time, warnings
import numpy as np
warnings.simplefilter("ignore")
import gymnasium as gym
import uav_secure_env
from uav_secure_env.suites import load_suite
suite, n, config, out = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3]), sys.argv[5]
actions = np.load(sys.argv[4])
entries = load_suite(suite).entries[:n]
envs = [gym.make("DualUAVSecure-v0", scenario=e.scenario, config=config).unwrapped for e in entries]
times, plans = [], {}
for i, env in enumerate(envs):
    env.reset(seed=0)  # the heuristic's plan, built at the first reset, is left out of the timing
    start = time.perf_counter()
    env.reset(seed=0)
    total = 0.0
    for a in actions[f"s{i}"]:
        total += env.step(a)[1]
    times.append(time.perf_counter() - start)
    p = env.episode_plan()
    plans[f"s{i}"] = np.concatenate([p.u.ravel(), p.j.ravel(), p.p_gd, p.p_j, p.schedule, [total]])
np.savez(out, times=np.array(times), **plans)
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rev", help="the git revision to compare with (a commit, a tag, HEAD~3, ...)")
    parser.add_argument("--suite", default="test")
    parser.add_argument("--n", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--config", default=None, help="EnvConfig as JSON (default: models/ppo-general/seed0's)")
    args = parser.parse_args()
    if args.n < 1 or args.repeats < 1:
        parser.error("--n and --repeats must be at least 1")
    import numpy as np

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from machine import describe

    config = args.config or json.dumps(json.loads((ROOT / "models/ppo-general/seed0/settings.json").read_text())
                                       ["env_config"])
    rng = np.random.default_rng(0)
    env_env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory(prefix="uav-env-step-") as tmp:
        tmp = Path(tmp)
        old = tmp / "rev"
        subprocess.run(["git", "worktree", "add", "--detach", str(old), args.rev], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            from uav_secure_env.suites import load_suite

            entries = load_suite(args.suite).entries[:args.n]
            np.savez(tmp / "actions.npz", **{f"s{i}": rng.uniform(-0.5, 0.5, (e.scenario.n_slots, 9 + e.scenario.n_gds))
                                             .astype(np.float32) for i, e in enumerate(entries)})
            sides = {"this tree": ROOT, args.rev: old}
            times: dict[str, list[float]] = {name: [] for name in sides}
            plans: dict[str, dict] = {}
            for r in range(args.repeats):
                for side, (name, folder) in enumerate(sides.items()):
                    out = tmp / f"side{side}-repeat{r}.npz"
                    subprocess.run([sys.executable, "-c", _REPLAY, args.suite, str(args.n), config,
                                    str(tmp / "actions.npz"), str(out)], cwd=folder, check=True, env=env_env)
                    data = np.load(out)
                    times[name] += data["times"].tolist()
                    plans.setdefault(name, {k: data[k] for k in data.files if k != "times"})
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, capture_output=True)
    print(describe(np))
    print(f"{len(entries)} scenarios of {args.suite}, {args.repeats} interleaved repeats, config {config}")
    medians = {name: statistics.median(t) for name, t in times.items()}
    for name, med in medians.items():
        print(f"  {name:>12}: {med * 1e3:.3f} ms per episode (reset + {entries[0].scenario.n_slots} steps)")
    (new, rev), (t_new, t_rev) = medians.keys(), medians.values()
    same = all(np.array_equal(plans[new][k], plans[rev][k]) for k in plans[new])
    print(f"  {rev} / this tree: {t_rev / t_new:.2f}x; plans and returns the same bit for bit: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
