"""SAC settings on the default scenario within a wall-clock budget, over seeds, graded against BCD (issue #13).

Run: ``python scripts/tune_sac.py [--minutes 30] [--seeds 0] [--variants shipped small_16x4 ...]``.

Each variant changes fields of :class:`agents.config.SACConfig` and the number of environments (SAC
makes ``gradient_steps`` updates per vector step of ``n_envs`` environments, so the two set how many
transitions each update stands for); it trains until ``--minutes`` of wall time have passed (or
``--steps``), and its deterministic policy is graded every ``--eval-freq`` steps as ``train.py`` does
(:class:`tune_ppo.Grade`). The table gives, per variant and seed, the best ASSE as a share of BCD's (any
plan, and plans that meet every constraint), the step count of that best feasible grading, the steps
and updates done and the wall time. Run variants one at a time for comparable minutes: two at once on
two cores share memory bandwidth.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import torch
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agents.config import SACConfig  # noqa: E402
from agents.factory import make_vec_env  # noqa: E402
from solvers import solve  # noqa: E402
from tune_ppo import Grade  # noqa: E402
from uav_secure_env import EnvConfig, Scenario  # noqa: E402
from uav_secure_env.scenario import atomic_write_text  # noqa: E402

#: the environment of the residual variants: actions correct the tour heuristic's plan, budgets enforced
RESIDUAL = EnvConfig(enforce_budgets=True, residual_to="tour")

#: name -> (SACConfig changes, environments, environment configuration)
VARIANTS = {
    "shipped": ({}, SACConfig.default_n_envs, EnvConfig()),  # 256x256, 4 environments, 1 update per vector step
    "small_16x4": ({"net_arch": (64, 64), "gradient_steps": 4}, 16, EnvConfig()),  # 4 transitions per update
    "small_16x8": ({"net_arch": (64, 64), "gradient_steps": 8}, 16, EnvConfig()),  # 2 transitions per update
    "residual_16x4": ({"net_arch": (64, 64), "gradient_steps": 4}, 16, RESIDUAL),  # small_16x4 on the tour
    "residual_4x1": ({}, SACConfig.default_n_envs, RESIDUAL),  # the shipped SAC on the tour
}


class WallClock(BaseCallback):
    """Stop training after ``seconds`` of wall time."""

    def __init__(self, seconds: float):
        super().__init__()
        self.seconds, self.start = seconds, time.perf_counter()

    def _on_step(self) -> bool:
        return time.perf_counter() - self.start < self.seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=30.0, help="wall-clock budget per run (default: 30)")
    parser.add_argument("--steps", type=int, default=10_000_000, help="step cap per run (default: 10,000,000)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds of each variant (default: 0)")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="steps between gradings (default: 20000)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                        help="variants to run (default: all)")
    parser.add_argument("--curves", help="folder for each run's gradings, <variant>-seed<seed>.csv (steps, minutes, "
                        "%% of BCD, feasible)")
    args = parser.parse_args()
    if args.minutes <= 0 or args.steps < 1 or args.eval_freq < 1:
        parser.error("--minutes, --steps and --eval-freq must be positive")
    torch.set_num_threads(1)
    scenario = Scenario.paper_default()
    bcd = solve(scenario).asse
    print(f"BCD ASSE {bcd:.4f}; {args.minutes:g} min per run", flush=True)
    print(f"{'variant':<12} {'seed':>4} {'best % of BCD':>14} {'best feasible %':>16} {'at step':>10} "
          f"{'steps':>10} {'updates':>10} {'minutes':>8}", flush=True)
    for name in args.variants:
        changes, n_envs, env_config = VARIANTS[name]
        cfg = dataclasses.replace(SACConfig(), **changes)
        for seed in args.seeds:
            venv = make_vec_env(scenario, n_envs, seed, gamma=cfg.gamma, config=env_config)
            model = SAC("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **cfg.sb3_kwargs(n_envs))
            grade = Grade(scenario, args.eval_freq, algo="sac", env_config=env_config)
            start = time.perf_counter()
            model.learn(total_timesteps=args.steps, callback=CallbackList([grade, WallClock(60 * args.minutes)]))
            if args.curves:
                rows = [f"{s},{t / 60:.2f},{100 * a / bcd:.2f},{f}" for s, t, a, f in grade.history]
                atomic_write_text(Path(args.curves) / f"{name}-seed{seed}.csv",
                                  "\n".join(["steps,minutes,pct_of_bcd,feasible", *rows]) + "\n")
            found = grade.best_feasible > float("-inf")
            feasible = f"{100 * grade.best_feasible / bcd:.1f}" if found else "none"
            at = f"{grade.best_feasible_at:,}" if found else "-"
            print(f"{name:<12} {seed:>4} {100 * grade.best / bcd:>14.1f} {feasible:>16} {at:>10} "
                  f"{model.num_timesteps:>10,} {model._n_updates:>10,} {(time.perf_counter() - start) / 60:>8.1f}",
                  flush=True)


if __name__ == "__main__":
    main()
