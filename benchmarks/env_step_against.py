"""The single environment's episode against an earlier revision of the code: the same actions, the same plans bit
for bit, the time of each side by side in one run; with ``--vector B``, the native vector environment's steps.

Run: ``python benchmarks/env_step_against.py REV [--suite test] [--n 16] [--repeats 7] [--config JSON]
[--vector B [--steps S]]``.

With ``--vector B`` each revision steps ``DualUAVSecureVectorEnv(num_envs=B, config, randomizer=ScenarioRandomizer())``
reset with seed 0 through ``--steps`` steps of the same actions (drawn once, uniform in [-0.5, 0.5]; episodes end and
autoreset on the way, and every reset draws a new scenario), ``--repeats`` times, alternating; it prints each side's
median time per step of the batch and whether the observations, rewards, flags and every ``info`` array are the same
bit for bit. ``--callgrind`` (with ``--vector``) also counts each side's instructions per batch step under valgrind's
callgrind: a run of ``--steps`` steps less a run of none, one each; unlike the time, the count does not move with the
load of a shared machine.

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

# the same for the vector environment (argv: B, steps, config JSON, actions .npy, output .npz): time the steps once
_REPLAY_VECTOR = r"""
import hashlib, json, sys, time, warnings
import numpy as np
warnings.simplefilter("ignore")
from uav_secure_env import ScenarioRandomizer
from uav_secure_env.vector_env import DualUAVSecureVectorEnv
b, steps, config, out = int(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3]), sys.argv[5]
actions = np.load(sys.argv[4])
env = DualUAVSecureVectorEnv(num_envs=b, config=config, randomizer=ScenarioRandomizer())
digest = hashlib.sha256()
obs, info = env.reset(seed=0)
start = time.perf_counter()
for t in range(steps):
    obs, reward, terminated, truncated, info = env.step(actions[t])
    if t % 7 == 0:  # a sample of the steps, hashed outside the timing of most of them
        for x in (obs, reward, terminated, truncated, *(info[k] for k in sorted(info))):
            digest.update(np.ascontiguousarray(x).tobytes())
elapsed = time.perf_counter() - start
np.savez(out, times=np.array([elapsed / max(steps, 1)]), digest=np.frombuffer(digest.digest(), dtype=np.uint8))
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("rev", help="the git revision to compare with (a commit, a tag, HEAD~3, ...)")
    parser.add_argument("--suite", default="test")
    parser.add_argument("--n", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--config", default=None, help="EnvConfig as JSON (default: models/ppo-general/seed0's)")
    parser.add_argument("--vector", type=int, default=None, metavar="B",
                        help="time the native vector environment of B environments instead")
    parser.add_argument("--steps", type=int, default=400, help="with --vector: steps of the batch (default: 400)")
    parser.add_argument("--callgrind", action="store_true", help="with --vector: instructions per step, by valgrind")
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
            if args.vector is not None:
                np.save(tmp / "actions.npy", rng.uniform(-0.5, 0.5, (args.steps, args.vector, 9 + 4))
                        .astype(np.float32))
            np.savez(tmp / "actions.npz", **{f"s{i}": rng.uniform(-0.5, 0.5, (e.scenario.n_slots, 9 + e.scenario.n_gds))
                                             .astype(np.float32) for i, e in enumerate(entries)})
            sides = {"this tree": ROOT, args.rev: old}
            times: dict[str, list[float]] = {name: [] for name in sides}
            plans: dict[str, dict] = {}
            for r in range(args.repeats):
                for side, (name, folder) in enumerate(sides.items()):
                    out = tmp / f"side{side}-repeat{r}.npz"
                    if args.vector is not None:
                        cmd = [_REPLAY_VECTOR, str(args.vector), str(args.steps), config, str(tmp / "actions.npy")]
                    else:
                        cmd = [_REPLAY, args.suite, str(args.n), config, str(tmp / "actions.npz")]
                    subprocess.run([sys.executable, "-c", *cmd, str(out)], cwd=folder, check=True, env=env_env)
                    data = np.load(out)
                    times[name] += data["times"].tolist()
                    plans.setdefault(name, {k: data[k] for k in data.files if k != "times"})
            counts = {}
            if args.callgrind:
                for name, folder in sides.items():
                    runs = []
                    for steps in (0, args.steps):
                        res = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out",
                                              sys.executable, "-c", _REPLAY_VECTOR, str(args.vector), str(steps),
                                              config, str(tmp / "actions.npy"), str(tmp / "cg.npz")],
                                             cwd=folder, check=True, env=env_env, capture_output=True, text=True)
                        runs.append(int(res.stderr.split("Collected :")[1].split()[0]))
                    counts[name] = (runs[1] - runs[0]) / args.steps
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT, capture_output=True)
    print(describe(np))
    medians = {name: statistics.median(t) for name, t in times.items()}
    if args.vector is not None:
        print(f"the vector environment, B = {args.vector}, {args.steps} steps over ScenarioRandomizer() draws, "
              f"{args.repeats} interleaved repeats, config {config}")
        for name, med in medians.items():
            count = f", {counts[name]:,.0f} instructions per batch step" if counts else ""
            print(f"  {name:>12}: {med * 1e6:.1f} us per batch step ({args.vector / med:,.0f} env steps/s){count}")
    else:
        print(f"{len(entries)} scenarios of {args.suite}, {args.repeats} interleaved repeats, config {config}")
        for name, med in medians.items():
            print(f"  {name:>12}: {med * 1e3:.3f} ms per episode (reset + {entries[0].scenario.n_slots} steps)")
    (new, rev), (t_new, t_rev) = medians.keys(), medians.values()
    same = all(np.array_equal(plans[new][k], plans[rev][k]) for k in plans[new])
    what = "observations, rewards, flags and infos" if args.vector is not None else "plans and returns"
    print(f"  {rev} / this tree: {t_rev / t_new:.2f}x; {what} the same bit for bit: {same}")
    if counts:
        print(f"  instructions, this tree / {rev}: {counts[new] / counts[rev]:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
