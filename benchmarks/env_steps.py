"""Environment step rates, each next to its baseline in the same run.

Run: ``python benchmarks/env_steps.py [--steps 20000] [--repeats 5] [--batches 1 64 1024 4096]``.

1. The single environment next to Gymnasium's Pendulum-v1: both made with ``gymnasium.make`` (so
   the same wrappers apply), stepped with pre-sampled random actions and reset at episode ends.
2. ``SyncVectorEnv`` of single environments next to the native ``DualUAVSecureVectorEnv``
   (``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``) at each batch size B.

Times are CPU seconds of this process (``time.process_time``): everything here is single-threaded
and the machine is shared, so CPU time is the steadier measure. Each table gives the median over
``--repeats`` interleaved measurements, so both sides of a ratio see the same machine load.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
from gymnasium.vector import SyncVectorEnv

import uav_secure_env  # noqa: F401
from machine import describe


def single_env_seconds_per_step(env_id: str, steps: int, seed: int = 0) -> float:
    env = gym.make(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(1000)]
    start = time.process_time()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(actions[i % 1000])
        if terminated or truncated:
            env.reset()
    return (time.process_time() - start) / steps


def vector_env_seconds_per_step(envs, steps: int) -> float:
    envs.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, envs.action_space.shape).astype(np.float32)
    start = time.process_time()
    for _ in range(steps):
        envs.step(actions)
    return (time.process_time() - start) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20_000, help="single-env steps per measurement (default: 20000)")
    parser.add_argument("--repeats", type=int, default=5, help="measurements per setting (default: 5)")
    parser.add_argument("--batches", type=int, nargs="+", default=[1, 64, 1024, 4096],
                        help="vector batch sizes B (default: 1 64 1024 4096)")
    args = parser.parse_args()
    print(describe(np, gym) + "\n")

    per_step = {"Pendulum-v1": [], "DualUAVSecure-v0": []}
    for _ in range(args.repeats):  # interleaved, so both see the same machine load
        for env_id in per_step:
            per_step[env_id].append(single_env_seconds_per_step(env_id, args.steps))
    med = {k: statistics.median(v) for k, v in per_step.items()}
    print(f"{'single environment':<20} {'steps/s':>10} {'us/step':>9}")
    for env_id, sec in med.items():
        print(f"{env_id:<20} {1 / sec:>10,.0f} {1e6 * sec:>9.1f}")
    print(f"DualUAVSecure-v0 per-step time = {med['DualUAVSecure-v0'] / med['Pendulum-v1']:.2f} x Pendulum-v1's\n")

    print(f"{'B':>5} {'SyncVectorEnv steps/s':>22} {'native steps/s':>15} {'native / sync':>14}")
    for b in args.batches:
        native = gym.make_vec("DualUAVSecure-v0", num_envs=b, vectorization_mode="vector_entry_point")
        sync = SyncVectorEnv([lambda: gym.make("DualUAVSecure-v0") for _ in range(b)])
        native_steps = max(20, args.steps // b)
        sync_steps = max(3, args.steps // (10 * b))
        times = {"sync": [], "native": []}
        for _ in range(args.repeats):
            times["sync"].append(vector_env_seconds_per_step(sync, sync_steps))
            times["native"].append(vector_env_seconds_per_step(native, native_steps))
        t_sync, t_native = statistics.median(times["sync"]), statistics.median(times["native"])
        print(f"{b:>5} {b / t_sync:>22,.0f} {b / t_native:>15,.0f} {t_sync / t_native:>14.1f}")
        sync.close()


if __name__ == "__main__":
    main()
