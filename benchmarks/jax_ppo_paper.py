"""The compiled PPO (agents/jax_ppo.py) on the paper scenario: seeds trained at once under ``vmap``, the deterministic
policy graded against BCD on the numpy environment every ``--eval-freq`` steps (the best grade kept, as train.py's
``best/``), per-seed table, steps/s and wall time.

Run: ``python benchmarks/jax_ppo_paper.py [--seeds 0 1 2] [--timesteps 2000000] [--eval-freq 20480] [--vmap]``.

Each seed's grade: the ASSE of its deterministic episode (``agents.evaluation.play`` in ``DualUAVSecure-v0``, float64,
scored by ``score_plan``) over BCD's on the same scenario, for a feasible plan only; ``best`` the highest feasible
grade over the evaluations (the rank train.py's callback uses: feasible first, then the ratio), ``final`` the last.
The wall time counts training and evaluation, not compilation (reported apart). XLA on one thread per process.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


class _Policy:
    """``predict`` for agents.evaluation.play from one seed's state."""

    def __init__(self, act, state):
        self.act, self.state = act, state

    def predict(self, obs, deterministic=True):
        import numpy as np

        return np.asarray(self.act(self.state, obs[None])[0], dtype=np.float64), None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=2_000_000)
    parser.add_argument("--eval-freq", type=int, default=20_480, help="steps between gradings (whole updates)")
    parser.add_argument("--n-envs", type=int, default=64)
    parser.add_argument("--vmap", action="store_true", help="train the seeds at once in one vmap (default: in turn)")
    parser.add_argument("--anneal-lr", action="store_true")
    args = parser.parse_args()

    import jax
    import numpy as np

    from agents.config import PPOConfig
    from agents.evaluation import play
    from agents.jax_ppo import deterministic_action, make_trainer
    from agents.stats import summarize
    from machine import describe
    from solvers import solve
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv

    print(describe(np, jax) + f"; JAX devices: {jax.devices()}")
    env = DualUAVSecureJaxEnv()
    bcd = solve(env.scenario).asse
    config = PPOConfig(anneal_lr=args.anneal_lr)
    trainer = make_trainer(config, env, env.default_params, args.n_envs, args.timesteps)
    per_chunk = max(args.eval_freq // trainer.rollout_steps, 1)
    chunks = max(args.timesteps // (per_chunk * trainer.rollout_steps), 1)
    act = jax.jit(lambda s, o: deterministic_action(trainer, s, o))
    print(f"BCD ASSE {bcd:.4f}; {len(args.seeds)} seed(s) x {chunks * per_chunk * trainer.rollout_steps:,} steps "
          f"({'one vmap' if args.vmap else 'in turn'}), graded every {per_chunk * trainer.rollout_steps:,} steps")

    def grade(state):
        ep = play(_Policy(act, state), env.scenario)
        return (ep.score.asse / bcd if ep.score.feasible else None), ep.score.feasible

    groups = [args.seeds] if args.vmap else [[s] for s in args.seeds]
    results, compile_s, train_s = {}, 0.0, 0.0
    for group in groups:
        init = jax.jit(jax.vmap(trainer.init))
        step = jax.jit(jax.vmap(lambda s: trainer.train(s, per_chunk)))
        start = time.perf_counter()
        states = init(jax.vmap(jax.random.key)(np.asarray(group)))
        jax.block_until_ready(step.lower(states).compile())
        compile_s += time.perf_counter() - start
        best = {s: (-1, -1.0, None) for s in group}
        curve = {s: [] for s in group}
        start = time.perf_counter()
        for c in range(chunks):
            states, metrics = jax.block_until_ready(step(states))
            for i, seed in enumerate(group):
                ratio, feasible = grade(jax.tree.map(lambda x, i=i: x[i], states))
                curve[seed].append(ratio)
                rank = (int(feasible), ratio or 0.0)
                if rank > best[seed][:2]:
                    best[seed] = (*rank, (c + 1) * per_chunk * trainer.rollout_steps)
        wall = time.perf_counter() - start
        train_s += wall
        for seed in group:
            results[seed] = {"best": best[seed][1] if best[seed][0] else None, "at": best[seed][2],
                             "final": curve[seed][-1], "wall_s": wall / len(group)}
            print(f"seed {seed}: best {_pct(results[seed]['best'])} at {best[seed][2]:,} steps, final "
                  f"{_pct(results[seed]['final'])}; {wall / len(group) / 60:.1f} min per seed", flush=True)
    steps = chunks * per_chunk * trainer.rollout_steps
    print(f"\n{len(args.seeds) * steps / train_s:,.0f} steps/s over all seeds (training and grading; compile "
          f"{compile_s:.0f} s apart); {train_s / 60:.1f} min in all")
    best = [r["best"] if r["best"] is not None else 0.0 for r in results.values()]
    print("best/ % of BCD per seed: " + ", ".join(f"{seed}: {_pct(r['best'])}" for seed, r in results.items()))
    if len(best) >= 2:
        s = summarize(np.asarray(best) * 100)
        print(f"median {np.median(best) * 100:.1f} %, mean {s.mean:.1f} %, IQM {s.iqm:.1f} % "
              f"(95 % CI {s.iqm_ci_low:.1f}-{s.iqm_ci_high:.1f}), worst {min(best) * 100:.1f} % (an infeasible "
              f"best counts 0)")


def _pct(x) -> str:
    return "infeasible" if x is None else f"{x * 100:.1f} %"


if __name__ == "__main__":
    os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    main()
