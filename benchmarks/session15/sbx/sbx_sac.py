"""SBX's SAC and CrossQ (JAX, sbx-rl 0.28.0) on the paper scenario within a wall-clock budget (issue #23, item 2).

A trial script, not part of the package: ``PYTHONPATH=/path/to/sbx-pkgs python benchmarks/session15/sbx/sbx_sac.py
--algo crossq --minutes 10 --seed 0 [--residual]`` (sbx-rl and tfp-nightly installed beside the venv with ``pip
install --target DIR --no-deps sbx-rl==0.28.0 tfp-nightly dm-tree gast decorator six absl-py cloudpickle``: sbx-rl
needs SB3 >= 2.9, which the project has). The environments are the SB3 path's (``agents.factory.make_vec_env``, the
native vector environment where n_envs >= 16, observation and reward normalisation), graded as ``train.py`` grades:
the deterministic policy on the paper scenario every ``--eval-freq`` steps against BCD (``scripts/tune_ppo.Grade``).
Prints the machine, the best feasible % of BCD with its step and minute, the steps and the gradient updates.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from stable_baselines3.common.callbacks import CallbackList  # noqa: E402

from agents.factory import make_vec_env  # noqa: E402
from machine import describe  # noqa: E402
from solvers import solve  # noqa: E402
from tune_ppo import Grade  # noqa: E402
from tune_sac import WallClock  # noqa: E402
from uav_secure_env import EnvConfig, Scenario  # noqa: E402

RESIDUAL = EnvConfig(enforce_budgets=True, gd_order="x", residual_to="tour-climb", distance_penalty=100.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algo", choices=["sac", "crossq"], default="crossq")
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=4)
    parser.add_argument("--gradient-steps", type=int, default=1)
    parser.add_argument("--residual", action="store_true", help="the generalist's environment (tour-climb residual)")
    parser.add_argument("--enforce", action="store_true", help="budgets projected (free agent)")
    parser.add_argument("--net", type=int, nargs="+", default=[256, 256])
    parser.add_argument("--critic-net", type=int, nargs="+", default=None, help="CrossQ's critic (default 1024 1024)")
    parser.add_argument("--eval-freq", type=int, default=20_000)
    parser.add_argument("--curve", help="CSV of the gradings")
    args = parser.parse_args()
    import jax
    import sbx

    torch.set_num_threads(1)
    print(describe(np, torch, jax, sbx), flush=True)
    scenario = Scenario.paper_default()
    bcd = solve(scenario).asse
    env_config = RESIDUAL if args.residual else EnvConfig(enforce_budgets=args.enforce)
    venv = make_vec_env(scenario, args.n_envs, args.seed, gamma=0.995, config=env_config)
    common = dict(learning_rate=3e-4, buffer_size=300_000, batch_size=256, gamma=0.995, learning_starts=5_000,
                  train_freq=1, gradient_steps=args.gradient_steps, seed=args.seed, verbose=0)
    if args.algo == "sac":
        model = sbx.SAC("MlpPolicy", venv, tau=0.005, policy_kwargs={"net_arch": args.net}, **common)
    else:
        kwargs = {"net_arch": {"pi": args.net, "qf": args.critic_net or [1024, 1024]}}
        model = sbx.CrossQ("MlpPolicy", venv, policy_kwargs=kwargs, **common)
    grade = Grade(scenario, args.eval_freq, algo="sac", env_config=env_config)
    start = time.perf_counter()
    model.learn(total_timesteps=100_000_000, callback=CallbackList([grade, WallClock(60 * args.minutes)]))
    wall = time.perf_counter() - start
    found = grade.best_feasible > float("-inf")
    when = [(s, t) for s, t, a, f in grade.history if f and a == grade.best_feasible]
    print(f"{args.algo} seed {args.seed} ({'residual to tour-climb' if args.residual else 'free'}, {args.n_envs} envs, "
          f"{args.gradient_steps} updates per vector step, nets {args.net} / {args.critic_net}): best feasible "
          + (f"{100 * grade.best_feasible / bcd:.1f} % of BCD at {when[0][0]:,} steps ({when[0][1] / 60:.1f} min)"
             if found else "none")
          + f"; best any {100 * grade.best / bcd:.1f} %; {model.num_timesteps:,} steps, {model._n_updates:,} updates "
          f"({model._n_updates / wall:.0f}/s) in {wall / 60:.1f} min", flush=True)
    if args.curve:
        rows = [f"{s},{t / 60:.2f},{100 * a / bcd:.2f},{f}" for s, t, a, f in grade.history]
        Path(args.curve).write_text("\n".join(["steps,minutes,pct_of_bcd,feasible", *rows]) + "\n")


if __name__ == "__main__":
    main()
