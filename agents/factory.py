"""Environment factory for training: vectorised ``DualUAVSecure-v0`` copies with seeds ``seed + rank``."""

from __future__ import annotations

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import uav_secure_env  # noqa: F401  (registers the environment)
from uav_secure_env import EnvConfig, Scenario, ScenarioRandomizer

from .sb3_vector import SB3VectorEnv

__all__ = ["make_env", "make_vec_env", "VECTORIZATIONS"]

#: "native": one batched DualUAVSecureVectorEnv (uav_secure_env.vector_env) behind SB3VectorEnv;
#: "dummy": SB3's DummyVecEnv of single Monitor-wrapped environments; "auto": native from
#: NATIVE_FROM_N_ENVS environments on, dummy below. Same episodes (to float rounding), same seeds.
VECTORIZATIONS = ("auto", "native", "dummy")

#: Where the native vector env overtakes DummyVecEnv (benchmarks/env_steps.py and train_throughput.py):
#: its batched step has a fixed cost of ~0.9 ms (a few hundred numpy calls), about 12 single steps.
NATIVE_FROM_N_ENVS = 16


def make_env(scenario: Scenario, seed: int, rank: int, randomizer: ScenarioRandomizer | None = None,
             config: EnvConfig | None = None):
    """A thunk building one monitored environment seeded with ``seed + rank`` (drawing its scenario at every
    reset from ``randomizer`` around ``scenario`` when one is given), with ``config`` (default: EnvConfig())."""

    def thunk():
        env = Monitor(gym.make("DualUAVSecure-v0", scenario=scenario, randomizer=randomizer, config=config))
        env.reset(seed=seed + rank)
        env.action_space.seed(seed + rank)
        return env

    return thunk


def make_vec_env(scenario: Scenario, n_envs: int, seed: int, normalize: bool = True, gamma: float = 0.995,
                 vectorization: str = "auto", randomizer: ScenarioRandomizer | None = None,
                 config: EnvConfig | None = None) -> VecNormalize | DummyVecEnv | SB3VectorEnv:
    """``n_envs`` environments seeded ``seed + rank``, with running observation and reward normalisation.

    ``vectorization`` is one of :data:`VECTORIZATIONS`; both give the same observations, rewards
    and episode statistics for the same seed (tests/test_vector_env.py); the native one is the
    faster from :data:`NATIVE_FROM_N_ENVS` environments on. With a ``randomizer`` every environment
    draws a new scenario around ``scenario`` at each reset (from its own seeded generator); ``config`` is
    the environments' :class:`~uav_secure_env.config.EnvConfig` (e.g. with ``enforce_budgets``).

    Observations are normalised (their entries span very different ranges) and rewards scaled by
    a running estimate of the return's spread; both statistics are saved with the agent, and
    evaluation always uses the raw environment reward.
    """
    if n_envs < 1:
        raise ValueError(f"n_envs: must be >= 1, got {n_envs}")
    if vectorization not in VECTORIZATIONS:
        raise ValueError(f"vectorization: must be one of {VECTORIZATIONS}, got {vectorization!r}")
    if vectorization == "auto":
        vectorization = "native" if n_envs >= NATIVE_FROM_N_ENVS else "dummy"
    if vectorization == "native":
        venv = SB3VectorEnv(scenario, n_envs, randomizer=randomizer, config=config)
    else:
        venv = DummyVecEnv([make_env(scenario, seed, rank, randomizer, config) for rank in range(n_envs)])
    venv.seed(seed)
    if not normalize:
        return venv
    return VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=gamma)
