"""SB3 PPO training throughput: DummyVecEnv of single environments vs the native vector environment.

Run: ``python benchmarks/train_throughput.py [--steps 40960] [--envs 8 64] [--repeats 3]``. For each
number of environments, PPO (the shipped ``agents.config.PPOConfig``, one torch thread) trains
``--steps`` environment steps on each vectorisation, interleaved so both see the same machine load;
the table gives the median steps/s and their ratio. It also checks that the learning result is the
same: after training with the same seed the two policies' parameters must be identical, because
the native environment reproduces the single environments bit for bit.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch
from stable_baselines3 import PPO

from agents.config import PPOConfig
from agents.factory import make_vec_env
from uav_secure_env import Scenario


def train(vectorization: str, n_envs: int, steps: int, seed: int = 0) -> tuple[float, PPO]:
    cfg = PPOConfig()
    venv = make_vec_env(Scenario.paper_default(), n_envs, seed, gamma=cfg.gamma, vectorization=vectorization)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **cfg.sb3_kwargs())
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return model.num_timesteps / (time.perf_counter() - start), model


def same_parameters(a: PPO, b: PPO) -> bool:
    pa, pb = a.policy.state_dict(), b.policy.state_dict()
    return pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=40_960, help="environment steps per run (default: 40960)")
    parser.add_argument("--envs", type=int, nargs="+", default=[8, 64], help="numbers of environments (default: 8 64)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per setting (default: 3)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"{'n_envs':>6} {'DummyVecEnv steps/s':>20} {'native steps/s':>15} {'ratio':>6} {'same policy':>12}")
    for n_envs in args.envs:
        rates = {"dummy": [], "native": []}
        same = True
        for _ in range(args.repeats):
            models = {}
            for vec in rates:
                rate, models[vec] = train(vec, n_envs, args.steps)
                rates[vec].append(rate)
            same &= same_parameters(models["dummy"], models["native"])
        dummy, native = statistics.median(rates["dummy"]), statistics.median(rates["native"])
        print(f"{n_envs:>6} {dummy:>20,.0f} {native:>15,.0f} {native / dummy:>6.2f} {str(same):>12}")


if __name__ == "__main__":
    main()
