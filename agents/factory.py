"""Environment factory for training: vectorised ``DualUAVSecure-v0`` copies with seeds ``seed + rank``."""

from __future__ import annotations

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import uav_secure_env  # noqa: F401  (registers the environment)
from uav_secure_env import Scenario

__all__ = ["make_env", "make_vec_env"]


def make_env(scenario: Scenario, seed: int, rank: int):
    """A thunk building one monitored environment seeded with ``seed + rank``."""

    def thunk():
        env = Monitor(gym.make("DualUAVSecure-v0", scenario=scenario))
        env.reset(seed=seed + rank)
        env.action_space.seed(seed + rank)
        return env

    return thunk


def make_vec_env(scenario: Scenario, n_envs: int, seed: int, normalize: bool = True,
                 gamma: float = 0.995) -> VecNormalize | DummyVecEnv:
    """``n_envs`` environments in a DummyVecEnv, with running observation and reward normalisation.

    Observations are normalised (their entries span very different ranges) and rewards scaled by
    a running estimate of the return's spread; both statistics are saved with the agent, and
    evaluation always uses the raw environment reward.
    """
    if n_envs < 1:
        raise ValueError(f"n_envs: must be >= 1, got {n_envs}")
    venv = DummyVecEnv([make_env(scenario, seed, rank) for rank in range(n_envs)])
    venv.seed(seed)
    if not normalize:
        return venv
    return VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=gamma)
