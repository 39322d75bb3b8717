"""PPO's training speed, SB3 against the compiled JAX trainer, side by side in one run (issue #23).

Run: ``python benchmarks/train_speed_jax_sb3.py [--steps 204800] [--seeds 8] [--repeats 2] [--xla-all-threads]``.

The same PPO (``PPOConfig()``: 64 environments, rollouts of 2,560 steps, 10 epochs of minibatches of 640) on the
paper scenario, for ``--steps`` environment steps, without gradings:

* **SB3**: ``stable_baselines3.PPO`` on train.py's vector environment (the native one, ``VecNormalize`` for
  observations and rewards), ``torch.set_num_threads(1)``: ``learn(steps)``.
* **JAX, one seed**: ``agents.jax_ppo``'s ``train`` on ``DualUAVSecureJaxEnv``, one ``jit``; XLA on one thread
  (``--xla-all-threads``: XLA's own thread pool over every core).
* **JAX, --seeds seeds in one vmap**: the same, every seed at once, on one CPU device (one core).
* **JAX, the seeds over the cores**: the same vmap with its seeds spread over as many CPU devices as cores that
  share them evenly (``agents.jax_run.spread_over_cores``: what ``train.py --backend jax --seeds`` runs).

Where the JAX time goes: the same one-seed training with one epoch per update instead of ``n_epochs``; the two
times give the rollout's share (the environment, the policy's sampling, GAE and the normalisation: the time less
``n_epochs`` epochs) and one epoch's (the learner: minibatch gradients and Adam), assuming each epoch costs the same.

Wall time (``time.perf_counter``) of the training alone; the JAX compile time is printed apart. The machine is named;
its other load moves every figure, so the ratios are what to read (each side runs its repeats in turn, medians).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=204_800, help="environment steps per training (whole updates)")
    parser.add_argument("--seeds", type=int, default=8, help="seeds of the vmapped run")
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()

    import jax
    import numpy as np

    from agents.jax_run import _devices_for, spread_over_cores

    spread_over_cores(args.seeds)
    import torch
    from stable_baselines3 import PPO

    from agents.config import PPOConfig
    from agents.factory import make_vec_env
    from agents.jax_ppo import make_trainer
    from machine import describe
    from uav_secure_env import Scenario
    from uav_secure_env.jax_env import DualUAVSecureJaxEnv

    torch.set_num_threads(1)
    print(describe(np, torch, jax) + f"; JAX devices: {jax.devices()}")
    config, scenario, n_envs = PPOConfig(), Scenario.paper_default(), PPOConfig.default_n_envs
    env = DualUAVSecureJaxEnv(scenario)
    trainer = make_trainer(config, env, env.default_params, n_envs, args.steps)
    updates = args.steps // trainer.rollout_steps
    steps = updates * trainer.rollout_steps
    one = jax.jit(lambda s: trainer.train(s, updates))
    one_epoch = make_trainer(dataclasses.replace(config, n_epochs=1), env, env.default_params, n_envs, args.steps)
    one_epoch_c = jax.jit(lambda s: one_epoch.train(s, updates)).lower(one_epoch.init(jax.random.key(0))).compile()
    many = jax.jit(jax.vmap(lambda s: trainer.train(s, updates)))
    init_many = jax.jit(jax.vmap(trainer.init))
    start = time.perf_counter()
    state = trainer.init(jax.random.key(0))
    one_c = one.lower(state).compile()
    states = init_many(jax.vmap(jax.random.key)(np.arange(args.seeds)))
    many_c = many.lower(states).compile()
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    spread = NamedSharding(Mesh(np.asarray(_devices_for(args.seeds, jax.devices())), ("seed",)), PartitionSpec("seed"))
    spread_c = jax.jit(jax.vmap(lambda s: trainer.train(s, updates)), out_shardings=spread).lower(
        jax.device_put(states, spread)).compile()
    print(f"{steps:,} steps per training ({updates} updates); JAX compile {time.perf_counter() - start:.0f} s "
          f"(both programs)\n")
    times = {"sb3": [], "jax": [], "vmap": [], "spread": [], "epoch": []}
    for r in range(args.repeats):
        venv = make_vec_env(scenario, n_envs, seed=r, gamma=config.gamma)
        model = PPO("MlpPolicy", venv, seed=r, device="cpu", verbose=0, **config.sb3_kwargs(n_envs))
        start = time.perf_counter()
        model.learn(total_timesteps=steps)
        times["sb3"].append(time.perf_counter() - start)
        venv.close()
        state = trainer.init(jax.random.key(r))
        start = time.perf_counter()
        jax.block_until_ready(one_c(state))
        times["jax"].append(time.perf_counter() - start)
        state = one_epoch.init(jax.random.key(r))
        start = time.perf_counter()
        jax.block_until_ready(one_epoch_c(state))
        times["epoch"].append(time.perf_counter() - start)
        states = init_many(jax.vmap(jax.random.key)(np.arange(args.seeds) + 100 * r))
        start = time.perf_counter()
        jax.block_until_ready(many_c(states))
        times["vmap"].append(time.perf_counter() - start)
        states = jax.device_put(states, spread)
        start = time.perf_counter()
        jax.block_until_ready(spread_c(states))
        times["spread"].append(time.perf_counter() - start)
    med = {k: statistics.median(v) for k, v in times.items()}
    sb3 = steps / med["sb3"]
    print(f"{'trainer':<34} {'wall s':>8} {'steps/s':>10} {'x SB3':>7}")
    print(f"{'SB3 PPO, one seed':<34} {med['sb3']:>8.1f} {sb3:>10,.0f} {1.0:>7.2f}")
    print(f"{'JAX PPO, one seed':<34} {med['jax']:>8.1f} {steps / med['jax']:>10,.0f} "
          f"{steps / med['jax'] / sb3:>7.2f}")
    total = args.seeds * steps
    print(f"{f'JAX PPO, {args.seeds} seeds in one vmap':<34} {med['vmap']:>8.1f} {total / med['vmap']:>10,.0f} "
          f"{total / med['vmap'] / sb3:>7.2f}   (per seed {med['vmap'] / args.seeds:.1f} s)")
    n_dev = len(spread.mesh.devices.flat)
    print(f"{f'JAX PPO, {args.seeds} seeds over {n_dev} CPU devices':<34} {med['spread']:>8.1f} "
          f"{total / med['spread']:>10,.0f} {total / med['spread'] / sb3:>7.2f}   "
          f"(per seed {med['spread'] / args.seeds:.1f} s)")
    print(f"\nper seed, wall time: JAX one seed / SB3 = {med['jax'] / med['sb3']:.2f}; {args.seeds} seeds in one vmap "
          f"/ ({args.seeds} SB3 runs on 2 cores: {args.seeds} x SB3 / 2) = "
          f"{med['vmap'] / (args.seeds * med['sb3'] / 2):.2f}; over the cores / ({args.seeds} JAX runs on 2 cores) = "
          f"{med['spread'] / (args.seeds * med['jax'] / 2):.2f}")
    epochs = config.n_epochs
    epoch_s = max(med["jax"] - med["epoch"], 0.0) / max(epochs - 1, 1)
    rollout_s = med["jax"] - epochs * epoch_s
    print(f"where the JAX time goes (one seed; 1 epoch: {med['epoch']:.1f} s, {epochs} epochs: {med['jax']:.1f} s): "
          f"rollout, GAE and normalisation {rollout_s:.1f} s ({rollout_s / med['jax']:.0%}), the {epochs} epochs "
          f"{epochs * epoch_s:.1f} s ({epochs * epoch_s / med['jax']:.0%}, {epoch_s:.2f} s each)")


if __name__ == "__main__":
    if "--xla-all-threads" in sys.argv:  # XLA's default: its thread pool over every core
        sys.argv.remove("--xla-all-threads")
    else:
        os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    main()
