"""A small one-at-a-time sweep of PPO settings on the default scenario, graded against BCD.

Run: ``python scripts/tune_ppo.py [--steps 200000] [--seed 0] [--variants baseline lr_1e-4 ...]``.
Each variant changes one field of :class:`agents.config.PPOConfig`; it trains on the native
vector environment (8 environments) and its deterministic policy is graded every ``--eval-freq``
steps. The table gives the best ASSE as a share of BCD's (any plan, and plans that meet every
constraint) and the wall time. A short budget ranks settings by how fast they learn, which is
what ``train.py``'s default budget needs; it says little about their final level.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from agents.agent import TrainedAgent
from agents.config import PPOConfig
from agents.evaluation import play
from agents.factory import make_vec_env
from solvers import solve
from uav_secure_env import Scenario

VARIANTS = {
    "baseline": {},
    "lr_1e-4": {"learning_rate": 1e-4},
    "lr_1e-3": {"learning_rate": 1e-3},
    "epochs_5": {"n_epochs": 5},
    "log_std_-1": {"log_std_init": -1.0},
    "gamma_0.99": {"gamma": 0.99},
    "net_64x64": {"net_arch": (64, 64)},
    "ent_0.001": {"ent_coef": 0.001},
}


class Grade(BaseCallback):
    """Best deterministic ASSE (and best feasible ASSE) seen every ``freq`` steps."""

    def __init__(self, scenario: Scenario, freq: int):
        super().__init__()
        self.scenario, self.freq, self.last = scenario, freq, 0
        self.best, self.best_feasible = float("-inf"), float("-inf")

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.freq:
            self.last = self.num_timesteps
            agent = TrainedAgent.from_training(self.model, self.model.get_env(), self.scenario, {"algo": "ppo"})
            score = play(agent, self.scenario).score
            self.best = max(self.best, score.asse)
            if score.feasible:
                self.best_feasible = max(self.best_feasible, score.asse)
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200_000, help="environment steps per variant (default: 200000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every run (default: 0)")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="steps between gradings (default: 20000)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                        help="variants to run (default: all)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    scenario = Scenario.paper_default()
    bcd = solve(scenario).asse
    print(f"BCD ASSE {bcd:.4f}; {args.steps:,} steps per variant, seed {args.seed}", flush=True)
    print(f"{'variant':<12} {'best % of BCD':>14} {'best feasible %':>16} {'minutes':>8}", flush=True)
    for name in args.variants:
        cfg = dataclasses.replace(PPOConfig(), **VARIANTS[name])
        venv = make_vec_env(scenario, PPOConfig.default_n_envs, args.seed, gamma=cfg.gamma)
        model = PPO("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=0, **cfg.sb3_kwargs())
        grade = Grade(scenario, args.eval_freq)
        start = time.perf_counter()
        model.learn(total_timesteps=args.steps, callback=grade)
        feasible = f"{100 * grade.best_feasible / bcd:.1f}" if grade.best_feasible > float("-inf") else "none"
        print(f"{name:<12} {100 * grade.best / bcd:>14.1f} {feasible:>16} {(time.perf_counter() - start) / 60:>8.1f}",
              flush=True)


if __name__ == "__main__":
    main()
