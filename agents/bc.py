"""Behaviour cloning of BCD plans: pretraining a PPO agent's actor and critic before reinforcement learning.

A demonstration is a scenario with its BCD plan (``scripts/bcd_demonstrations.py`` writes them).
:func:`demonstration_data` replays each feasible plan in ``DualUAVSecure-v0`` with the training
environment's configuration (:class:`~uav_secure_env.policies.PlanPolicy`, which inverts the action
mapping exactly; the budget projection is the identity on a feasible plan) and records the pairs
(observation, action), the rewards and the discounted return-to-go of every step.

:func:`pretrain` then fits a fresh SB3 PPO model to them, as the reinforcement learning that follows
will see them:

* the observation normalisation (``VecNormalize.obs_rms``) starts from the demonstrations' mean and
  variance, and the reward scale (``ret_rms``) from their running discounted returns, as VecNormalize
  would have measured them on these episodes;
* the actor's mean is regressed onto the demonstrated actions (mean squared error, Adam), the
  schedule's scores included (their targets are +1 for the scheduled GD and -1 for the others, so
  the argmax is the demonstrated GD);
* the critic is regressed onto the normalised return-to-go, so that PPO's first advantages are not
  those of a random value function, which would pull the cloned policy away in its first updates.

The state-dependent part of exploration (``log_std``) is left at its initial value.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

import uav_secure_env  # noqa: F401  (registers the environment)
from uav_secure_env import EnvConfig, Plan, PlanPolicy, Scenario

__all__ = ["Demonstrations", "read_demos", "demonstration_data", "pretrain"]


def read_demos(path: str | os.PathLike) -> list[dict]:
    """The records of a ``demos.jsonl`` (``scripts/bcd_demonstrations.py``); a torn last line, from a killed
    run, is skipped; a missing file is a one-line error."""
    records = []
    try:
        with open(path) as f:
            lines = f.readlines()
    except OSError as exc:
        raise ValueError(f"demonstrations {path}: cannot read ({exc.strerror or exc})") from None
    for number, line in enumerate(lines, 1):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if number < len(lines):
                raise ValueError(f"demonstrations {path}: line {number} is not JSON") from None
    return records


@dataclass(frozen=True)
class Demonstrations:
    """Steps of the replayed demonstrations: ``obs [M, D]``, ``actions [M, A]``, ``rewards [M]``,
    ``returns_to_go [M]`` (discounted by ``gamma``), ``running_returns [M]`` (VecNormalize's discounted
    sum of past rewards) and the number of ``episodes``."""

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    returns_to_go: np.ndarray
    running_returns: np.ndarray
    episodes: int


def demonstration_data(records: list[dict], env_config: EnvConfig, gamma: float) -> Demonstrations:
    """Replay every feasible demonstration record (``scenario``, ``plan`` dicts) in the training configuration."""
    obs, acts, rewards, to_go, running = [], [], [], [], []
    episodes = 0
    for record in records:
        if record.get("status") != "ok" or not record.get("feasible"):
            continue
        scenario = Scenario.from_dict(record["scenario"])
        policy = PlanPolicy(scenario, Plan.from_dict(record["plan"]), gd_order=env_config.gd_order)
        env = gym.make("DualUAVSecure-v0", scenario=scenario, config=env_config)
        o, _ = env.reset(seed=0)
        ep_rewards, done, acc = [], False, 0.0
        while not done:
            a, _ = policy.predict(o)
            obs.append(o)
            acts.append(a)
            o, r, terminated, truncated, _ = env.step(a)
            ep_rewards.append(r)
            acc = acc * gamma + r
            running.append(acc)
            done = terminated or truncated
        g, back = 0.0, []
        for r in reversed(ep_rewards):
            g = r + gamma * g
            back.append(g)
        to_go.extend(reversed(back))
        rewards.extend(ep_rewards)
        episodes += 1
    if not episodes:
        raise ValueError("demonstrations: no feasible plan among the records")
    return Demonstrations(obs=np.array(obs, dtype=np.float64), actions=np.array(acts, dtype=np.float64),
                          rewards=np.array(rewards), returns_to_go=np.array(to_go),
                          running_returns=np.array(running), episodes=episodes)


def pretrain(model, vec_normalize, demos: Demonstrations, *, epochs: int = 200, batch_size: int = 256,
             learning_rate: float = 1e-3, seed: int = 0, log=print) -> dict[str, float]:
    """Fit ``model``'s (an SB3 PPO) actor mean and critic to ``demos``; set ``vec_normalize``'s statistics.

    Returns the final mean squared errors ``{"actor": ..., "critic": ...}`` (normalised units).
    """
    rms = vec_normalize.obs_rms
    rms.mean[:] = demos.obs.mean(axis=0)
    rms.var[:] = demos.obs.var(axis=0)
    rms.count = float(len(demos.obs))
    ret = vec_normalize.ret_rms
    ret.mean, ret.var, ret.count = 0.0, float(np.var(demos.running_returns)), float(len(demos.running_returns))
    obs = vec_normalize.normalize_obs(demos.obs).astype(np.float32)
    value_target = (demos.returns_to_go / np.sqrt(ret.var + vec_normalize.epsilon)).astype(np.float32)
    x = torch.as_tensor(obs)
    y_action = torch.as_tensor(demos.actions, dtype=torch.float32)
    y_value = torch.as_tensor(value_target)
    policy = model.policy
    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    rng = np.random.default_rng(seed)
    actor = critic = float("nan")
    for epoch in range(epochs):
        order = rng.permutation(len(obs))
        sums = np.zeros(2)
        for start in range(0, len(order), batch_size):
            idx = torch.as_tensor(order[start:start + batch_size])
            features = policy.extract_features(x[idx])
            latent_pi, latent_vf = policy.mlp_extractor(features)
            mean = policy.action_net(latent_pi)
            value = policy.value_net(latent_vf).squeeze(-1)
            loss_actor = ((mean - y_action[idx]) ** 2).mean()
            loss_critic = ((value - y_value[idx]) ** 2).mean()
            optimizer.zero_grad()
            (loss_actor + loss_critic).backward()
            optimizer.step()
            sums += np.array([loss_actor.item(), loss_critic.item()]) * len(idx)
        actor, critic = sums / len(order)
        if log is not None and (epoch + 1) % max(1, epochs // 10) == 0:
            log(f"behaviour cloning: epoch {epoch + 1}/{epochs}, actor MSE {actor:.4f}, critic MSE {critic:.4f}")
    return {"actor": float(actor), "critic": float(critic)}
