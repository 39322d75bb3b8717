"""Environment step rate: DualUAVSecure-v0 next to Gymnasium's Pendulum-v1, measured in the same run.

Run: ``python benchmarks/env_steps.py [--steps 20000] [--repeats 5]``. Both environments are made
with ``gymnasium.make`` (so the same wrappers apply), stepped with pre-sampled random actions and
reset at episode ends; the table gives the median over repeats and the ratio of per-step times.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym

import uav_secure_env  # noqa: F401


def steps_per_second(env_id: str, steps: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(1000)]
    start = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(actions[i % 1000])
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="steps per measurement (default: 20000)")
    parser.add_argument("--repeats", type=int, default=5, help="measurements per environment (default: 5)")
    args = parser.parse_args()
    rates = {"Pendulum-v1": [], "DualUAVSecure-v0": []}
    for _ in range(args.repeats):  # interleaved, so both see the same machine load
        for env_id in rates:
            rates[env_id].append(steps_per_second(env_id, args.steps))
    med = {k: statistics.median(v) for k, v in rates.items()}
    print(f"{'environment':<18} {'median steps/s':>15} {'us/step':>9}")
    for env_id, rate in med.items():
        print(f"{env_id:<18} {rate:>15,.0f} {1e6 / rate:>9.1f}")
    print(f"DualUAVSecure-v0 per-step time = {med['Pendulum-v1'] / med['DualUAVSecure-v0']:.1f} x Pendulum-v1's")


if __name__ == "__main__":
    main()
