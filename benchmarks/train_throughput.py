"""SB3 PPO training throughput: DummyVecEnv of single environments vs the native vector environment.

Run: ``python benchmarks/train_throughput.py [--steps 51200] [--configs shipped previous] [--envs N ...]
[--repeats 2]``. For each PPO configuration and number of environments, PPO (one torch thread) trains
``--steps`` environment steps on each vectorisation, interleaved so both see the same machine load;
the table gives the median steps/s and their ratio, for the whole training and for its rollout
collection alone (policy forward plus environment steps: the part the environment takes part in).
It also checks that the learning result is the same: after training with the same seed the two
policies' parameters must be identical, because the native environment reproduces the single
environments bit for bit.

Configurations:

* ``shipped``: ``agents.config.PPOConfig`` as ``train.py`` uses it (64x64 networks, 64 environments of
  one episode each per update, minibatches of 640); default rows at 64 (its default) and 256 envs;
* ``previous``: the configuration shipped before it (256x256 networks, minibatches of 320,
  log_std_init -0.5, plain Adam; the same 2,560-step rollouts); default rows at 8 (its default) and
  64 envs. Its gradient updates cost ~0.47 ms per sample on one CPU thread, ~8x the environment's
  step, which caps what any environment speed-up can give the whole training.

``--envs`` replaces the default rows of every configuration.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import torch
from stable_baselines3 import PPO

from agents.config import PREVIOUS_PPO_CHANGES, PPOConfig
from agents.factory import make_vec_env
from uav_secure_env import Scenario
from machine import describe

#: name -> (configuration, default numbers of environments)
CONFIGS = {
    "shipped": (PPOConfig(), (PPOConfig.default_n_envs, 256)),
    "previous": (dataclasses.replace(PPOConfig(), **PREVIOUS_PPO_CHANGES), (8, 64)),
}


def train(cfg: PPOConfig, vectorization: str, n_envs: int, steps: int, seed: int = 0) -> tuple[float, float, PPO]:
    """Steps/s of the whole training and of its rollout collection alone (policy forward + environments)."""
    venv = make_vec_env(Scenario.paper_default(), n_envs, seed, gamma=cfg.gamma, vectorization=vectorization)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **cfg.sb3_kwargs(n_envs))
    collect, spent = model.collect_rollouts, [0.0]

    def timed_collect(*args, **kwargs):
        t = time.perf_counter()
        result = collect(*args, **kwargs)
        spent[0] += time.perf_counter() - t
        return result

    model.collect_rollouts = timed_collect
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return model.num_timesteps / (time.perf_counter() - start), model.num_timesteps / spent[0], model


def same_parameters(a: PPO, b: PPO) -> bool:
    pa, pb = a.policy.state_dict(), b.policy.state_dict()
    return pa.keys() == pb.keys() and all(torch.equal(pa[k], pb[k]) for k in pa)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=51_200, help="environment steps per run (default: 51200)")
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS),
                        help="PPO configurations (default: all)")
    parser.add_argument("--envs", type=int, nargs="+", default=None,
                        help="numbers of environments (default: each configuration's rows)")
    parser.add_argument("--repeats", type=int, default=2, help="runs per setting (default: 2)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    import stable_baselines3

    print(describe(torch, stable_baselines3) + "\n")
    print("steps/s of the whole training (rollouts + updates) and of the rollout collection alone")
    print(f"{'config':>8} {'n_envs':>6} {'dummy':>8} {'native':>8} {'ratio':>6} | {'rollouts: dummy':>16} "
          f"{'native':>8} {'ratio':>6} | {'same policy':>11}")
    for name in args.configs:
        cfg, rows = CONFIGS[name]
        for n_envs in args.envs or rows:
            rates = {"dummy": [], "native": []}
            rollout = {"dummy": [], "native": []}
            same = True
            for _ in range(args.repeats):
                models = {}
                for vec in rates:
                    rate, collect_rate, models[vec] = train(cfg, vec, n_envs, args.steps)
                    rates[vec].append(rate)
                    rollout[vec].append(collect_rate)
                same &= same_parameters(models["dummy"], models["native"])
            d, n = statistics.median(rates["dummy"]), statistics.median(rates["native"])
            rd, rn = statistics.median(rollout["dummy"]), statistics.median(rollout["native"])
            print(f"{name:>8} {n_envs:>6} {d:>8,.0f} {n:>8,.0f} {n / d:>6.2f} | {rd:>16,.0f} {rn:>8,.0f} "
                  f"{rn / rd:>6.2f} | {str(same):>11}", flush=True)


if __name__ == "__main__":
    main()
