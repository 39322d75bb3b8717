"""skrl's PPO on the native vector DualUAVSecure-v0.

    python examples/skrl_ppo.py                                   # paper scenario, 1M steps (~1.5 min on 2 cores)
    python examples/skrl_ppo.py --timesteps 500000 --num-envs 64 --seed 1
    python examples/skrl_ppo.py --scenario my_scenario.json --log-dir runs/skrl

It prints one line per PPO update (the mean undiscounted return of the episodes that ended in it)
and, at the end, the return of the deterministic policy (the Gaussian's mean) on one episode and its grade
against BCD (``uav_secure_env.benchmark.grade``: feasible plans and % of BCD) on the scenario it trained on and on
the ``val`` suite (``--grade-on``; a suite of another K is skipped with a note). ``--save-agent DIR`` writes the
policy, with its observation scaler, as an agent folder (weights only) that ``python evaluate.py DIR`` grades. On
the paper scenario the default 1M steps (about 1.5 min on two CPU cores) lift the training return
from about -50 to about +5.7 and the deterministic return to 5.4-5.6 (seeds 0-2); 3M steps reach
about 6.1. The BCD baseline's plan scores 6.35.

skrl (``pip install "skrl>=2.1.1,<3"``, torch backend) takes a Gymnasium vector environment through
``wrap_env``. Its trainer resets a vector environment once and then feeds every step's
observation back as the next input, and its PPO bootstraps each stored step from the value of the
step stored after it unless ``terminated`` is set. So it needs the step that ends an episode to
return the *next* episode's first observation: Gymnasium's ``AutoresetMode.SAME_STEP``. With the
default ``NEXT_STEP`` every episode end would add one fake transition (the last observation, an
action the environment ignores, reward 0) whose value target bootstraps from the next episode.

One update uses ``--rollouts`` steps of every environment (default: one whole episode, N slots).
``gymnasium.wrappers.vector.RecordEpisodeStatistics`` counts the episode returns.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from gymnasium.vector import AutoresetMode
from skrl.agents.torch.ppo import PPO, PPO_CFG
from skrl.envs.wrappers.torch import wrap_env
from skrl.memories.torch import RandomMemory
from skrl.models.torch import DeterministicMixin, GaussianMixin, Model
from skrl.resources.preprocessors.torch import RunningStandardScaler
from skrl.trainers.torch import StepTrainer
from skrl.utils import set_seed

import uav_secure_env  # noqa: F401  (registers DualUAVSecure-v0)
from uav_secure_env import Scenario

ENV_ID = "DualUAVSecure-v0"


class Policy(GaussianMixin, Model):
    """Mean from an MLP, a state-independent log-std; the environment clips actions to [-1, 1]."""

    def __init__(self, observation_space, action_space, device=None):
        Model.__init__(self, observation_space=observation_space, action_space=action_space, device=device)
        GaussianMixin.__init__(self, clip_actions=False)
        self.net = nn.Sequential(nn.Linear(self.num_observations, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(),
                                 nn.Linear(64, self.num_actions))
        self.log_std = nn.Parameter(torch.full((self.num_actions,), -0.5))

    def compute(self, inputs, role=""):
        return self.net(inputs["observations"]), {"log_std": self.log_std}


class Value(DeterministicMixin, Model):
    def __init__(self, observation_space, action_space, device=None):
        Model.__init__(self, observation_space=observation_space, action_space=action_space, device=device)
        DeterministicMixin.__init__(self)
        self.net = nn.Sequential(nn.Linear(self.num_observations, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(),
                                 nn.Linear(64, 1))

    def compute(self, inputs, role=""):
        return self.net(inputs["observations"]), {}


def deterministic_return(agent: PPO, scenario: Scenario, seed: int = 0) -> float:
    """Undiscounted return of one episode of a single environment, playing the Gaussian's mean."""
    env = gym.make(ENV_ID, scenario=scenario)
    obs, _ = env.reset(seed=seed)
    agent.enable_training_mode(False)  # act() then neither computes values nor touches the rollout
    total, done = 0.0, False
    while not done:
        with torch.no_grad():
            _, outputs = agent.act(torch.as_tensor(obs)[None], None, timestep=0, timesteps=0)
        obs, reward, terminated, truncated, _ = env.step(outputs["mean_actions"][0].numpy())
        total, done = total + float(reward), terminated or truncated
    env.close()
    return total


def grade_agent(agent: PPO, scenario: Scenario, where=("scenario", "val"), verbose: bool = True) -> dict:
    """The deterministic policy graded against BCD on each of ``where`` (``scenario``: the one trained on; a suite
    name or folder), one line each; a suite of another K is skipped."""
    from uav_secure_env.benchmark import grade_where_it_plays, skrl_policy

    return grade_where_it_plays(skrl_policy(agent), scenario, where, name="skrl-ppo", verbose=verbose)


def save_skrl_agent(folder: str, agent: PPO, scenario: Scenario, steps: int, seed: int):
    """The policy network, its log-std and the observation scaler as a weights-only agent folder. skrl scales by
    ``clip((x - mean) / (sqrt(var) + eps), +-5)``; the folder's ``sqrt(var' + eps')`` equals ``sqrt(var) + eps`` with
    ``var' = var + 2 eps sqrt(var)`` and ``eps' = eps ** 2`` (to float rounding)."""
    from agents.weights import save_gaussian_mlp

    scaler, net = agent._observation_preprocessor, agent.models["policy"]
    var, eps = scaler.running_variance.double().cpu().numpy(), float(scaler.epsilon)
    norm = {"mean": scaler.running_mean.double().cpu().numpy(), "var": var + 2 * eps * np.sqrt(var),
            "epsilon": eps ** 2, "clip_obs": float(scaler.clip_threshold)}
    layers = [m for m in net.net if isinstance(m, nn.Linear)]
    return save_gaussian_mlp(folder, layers, net.log_std, scenario, normalization=norm,
                             settings={"source": "examples/skrl_ppo.py", "num_timesteps": steps, "seed": seed})


def train(scenario: Scenario | None = None, *, timesteps: int = 1_000_000, num_envs: int = 64, seed: int = 0,
          rollouts: int | None = None, learning_rate: float = 1e-3, log_dir: str | None = None,
          verbose: bool = True, grade_on=(), save_agent: str | None = None) -> dict:
    """Train PPO for ``timesteps`` environment steps (all environments together); returns the history.

    The history: ``returns`` (the mean episode return of each update), ``episode_returns`` (every
    finished episode, in order), ``initial_return`` and ``final_return`` (the deterministic policy
    before and after training), ``steps``, ``seconds``, the trained ``agent`` (``agent.act``) and ``grades`` (the
    deterministic policy against BCD on each of ``grade_on``, :func:`grade_agent`); ``save_agent``: a folder for it.
    """
    torch.set_num_threads(1)  # small networks: one thread is fastest
    set_seed(seed)  # torch, numpy and skrl's key, which seeds the environments' first reset
    scenario = scenario if scenario is not None else Scenario.paper_default()
    rollouts = rollouts or scenario.n_slots

    env = gym.make_vec(ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", scenario=scenario,
                       autoreset_mode=AutoresetMode.SAME_STEP)
    env = gym.wrappers.vector.RecordEpisodeStatistics(env)  # adds info["episode"]["r"] when episodes end
    env = wrap_env(env, wrapper="gymnasium", verbose=False)

    models = {"policy": Policy(env.observation_space, env.action_space),
              "value": Value(env.observation_space, env.action_space)}
    cfg = PPO_CFG(rollouts=rollouts, learning_epochs=8, mini_batches=4, discount_factor=0.99, gae_lambda=0.95,
                  learning_rate=learning_rate, entropy_loss_scale=1e-3, value_loss_scale=0.5,
                  observation_preprocessor=RunningStandardScaler,
                  observation_preprocessor_kwargs={"size": env.observation_space},
                  value_preprocessor=RunningStandardScaler, value_preprocessor_kwargs={"size": 1})
    # TensorBoard and checkpoints only when asked for (skrl writes them under ./runs by default)
    cfg.experiment.directory = log_dir or ""
    cfg.experiment.write_interval = "auto" if log_dir else 0
    cfg.experiment.checkpoint_interval = "auto" if log_dir else 0
    memory = RandomMemory(memory_size=rollouts, num_envs=num_envs)
    agent = PPO(models=models, memory=memory, observation_space=env.observation_space,
                action_space=env.action_space, cfg=cfg)

    steps = max(timesteps // num_envs // rollouts, 1) * rollouts  # whole updates, per environment
    trainer = StepTrainer(env=env, agents=agent, cfg={"timesteps": steps, "headless": True,
                                                       "disable_progressbar": True, "close_environment_at_exit": False})
    history = {"returns": [], "episode_returns": [], "initial_return": deterministic_return(agent, scenario, seed)}
    if verbose:
        print(f"{ENV_ID}: {scenario.n_slots} slots, {num_envs} environments, {steps * num_envs} steps; "
              f"deterministic return before training {history['initial_return']:.3f}")

    start, ended = time.perf_counter(), []
    for t in range(steps):
        *_, infos = trainer.train(timestep=t)
        if "episode" in infos:
            ended += infos["episode"]["r"][infos["_episode"]].tolist()
        if (t + 1) % rollouts == 0:  # the agent has just updated on this rollout
            history["returns"].append(float(np.mean(ended)) if ended else float("nan"))
            history["episode_returns"] += ended
            if verbose:
                print(f"update {(t + 1) // rollouts:4d}  steps {(t + 1) * num_envs:8d}  "
                      f"mean return {history['returns'][-1]:8.3f}  ({len(ended)} episodes, "
                      f"{time.perf_counter() - start:.0f} s)")
            ended = []

    history["final_return"] = deterministic_return(agent, scenario, seed)
    history["steps"], history["seconds"], history["agent"] = steps * num_envs, time.perf_counter() - start, agent
    env.close()
    if verbose:
        print(f"deterministic return after training: {history['final_return']:.3f}")
    history["grades"] = grade_agent(agent, scenario, grade_on, verbose)
    if save_agent:
        folder = save_skrl_agent(save_agent, agent, scenario, history["steps"], seed)
        if verbose:
            print(f"saved the agent to {folder} (python evaluate.py {folder} --suite val)")
    return history


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="a scenario JSON (Scenario.load); default: the paper's Table III")
    parser.add_argument("--timesteps", type=int, default=1_000_000, help="environment steps, all environments")
    parser.add_argument("--num-envs", type=int, default=64, help="environments stepped as one batch")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rollouts", type=int, default=None, help="steps per environment per update (default N)")
    parser.add_argument("--learning-rate", type=float, default=1e-3)
    parser.add_argument("--log-dir", default=None, help="write skrl's TensorBoard logs and checkpoints here")
    parser.add_argument("--grade-on", nargs="*", default=["scenario", "val"],
                        help="grade the deterministic policy against BCD on these after training: scenario (the one "
                        "trained on), a suite name or folder (default: scenario val; none: --grade-on alone)")
    parser.add_argument("--save-agent", default=None, help="write the trained policy here as an agent folder")
    from uav_secure_env.cli import run_cli

    def main():
        args = parser.parse_args()
        train(Scenario.load(args.scenario) if args.scenario else None, timesteps=args.timesteps,
              num_envs=args.num_envs, seed=args.seed, rollouts=args.rollouts, learning_rate=args.learning_rate,
              log_dir=args.log_dir, grade_on=args.grade_on, save_agent=args.save_agent)

    run_cli(main)  # a bad --scenario is one line, not a traceback
