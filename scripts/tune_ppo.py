"""A one-at-a-time sweep of PPO settings on the default scenario, over several seeds, graded against BCD.

Run: ``python scripts/tune_ppo.py [--steps 2000000] [--seeds 0 1] [--variants shipped log_std_-0.5 ...]``.
Each variant changes fields of :class:`agents.config.PPOConfig`; it trains on ``PPOConfig.default_n_envs``
environments (the native vector environment) and its deterministic policy is graded every
``--eval-freq`` steps, as ``train.py`` does. The table gives, per variant and seed, the best ASSE as
a share of BCD's (any plan, and plans that meet every constraint), the step count of that best
feasible grading and the wall time. The spread between seeds is as large as most differences
between variants, so compare variants over the same several seeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback

from agents.agent import TrainedAgent
from agents.config import PREVIOUS_PPO_CHANGES, PPOConfig
from agents.evaluation import play
from agents.factory import make_vec_env
from solvers import solve
from uav_secure_env import EnvConfig, Scenario

VARIANTS = {
    "shipped": {},
    "log_std_-0.5": {"log_std_init": -0.5},
    "lr_1e-3": {"learning_rate": 1e-3},
    "batch_320": {"batch_size": 320},
    "batch_1280": {"batch_size": 1_280},
    "net_128x128": {"net_arch": (128, 128)},
    "previous": PREVIOUS_PPO_CHANGES,  # the configuration shipped before: 5x the update cost per sample
}


class Grade(BaseCallback):
    """Best deterministic ASSE (and best feasible ASSE, with its step count) seen every ``freq`` steps.

    ``env_config`` is the environment configuration the model trains in (and is graded in).
    """

    def __init__(self, scenario: Scenario, freq: int, algo: str = "ppo", env_config: EnvConfig | None = None):
        super().__init__()
        self.scenario, self.freq, self.last, self.algo = scenario, freq, 0, algo
        self.settings = {"algo": algo, "env_config": dataclasses.asdict(env_config or EnvConfig())}
        self.history: list[tuple[int, float, float, bool]] = []  # (steps, seconds since the start, ASSE, feasible)
        self._start = time.perf_counter()
        self.best, self.best_feasible, self.best_feasible_at = float("-inf"), float("-inf"), None

    def _on_step(self) -> bool:
        if self.num_timesteps - self.last >= self.freq:
            self.last = self.num_timesteps
            agent = TrainedAgent.from_training(self.model, self.model.get_env(), self.scenario, self.settings)
            score = play(agent, self.scenario).score
            self.history.append((self.num_timesteps, time.perf_counter() - self._start, score.asse, score.feasible))
            self.best = max(self.best, score.asse)
            if score.feasible and score.asse > self.best_feasible:
                self.best_feasible, self.best_feasible_at = score.asse, self.num_timesteps
        return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=PPOConfig.default_timesteps,
                        help=f"environment steps per run (default: {PPOConfig.default_timesteps})")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="seeds of each variant (default: 0 1)")
    parser.add_argument("--eval-freq", type=int, default=20_000, help="steps between gradings (default: 20000)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                        help="variants to run (default: all)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    scenario = Scenario.paper_default()
    bcd = solve(scenario).asse
    n_envs = PPOConfig.default_n_envs
    print(f"BCD ASSE {bcd:.4f}; {args.steps:,} steps per run on {n_envs} environments", flush=True)
    print(f"{'variant':<13} {'seed':>4} {'best % of BCD':>14} {'best feasible %':>16} {'at step':>10} "
          f"{'minutes':>8}", flush=True)
    for name in args.variants:
        cfg = dataclasses.replace(PPOConfig(), **VARIANTS[name])
        for seed in args.seeds:
            venv = make_vec_env(scenario, n_envs, seed, gamma=cfg.gamma)
            model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **cfg.sb3_kwargs(n_envs))
            grade = Grade(scenario, args.eval_freq)
            start = time.perf_counter()
            model.learn(total_timesteps=args.steps, callback=grade)
            found = grade.best_feasible > float("-inf")
            feasible = f"{100 * grade.best_feasible / bcd:.1f}" if found else "none"
            at = f"{grade.best_feasible_at:,}" if found else "-"
            print(f"{name:<13} {seed:>4} {100 * grade.best / bcd:>14.1f} {feasible:>16} {at:>10} "
                  f"{(time.perf_counter() - start) / 60:>8.1f}", flush=True)


if __name__ == "__main__":
    main()
