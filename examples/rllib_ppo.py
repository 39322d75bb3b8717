"""RLlib PPO (new API stack, torch) on DualUAVSecure-v0, then one deterministic episode of the trained policy.

    pip install torch==2.13.0 && pip install -e ".[rllib]"      # in a venv of its own (see below)
    python examples/rllib_ppo.py --iterations 30
    python examples/rllib_ppo.py --scenario my_scenario.json --num-env-runners 1 --iterations 50

RLlib pins its own Gymnasium (``ray[rllib]`` 2.61 requires ``gymnasium==1.2.2``), so install it
in a virtual environment of its own, not next to the project's ``.[dev]`` tools; the package works
on that Gymnasium (``tests/test_example_rllib.py`` builds such a venv and runs this script and the
environment's tests there).

Each iteration prints the mean undiscounted return of the episodes RLlib finished recently (its
window is ``--smoothing`` episodes) and the environment steps sampled. At the end the policy acts
deterministically (the mean of its Gaussian, via ``RLModule.forward_inference``) for one episode
and the script prints that episode's return, its ASSE and its penalties. The ASSE is the sum over
the N slots of ``info["reward_sse"]`` (= SSE of the scheduled GD / N); the return is the ASSE minus
the ``penalty_*`` terms, so the two agree when the episode breaks no constraint.

It then grades that deterministic policy against BCD (``uav_secure_env.benchmark.grade`` with
``rllib_policy``: feasible plans and % of BCD) on the scenario it trained on and on the ``val`` suite
(``--grade-on``; a suite of another K is skipped with a note), and ``--save-agent DIR`` writes it as a
weights-only agent folder that ``python evaluate.py DIR`` grades: the actor's ``Linear`` layers (its encoder,
then its head, whose first half of outputs is the Gaussian's mean; RLlib's state-dependent log-std becomes
a constant 0, which deterministic play never uses), checked against the module on random observations before
it is written.

Ray's workers do not see Gymnasium's registry: the env is registered with ``ray.tune`` through a
creator that imports ``uav_secure_env`` inside the worker. With ``--num-env-runners 0`` (the
default) the driver samples itself; with 1 a Ray actor does (on 2 cores both take about as long).
The driver's learner runs torch on one thread (``--torch-threads``): with torch's default of one
thread per core, PPO's small updates ran up to 10 times slower on a busy 2-core machine.

On the tests' 16-slot scenario (``tests/conftest.py``'s ``small``), the defaults' 30 iterations of
512 steps (about 25 s of training on 2 cores, plus about 25 s to start Ray and build the algorithm)
lift the mean return from about -33 (the initial, nearly random Gaussian policy) to -11 to -14,
and the deterministic episode returns -5 to -8 with an ASSE of 2.5 to 3.1 bit/s/Hz (0 or 1 env
runner; the penalties are most of the gap, and longer runs keep improving).
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium as gym
import numpy as np
import ray
import torch
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
from ray.rllib.utils.metrics import (ENV_RUNNER_RESULTS, EPISODE_RETURN_MEAN, NUM_ENV_STEPS_SAMPLED,
                                     NUM_ENV_STEPS_SAMPLED_LIFETIME)
from ray.tune.registry import register_env

from uav_secure_env import Scenario

ENV_NAME = "DualUAVSecure"  # the name RLlib knows the env creator by


def env_creator(env_config: dict) -> gym.Env:
    """Runs in every Ray worker (and in the driver): import the package there, then make the env."""
    import uav_secure_env  # noqa: F401  (registers DualUAVSecure-v0 in this process)

    return gym.make("DualUAVSecure-v0", **env_config)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--iterations", type=int, default=30, help="algo.train() calls")
    p.add_argument("--scenario", default=None, help="scenario JSON (Scenario.load); default: the paper's Table III")
    p.add_argument("--energy-penalty", type=float, default=None, help="EnvConfig.energy_penalty (default: the env's)")
    p.add_argument("--num-env-runners", type=int, default=0, choices=(0, 1),
                   help="0: sample in the driver process; 1: in one Ray actor")
    p.add_argument("--batch", type=int, default=512, help="train_batch_size_per_learner (env steps per iteration)")
    p.add_argument("--minibatch", type=int, default=128, help="minibatch_size")
    p.add_argument("--epochs", type=int, default=8, help="num_epochs (passes over each batch)")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam's learning rate")
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--hidden", type=int, default=64, help="units of each of the two hidden layers")
    p.add_argument("--smoothing", type=int, default=32,
                   help="metrics_num_episodes_for_smoothing: episodes averaged in episode_return_mean")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch CPU threads of the driver's learner (small networks run fastest on one)")
    p.add_argument("--grade-on", nargs="*", default=["scenario", "val"],
                   help="grade the deterministic policy against BCD on these after training: scenario (the one "
                   "trained on), a suite name or folder (default: scenario val; none: --grade-on alone)")
    p.add_argument("--save-agent", default=None, help="write the trained policy here as an agent folder")
    return p.parse_args(argv)


def grade_module(module, scenario: Scenario, where) -> dict:
    """The deterministic policy graded against BCD on each of ``where``, one line each (another K: skipped)."""
    from uav_secure_env.benchmark import grade_where_it_plays, rllib_policy

    return grade_where_it_plays(rllib_policy(module), scenario, where, name="rllib-ppo")


def save_module(folder: str, module, scenario: Scenario, env_config: dict, steps: int, seed: int):
    """The actor as a weights-only agent folder (see the module docstring), checked against the module first."""
    from agents.agent import TrainedAgent
    from agents.weights import save_gaussian_mlp
    from uav_secure_env.benchmark import rllib_policy

    linear = [m for part in (module.encoder.actor_encoder, module.pi) for m in part.modules()
              if isinstance(m, torch.nn.Linear)]
    act = gym.make("DualUAVSecure-v0", scenario=scenario).action_space.shape[0]
    *hidden, last = linear
    layers = [(m.weight, m.bias) for m in hidden] + [(last.weight[:act], last.bias[:act])]  # the mean's half
    folder = save_gaussian_mlp(folder, layers, np.zeros(act), scenario, activation="Tanh",
                               env_config=env_config.get("config"),
                               settings={"source": "examples/rllib_ppo.py", "num_timesteps": steps, "seed": seed})
    agent, policy = TrainedAgent.load(folder), rllib_policy(module)
    obs = np.random.default_rng(0).normal(scale=2.0, size=(64,) + agent.model.observation_space.shape)
    gap = max(float(np.max(np.abs(agent.predict(o.astype(np.float32))[0] - policy(o.astype(np.float32)))))
              for o in obs)
    if gap > 1e-5:
        raise RuntimeError(f"--save-agent: the saved layers act differently from the module (max gap {gap:.3g}); "
                           "this RLlib version's module layout is not the one save_module reads")
    print(f"saved the agent to {folder} (its actions match the module's to {gap:.1g}; python evaluate.py {folder})")
    return folder


def build_config(args: argparse.Namespace, env_config: dict) -> PPOConfig:
    return (
        PPOConfig()  # the new API stack (RLModule + Learner + EnvRunner) is RLlib's default
        .environment(ENV_NAME, env_config=env_config)
        .framework("torch")
        .env_runners(num_env_runners=args.num_env_runners, num_envs_per_env_runner=1, num_cpus_per_env_runner=1)
        .learners(num_learners=0)  # update in the driver process
        .training(train_batch_size_per_learner=args.batch, minibatch_size=args.minibatch, num_epochs=args.epochs,
                  lr=args.lr, gamma=args.gamma, lambda_=0.95, clip_param=0.2, vf_clip_param=100.0,
                  entropy_coeff=0.0)
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=[args.hidden, args.hidden],
                                                   fcnet_activation="tanh", vf_share_layers=False))
        .reporting(metrics_num_episodes_for_smoothing=args.smoothing)
        .debugging(seed=args.seed)
    )


def evaluate(module, env_config: dict, seed: int) -> dict:
    """One episode with the policy's deterministic action (the Gaussian's mean), in the driver process."""
    env = env_creator(env_config)
    dist_cls = module.get_inference_action_dist_cls()
    obs, _ = env.reset(seed=seed)
    episode_return, asse, penalties, steps, done = 0.0, 0.0, 0.0, 0, False
    while not done:
        with torch.no_grad():
            out = module.forward_inference({"obs": torch.as_tensor(obs, dtype=torch.float32)[None]})
        action = dist_cls.from_logits(out["action_dist_inputs"]).to_deterministic().sample()[0].numpy()
        obs, reward, terminated, truncated, info = env.step(np.clip(action, -1.0, 1.0))
        episode_return += float(reward)
        asse += info["reward_sse"]  # SSE of this slot / N: the episode's sum is the ASSE
        penalties += sum(v for k, v in info.items() if k.startswith("penalty_"))
        steps += 1
        done = terminated or truncated
    env.close()
    return {"return": episode_return, "asse": asse, "penalties": penalties, "steps": steps}


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.torch_threads)  # Ray sets OMP_NUM_THREADS for its actors, not for the driver
    env_config: dict = {}
    if args.scenario is not None:
        env_config["scenario"] = Scenario.load(args.scenario).to_dict()  # plain dict: travels to Ray workers
    if args.energy_penalty is not None:
        env_config["config"] = {"energy_penalty": args.energy_penalty}

    ray.init(num_cpus=max(2, args.num_env_runners + 1), include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    register_env(ENV_NAME, env_creator)
    algo = build_config(args, env_config).build_algo()

    history = []
    start = time.perf_counter()
    for it in range(1, args.iterations + 1):
        result = algo.train()
        runners = result[ENV_RUNNER_RESULTS]
        ret = runners.get(EPISODE_RETURN_MEAN, math.nan)  # absent until the first episode ends
        steps = runners.get(NUM_ENV_STEPS_SAMPLED, 0)
        total = result.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, runners.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0))
        history.append(ret)
        print(f"iter {it:3d}  episode_return_mean {ret:9.3f}  env_steps_sampled {int(steps):6d}  "
              f"total {int(total):7d}  {time.perf_counter() - start:6.1f} s", flush=True)

    module = algo.get_module()
    result = evaluate(module, env_config, args.seed)
    print(f"deterministic episode: return {result['return']:.4f}  ASSE {result['asse']:.4f} bit/s/Hz  "
          f"penalties {result['penalties']:.4f}  slots {result['steps']}", flush=True)
    scenario = Scenario.load(args.scenario) if args.scenario else Scenario.paper_default()
    result["grades"] = {k: g.summary for k, g in grade_module(module, scenario, args.grade_on).items()}
    if args.save_agent:
        save_module(args.save_agent, module, scenario, env_config, int(total), args.seed)
    algo.stop()
    ray.shutdown()
    return {"history": history, **result}


if __name__ == "__main__":
    from uav_secure_env.cli import run_cli

    run_cli(lambda: main() and None)  # a bad --scenario is one line, not a traceback
